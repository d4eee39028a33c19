"""Turn any creature MJCF into the task's body: free root, motors, feet with force sensors, floor.

The task accepts a UNIMAL from darlei.morphology or any user MJCF whose one free-jointed root
body holds the creature. Feet are the leaf bodies of the creature's body tree; each gets a site
"B/foot" at its frame origin and sensors "B/force" and "B/torque" on it unless the file already
has them, so the observation layout is the same for every source.

Bodies from elsewhere are judged as darlei's own are: one spawned in the air (DERL's files: 0.2 m)
takes its fall threshold from the height it settles at, limbs that touch their parent at rest
are reported (`ParentContactWarning`), and `task.filter_parent` / `task.floor_friction` give the
parent filtering DERL trained with and DARLEI's ground friction (docs/task.md).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from darlei.config.schema import (
    FALL_REFERENCES,
    FILTER_PARENT_MODES,
    MODEL_TIMESTEP,
    TaskConfig,
)
from darlei.errors import ConfigError, ModelError, one_line
from darlei.faults import reraise_machine
from darlei.tasks import rest

QUADRUPED_PATH = Path(__file__).resolve().parent.parent / "assets" / "quadruped.xml"
"""darlei's fixed four-legged creature (tests, bring-your-own-body example, learning checks)."""


def quadruped_xml() -> str:
    """The MJCF text of the packaged quadruped."""
    return QUADRUPED_PATH.read_text()


_FREE = int(mujoco.mjtJoint.mjJNT_FREE)
_HINGE_SLIDE = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
_JOINT_TRN = (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT))
_PLANE = int(mujoco.mjtGeom.mjGEOM_PLANE)
_FILTERPARENT = int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)


@dataclass(frozen=True)
class Body:
    """A prepared creature: its spec (one agent, floor included) and what the task reads from it."""

    spec: mujoco.MjSpec
    """The edited spec; `arena` copies it into worlds of one or several agents."""
    root: str
    """Name of the free-jointed root (torso) body."""
    feet: tuple[str, ...]
    """Names of the foot bodies (leaves of the body tree), in body order."""
    init_height: float
    """Initial torso height: the root body's pos z in the MJCF (m)."""
    start_gap: float
    """Lowest point of the creature above the floor in the start pose (m)."""
    settled_height: float
    """Torso height after settling on the floor with zero control (m; NaN when the body does not
    settle and its fall reference is the initial height)."""
    fall_reference: str
    """'initial' or 'settled': which of the two heights the fall threshold is a fraction of."""
    parent_contacts: int
    """Contacts between a body and its parent in the start pose (0 when they are filtered)."""

    @property
    def reference_height(self) -> float:
        """The height (m) the task's fall threshold is `termination_fraction` of."""
        return self.settled_height if self.fall_reference == "settled" else self.init_height


class ParentContactWarning(UserWarning):
    """Limbs touch their parent at rest because filterparent is disabled (DERL's saved files)."""


def _compile(spec: mujoco.MjSpec, what: str) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as e:
        reraise_machine(e, f"compiling the {what}")  # no memory: not the model's fault
        raise ModelError(f"{what} does not compile: {one_line(e)}") from e


def _name_of(model: mujoco.MjModel, kind: mujoco.mjtObj, i: int) -> str:
    return mujoco.mj_id2name(model, kind, i) or ""


_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}


def load_task_body(xml: str, cfg: TaskConfig) -> Body:
    """`load_body` with every choice the task config makes about the body."""
    return load_body(xml, cfg.timestep, cfg.friction_cone, fall_reference=cfg.fall_reference,
                     filter_parent=cfg.filter_parent, floor_friction=cfg.floor_friction)


