"""Genome -> MjSpec -> MJCF text / MjModel, following the cross-team conventions.

The model holds one creature standing above a floor plane "floor" (z = 0) under a light, so the
file opens in MuJoCo's viewer as it is. Root body "torso/0" with free joint "root"; limb bodies
"limb/<id>" with hinges "limbx/<id>" / "limby/<id>" (class normal_joint, as DERL); one motor
per hinge named like it, gear from the genome, ctrlrange [-1, 1]; on every foot (leaf limb) B a
site "B/foot" with force and torque sensors "B/force", "B/torque". Parent-child contacts are
filtered (filterparent, as DERL trains), and twins that overlap at their shared pivot get an
`<exclude>` (Q12: kept in the model, unlike DERL's training).
"""

from __future__ import annotations

import mujoco
import numpy as np

from darlei.config import MorphologyConfig
from darlei.errors import GenomeError, one_line
from darlei.faults import reraise_machine
from darlei.morphology import geometry
from darlei.morphology.genome import Genome

TIMESTEP = 0.005
"""DERL's template timestep; the task overrides it with TaskConfig.timestep."""


def body_name(limb_id: int | None) -> str:
    return "torso/0" if limb_id is None else f"limb/{limb_id}"


def joint_name(limb_id: int, axis: str) -> str:
    return f"limb{axis}/{limb_id}"


def torso_height(genome: Genome, cfg: MorphologyConfig) -> float:
    """Initial torso z: the lowest point of the zero pose sits floor_clearance above the floor."""
    return round(cfg.floor_clearance - geometry.lowest_z(genome), 9)


def _defaults(spec: mujoco.MjSpec) -> mujoco.MjsDefault:
    main = spec.default
    main.geom.condim = 3
    main.geom.friction = [0.7, 0.1, 0.1]
    main.actuator.ctrlrange = [-1.0, 1.0]
    main.actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    joint = spec.add_default("normal_joint", main)
    joint.joint.type = mujoco.mjtJoint.mjJNT_HINGE
    joint.joint.damping = [1.0, 0.0, 0.0]
    joint.joint.stiffness = [1.0, 0.0, 0.0]
    joint.joint.armature = 1.0
    joint.joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    joint.joint.solimp_limit = [0.0, 0.99, 0.01, 0.5, 2.0]
    return joint


def _scene(spec: mujoco.MjSpec) -> None:
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=512, height=512,
                     rgb1=[0.1, 0.2, 0.3], rgb2=[0.2, 0.3, 0.4])
    grid = spec.add_material(name="grid", texrepeat=[1.0, 1.0], texuniform=True,
                             reflectance=0.2)
    grid.textures = ["", "grid"] + [""] * 8
    spec.add_material(name="self", rgba=[0.7, 0.5, 0.3, 1.0])
    spec.worldbody.add_light(name="light", pos=[0.0, 0.0, 8.0], dir=[0.0, 0.0, -1.0],
                             type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
                            material="grid")


def _side_camera_quat() -> list[float]:
    x = np.array([1.0, 0.0, 0.0])
    y = np.array([0.0, 1.0, 2.0]) / np.sqrt(5.0)
    mat = np.column_stack([x, y, np.cross(x, y)]).reshape(-1)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, mat)
    return [round(float(q), 9) for q in quat]


def to_spec(genome: Genome, cfg: MorphologyConfig) -> mujoco.MjSpec:
    """The creature as an MjSpec (not yet compiled)."""
    spec = mujoco.MjSpec()
    spec.modelname = genome.id
    spec.compiler.degree = True
    spec.option.timestep = TIMESTEP
    joint_class = _defaults(spec)
    _scene(spec)

    torso = spec.worldbody.add_body(name="torso/0", pos=[0.0, 0.0, torso_height(genome, cfg)])
    torso.add_freejoint(name="root")
    torso.add_geom(name="torso/0", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                   size=[genome.torso_radius, 0, 0], density=genome.torso_density,
                   material="self")
    torso.add_camera(name="side", pos=[0.0, -7.0, 2.0], quat=_side_camera_quat(),
                     mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM)

    frames = geometry.frames(genome)
    leaves = {limb.id for limb in genome.leaves()}
    bodies: dict[int | None, mujoco.MjsBody] = {None: torso}
    joints: list[tuple[str, float]] = []
    r = genome.limb_radius

    def build(parent_id: int | None) -> None:  # depth first: motors follow joint order
        for limb in genome.children(parent_id):
            f = frames[limb.id]
            body = bodies[parent_id].add_body(name=body_name(limb.id), pos=list(f.local_pos))
            bodies[limb.id] = body
            for hinge in limb.hinges:
                name = joint_name(limb.id, hinge.axis)
                body.add_joint(joint_class, name=name, type=mujoco.mjtJoint.mjJNT_HINGE,
                               pos=list(geometry.scale(-r, f.u)),
                               axis=list(geometry.hinge_axis(genome, limb, hinge.axis)),
                               range=[float(hinge.range[0]), float(hinge.range[1])])
                joints.append((name, hinge.gear))
            body.add_geom(name=body_name(limb.id), type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                          fromto=[0.0, 0.0, 0.0, *geometry.scale(r + limb.length, f.u)],
                          size=[r, 0, 0], density=genome.limb_density, material="self")
            if limb.id in leaves:
                body.add_site(name=f"{body_name(limb.id)}/foot", size=[r * 0.2, 0, 0])
            build(limb.id)

    build(None)
    for name, gear in joints:
        spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          gear=[gear, 0, 0, 0, 0, 0])
    for limb in genome.leaves():
        b = body_name(limb.id)
        for kind, typ in (("force", mujoco.mjtSensor.mjSENS_FORCE),
                          ("torque", mujoco.mjtSensor.mjSENS_TORQUE)):
            spec.add_sensor(name=f"{b}/{kind}", type=typ, objtype=mujoco.mjtObj.mjOBJ_SITE,
                            objname=f"{b}/foot")
    for a, b in geometry.overlapping_pairs(genome):
        if geometry.allowed_overlap(genome, a, b):
            spec.add_exclude(name=f"{body_name(a)}:{body_name(b)}", bodyname1=body_name(a),
                             bodyname2=body_name(b))
    return spec


def _compile(genome: Genome, spec: mujoco.MjSpec) -> mujoco.MjModel:
    """Compile, turning MuJoCo's compiler error (ValueError, several lines) into a GenomeError.

    The genome loader refuses absurd numbers, but a genome built in code (or a combination of
    sane numbers MuJoCo still refuses) must fail as bad input too, not as a traceback.
    """
    try:
        return spec.compile()
    except ValueError as e:
        reraise_machine(e, f"compiling genome {genome.id}")  # no memory: not the genome's fault
        raise GenomeError(f"genome {genome.id} does not compile in MuJoCo: {one_line(e)}") from None


def to_model(genome: Genome, cfg: MorphologyConfig) -> mujoco.MjModel:
    return _compile(genome, to_spec(genome, cfg))


def to_xml(genome: Genome, cfg: MorphologyConfig) -> str:
    """MJCF text; byte-identical for equal genomes (and the same config)."""
    spec = to_spec(genome, cfg)
    _compile(genome, spec)
    return spec.to_xml()


def genome_xml(genome_json: str, cfg: MorphologyConfig) -> str:
    """The MJCF of a genome stored as JSON text (what a training job carries)."""
    return to_xml(Genome.from_json(genome_json), cfg)