def load_body(xml: str, timestep: float | str, friction_cone: str = "model", *,
              fall_reference: str = "auto", filter_parent: str = "model",
              floor_friction: float = 0.0) -> Body:
    """Parse, check and complete a creature MJCF; ModelError (one line) when it does not fit.

    `timestep` (s) replaces the MJCF's own, unless it is 'model'. The arguments after
    `friction_cone` are the `task.` fields of the same names (docs/task.md).
    """
    _check_choice("fall_reference", fall_reference, FALL_REFERENCES)
    _check_choice("filter_parent", filter_parent, FILTER_PARENT_MODES)
    if not floor_friction >= 0.0:
        raise ConfigError(f"task.floor_friction must be >= 0, got {floor_friction!r}")
    try:
        spec = mujoco.MjSpec.from_string(xml)
    except ValueError as e:
        reraise_machine(e, "parsing the MJCF")
        raise ModelError(f"MJCF does not parse: {one_line(e)}") from e
    model = _compile(spec, "MJCF")
    roots = [j for j in range(model.njnt)
             if model.jnt_type[j] == _FREE and model.body_parentid[model.jnt_bodyid[j]] == 0]
    if not roots:
        raise ModelError("MJCF has no free-jointed root body (a child of worldbody with a "
                         "<freejoint/>)")
    if len(roots) > 1:
        raise ModelError(f"MJCF has {len(roots)} free-jointed root bodies; the task needs exactly one")
    free_elsewhere = [j for j in range(model.njnt) if model.jnt_type[j] == _FREE and j != roots[0]]
    if free_elsewhere:
        raise ModelError("MJCF has a free joint below the root body; only the root may be free")
    for j in range(model.njnt):
        if j != roots[0] and model.jnt_type[j] not in _HINGE_SLIDE:
            raise ModelError(f"joint {_name_of(model, mujoco.mjtObj.mjOBJ_JOINT, j)!r} is a ball "
                             "joint; below the free root the task supports hinge and slide joints")
    root_id = int(model.jnt_bodyid[roots[0]])
    if model.jnt_qposadr[roots[0]] != 0:
        raise ModelError("the root's free joint must be the first joint of the model")
    if model.nu == 0:
        raise ModelError("MJCF has no actuators: add one <motor> per hinge joint")
    for a in range(model.nu):
        joint = int(model.actuator_trnid[a, 0])
        if model.actuator_trntype[a] not in _JOINT_TRN or model.jnt_type[joint] not in _HINGE_SLIDE:
            raise ModelError(f"actuator {_name_of(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a)!r} "
                             "must drive a hinge or slide joint")
    creature = [b for b in range(model.nbody) if model.body_rootid[b] == root_id]
    others = [b for b in range(1, model.nbody) if model.body_rootid[b] != root_id]
    if others:
        raise ModelError("MJCF has bodies outside the creature's tree; worldbody must hold one "
                         "creature (static geoms such as the floor go on worldbody itself)")
    has_child = set(int(model.body_parentid[b]) for b in creature if b != root_id)
    leaves = [b for b in creature if b not in has_child and b != root_id]
    if not leaves:
        raise ModelError("the creature has no limbs: its root body has no child bodies")

    # name unnamed bodies so that their sites and sensors can be named after them
    spec_bodies = list(spec.bodies)  # worldbody first, then depth-first as compiled
    for b in creature:
        if not spec_bodies[b].name:
            spec_bodies[b].name = f"body{b}"
    root = spec_bodies[root_id].name
    feet = tuple(spec_bodies[b].name for b in leaves)
    sensors = {s.name for s in spec.sensors}
    sites = {s.name for s in spec.sites}
    for b, foot in zip(leaves, feet, strict=True):
        site = f"{foot}/foot"
        if site not in sites:
            spec_bodies[b].add_site(name=site, pos=[0.0, 0.0, 0.0], size=[0.01, 0.01, 0.01])
        for kind, suffix in ((mujoco.mjtSensor.mjSENS_FORCE, "force"),
                             (mujoco.mjtSensor.mjSENS_TORQUE, "torque")):
            if f"{foot}/{suffix}" not in sensors:
                spec.add_sensor(name=f"{foot}/{suffix}", type=kind,
                                objtype=mujoco.mjtObj.mjOBJ_SITE, objname=site)
    planes = [g for g in range(model.ngeom)
              if model.geom_bodyid[g] == 0 and model.geom_type[g] == _PLANE]
    if not planes:
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                size=[0.0, 0.0, 0.1], rgba=[0.8, 0.8, 0.8, 1.0])
    if timestep != MODEL_TIMESTEP:
        spec.option.timestep = timestep
    if friction_cone != "model":
        if friction_cone not in _CONES:
            raise ConfigError(f"task.friction_cone must be model, pyramidal or elliptic, got "
                              f"{friction_cone!r}")
        spec.option.cone = _CONES[friction_cone]
    if filter_parent == "on":
        spec.option.disableflags &= ~_FILTERPARENT
    elif filter_parent == "off":
        spec.option.disableflags |= _FILTERPARENT
    if floor_friction > 0.0:
        for geom in spec.worldbody.geoms:
            if geom.type == mujoco.mjtGeom.mjGEOM_PLANE:
                geom.friction = [floor_friction, geom.friction[1], geom.friction[2]]
    init_height = float(model.body_pos[root_id, 2])
    if init_height <= 0.0:
        raise ModelError(f"root body pos z is {init_height:g}; it must be the torso's initial "
                         "height above the floor (> 0)")
    check = _compile(spec, "MJCF with the task's sites and sensors")
    _check_sensors(check, feet)
    return _at_rest(spec, check, root, feet, init_height, fall_reference)


class RetimedWarning(UserWarning):
    """The task gives a body from another MJCF a timestep other than the file's own."""


def retiming(xml: str, cfg: TaskConfig, name: str = "MJCF") -> str | None:
    """One line saying what the task changes of the MJCF's own stepping (its timestep; the
    integrator is always kept) and how to keep the file's, or None when it changes nothing.
    For bodies brought from elsewhere: darlei's genomes are re-timed by design."""
    if cfg.timestep == MODEL_TIMESTEP:
        return None
    try:
        option = mujoco.MjSpec.from_string(xml).option
    except ValueError:
        return None  # the task says why in its own error
    if math.isclose(option.timestep, cfg.timestep, rel_tol=1e-6):  # as written to 7 digits
        return None
    integrator = mujoco.mjtIntegrator(option.integrator).name.removeprefix("mjINT_")
    return (f"{name}: the task steps it at task.timestep {cfg.timestep:.6g} s, not the file's "
            f"{option.timestep:.6g} s (its {integrator} integrator is kept), {cfg.substeps} "
            f"substeps per action ({cfg.substeps * cfg.timestep:.4g} s); set "
            f"task.timestep={MODEL_TIMESTEP} to keep the file's")


def warn_if_retimed(xml: str, cfg: TaskConfig, name: str, stacklevel: int = 2) -> None:
    """A RetimedWarning with `retiming`'s line, if any (`stacklevel` as warnings.warn's, from
    the caller)."""
    note = retiming(xml, cfg, name)
    if note is not None:
        warnings.warn(note, RetimedWarning, stacklevel=stacklevel + 1)


def _check_choice(name: str, value: str, options: tuple[str, ...]) -> None:
    if value not in options:
        raise ConfigError(f"task.{name} must be one of {', '.join(options)}, got {value!r}")


def _at_rest(spec: mujoco.MjSpec, model: mujoco.MjModel, root: str, feet: tuple[str, ...],
             init_height: float, fall_reference: str) -> Body:
    """The Body with its start gap, settled height and parent contacts measured on `model`."""
    data = rest.initial_data(model)
    gap = rest.start_gap(model, data)
    contacts = rest.parent_contacts(model, data)
    if fall_reference == "auto":
        fall_reference = "initial" if gap <= rest.STANDING_GAP else "settled"
    try:
        settled = rest.settle(model)
    except ModelError:
        if fall_reference == "settled":
            raise
        settled = float("nan")  # the paper's rule does not need it
    if contacts:
        warnings.warn(f"MJCF: {contacts} contacts between limbs and their parent at rest "
                      "(filterparent is disabled), so each such limb pushes on its parent; set "
                      "task.filter_parent=on to filter them, as DERL's training did",
                      ParentContactWarning, stacklevel=1)
    return Body(spec=spec, root=root, feet=feet, init_height=init_height, start_gap=gap,
                settled_height=settled, fall_reference=fall_reference,
                parent_contacts=contacts)


def _check_sensors(model: mujoco.MjModel, feet: tuple[str, ...]) -> None:
    """The foot sensors must be 3-D force/torque sensors on sites of the feet (a user's own
    sensors of those names included)."""
    for foot in feet:
        for suffix, kind in (("force", mujoco.mjtSensor.mjSENS_FORCE),
                             ("torque", mujoco.mjtSensor.mjSENS_TORQUE)):
            s = model.sensor(f"{foot}/{suffix}")
            if s.type[0] != int(kind) or s.dim[0] != 3:
                raise ModelError(f"sensor {foot}/{suffix} must be a {suffix} sensor")


def foot_sensor_columns(model: mujoco.MjModel, feet: tuple[str, ...], prefix: str = "") -> np.ndarray:
    """(F, 2, 3) sensordata columns of each foot's force (0) and torque (1)."""
    cols = np.empty((len(feet), 2, 3), dtype=np.int64)
    for i, foot in enumerate(feet):
        for k, suffix in enumerate(("force", "torque")):
            adr = int(model.sensor(f"{prefix}{foot}/{suffix}").adr[0])
            cols[i, k] = np.arange(adr, adr + 3)
    return cols
