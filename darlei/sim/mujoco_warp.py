"""The GPU backend: N worlds of one model in MuJoCo Warp, all state on the device.

qpos, qvel, ctrl, sensordata, xpos and xquat are zero-copy torch views of MuJoCo Warp's arrays
(`wp.to_torch`), so the task and PPO never copy state to the host. One control step of `nstep`
substeps is captured once as a CUDA graph (per nstep) and replayed; on Warp's CPU device (tests)
the same kernels run as a plain loop.

The step matches the CPU backend (darlei.sim.mujoco_cpu) exactly in what the tensors mean: each
call continues from the position and velocity stages left by the previous call (`step2`, then
`step1` + `step2` for the other substeps) and ends with `step1` at the new state, so xpos, xquat
and position/velocity sensors are current while force/torque sensors keep the values of the last
substep. (MuJoCo Warp's `step1` zeroes all sensors, so the acceleration-stage columns are saved
and put back.) `set_state` runs a full forward pass, as the CPU backend's mj_forward.

Unstable worlds are flagged on the device after every substep: NaN or huge qpos/qacc, NaN qvel or
|qvel| > max_velocity (MuJoCo C resets such worlds with a warning). Buffer sizes come from
darlei.sim.warp_buffers. A contact or constraint overflow sets a bit in a one-int device word that
the host reads after each step (4 bytes; the task synchronises every step anyway): the step is then
undone from a device snapshot of the state, the buffer that overflowed doubles and the step runs
again, so no step with dropped contacts is ever returned and no world is flagged for it.

Kernels compile once per machine into a disk cache (DARLEI_WARP_CACHE, by default
~/.cache/darlei/warp), shared by every creature a worker trains.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import mujoco
import numpy as np
import torch

from darlei.errors import ModelError, SimulationError
from darlei.sim.warp_buffers import BufferSizes, choose_sizes

try:
    import mujoco_warp as mjw
    import warp as wp
except ImportError as e:  # pragma: no cover - exercised only without the extra
    raise ImportError("the warp backend needs mujoco_warp: pip install 'darlei[warp]'") from e

CACHE_ENV = "DARLEI_WARP_CACHE"
_CONTACT, _ROWS, _OTHER = 1, 2, 4
"""Bits of the host-visible overflow word: contact pool, constraint rows, other buffers."""
_STATE = ("qpos", "qvel", "act", "qacc_warmstart", "time")
"""The Data fields a step starts from (besides ctrl and the step1 stage it recomputes)."""
_MAX_GROWTH = 12
"""Doublings of a buffer within one step before giving up (4096x the first size)."""
_FATAL_OVERFLOW = int(mjw.OverflowType.NJMAX_NNZ | mjw.OverflowType.CCD | mjw.OverflowType.HFIELD
                      | mjw.OverflowType.EPA_HORIZON)
_MAXVAL = 1e10
"""MuJoCo's mjMAXVAL: a qpos or qacc beyond it counts as diverged (mj_checkPos / mj_checkAcc)."""


def kernel_cache_dir() -> Path:
    """The directory Warp keeps compiled kernels in: $DARLEI_WARP_CACHE or ~/.cache/darlei/warp."""
    return Path(os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "darlei" / "warp")


def init_warp() -> None:
    """Point Warp's kernel cache at the stable per-user directory, then initialize Warp once."""
    if wp.config.kernel_cache_dir is None:
        path = kernel_cache_dir()
        path.mkdir(parents=True, exist_ok=True)
        wp.config.kernel_cache_dir = str(path)
    wp.config.log_level = wp.LOG_WARNING if hasattr(wp, "LOG_WARNING") else wp.config.log_level
    wp.init()


@wp.kernel
def _flag_unstable(qpos: wp.array2d(dtype=float), qvel: wp.array2d(dtype=float),
                   qacc: wp.array2d(dtype=float), nefc: wp.array(dtype=int),
                   nacon: wp.array(dtype=int), ncollision: wp.array(dtype=int),
                   overflow: wp.array(dtype=int), njmax: int, naconmax: int, max_velocity: float,
                   fatal_mask: int, bad: wp.array(dtype=int), seen: wp.array(dtype=int)):
    w = wp.tid()
    flag = int(0)  # noqa: UP018 - a Warp variable, mutable inside loops
    for i in range(qpos.shape[1]):
        x = qpos[w, i]
        if not wp.isfinite(x) or wp.abs(x) > _MAXVAL:
            flag = 1
    for i in range(qvel.shape[1]):
        v = qvel[w, i]
        a = qacc[w, i]
        if not (wp.abs(v) <= max_velocity) or not wp.isfinite(a) or wp.abs(a) > _MAXVAL:
            flag = 1
    over = int(0)  # noqa: UP018
    if nacon[0] > naconmax or ncollision[0] > naconmax:
        over = over | _CONTACT
    if nefc[w] > njmax:
        over = over | _ROWS
    if (overflow[w] & fatal_mask) != 0:
        over = over | _OTHER
    if over != 0:
        wp.atomic_or(seen, 0, over)
    if flag != 0:
        bad[w] = 1


@wp.kernel
def _copy_columns(src: wp.array2d(dtype=float), cols: wp.array(dtype=int),
                  skip: wp.array(dtype=int), dst: wp.array2d(dtype=float)):
    w, j = wp.tid()
    if skip[w] == 0:
        c = cols[j]
        dst[w, c] = src[w, c]


def _acc_sensor_columns(m: mujoco.MjModel) -> np.ndarray:
    """sensordata columns of the acceleration-stage sensors (force, torque, accelerometer...)."""
    cols = [np.arange(m.sensor_adr[s], m.sensor_adr[s] + m.sensor_dim[s])
            for s in range(m.nsensor) if m.sensor_needstage[s] == mujoco.mjtStage.mjSTAGE_ACC]
    return np.concatenate(cols).astype(np.int32) if cols else np.zeros(0, np.int32)


def _wp_device(device: str | torch.device | None) -> wp.context.Device:
    if device is None:
        return wp.get_device("cuda:0" if wp.is_cuda_available() else "cpu")
    return wp.get_device(wp.device_from_torch(torch.device(device)))


class WarpPhysics:
    """`BatchedPhysics` on MuJoCo Warp (see darlei.sim.base for the contract)."""

    def __init__(self, model: mujoco.MjModel, num_worlds: int, *, max_velocity: float = 100.0,
                 device: str | torch.device | None = None,
                 sizes: BufferSizes | None = None) -> None:
        if num_worlds < 1:
            raise ValueError(f"num_worlds must be >= 1, got {num_worlds}")
        init_warp()
        self.model = model
        self.num_worlds = num_worlds
        self.max_velocity = float(max_velocity)
        self._wpdev = _wp_device(device)
        self.device = wp.device_to_torch(self._wpdev)
        self.use_graph = self._wpdev.is_cuda
        self.sizes = sizes or choose_sizes(model)
        self.nconmax, self.njmax = self.sizes.nconmax, self.sizes.njmax
        self.enlargements = 0
        """How often an overflow made a buffer grow (each time the step was undone and rerun)."""
        t0 = time.perf_counter()
        with wp.ScopedDevice(self._wpdev):
            try:
                self._m = mjw.put_model(model)
            except NotImplementedError as e:
                raise ModelError(f"MuJoCo Warp cannot simulate this model: {e}") from e
            self._m.opt.warn_overflow = 0  # overflows are flagged and handled here, not printed
            if self._wpdev.is_cuda and not wp.is_conditional_graph_supported():
                self._m.opt.graph_conditional = False  # CUDA < 12.4: solver loops on the host
            host = mujoco.MjData(model)
            mujoco.mj_forward(model, host)
            self._d = mjw.put_data(model, host, nworld=num_worlds, nconmax=self.nconmax,
                                   njmax=self.njmax)
            self._acc_cols = wp.array(_acc_sensor_columns(model), dtype=int)
            self._bad = wp.zeros(num_worlds, dtype=int)
            self._seen = wp.zeros(1, dtype=int)
            self._no_skip = wp.zeros(num_worlds, dtype=int)
            self._skip = wp.zeros(num_worlds, dtype=int)
            self._saved = wp.zeros_like(self._d.sensordata)
            self._snap = {k: wp.zeros_like(getattr(self._d, k)) for k in _STATE
                          if getattr(self._d, k).size > 0}
            wp.synchronize_device(self._wpdev)
        self._graphs: dict[int | str, object] = {}
        """CUDA graphs: one per substep count, and "reset" for set_state's forward pass."""
        self._warmed = False
        self._bind()
        self.setup_s = time.perf_counter() - t0
        """Seconds to upload the model and data (kernel compilation comes at the first step)."""
        self.first_step_s: float | None = None
        """Seconds of the first step: kernel compile/load (and graph capture on CUDA)."""

    @contextlib.contextmanager
    def _scope(self) -> Iterator[None]:
        """Run Warp work on this device, ordered after and before torch's current stream.

        Warp launches on its own CUDA stream; events (no host sync) make it wait for the torch
        writes (ctrl, set_state rows) and make torch wait for the step's results.
        """
        with wp.ScopedDevice(self._wpdev):
            if not self._wpdev.is_cuda:
                yield
                return
            torch_stream = wp.stream_from_torch(self.device)
            warp_stream = wp.get_stream(self._wpdev)
            warp_stream.wait_stream(torch_stream)
            yield
            torch_stream.wait_stream(warp_stream)

    # -- tensors -------------------------------------------------------------------------------
    def _bind(self) -> None:
        d = self._d
        self._qpos, self._qvel, self._ctrl = (wp.to_torch(a) for a in (d.qpos, d.qvel, d.ctrl))
        self._sensordata = wp.to_torch(d.sensordata)
        self._xpos, self._xquat = wp.to_torch(d.xpos), wp.to_torch(d.xquat)
        self._warm = wp.to_torch(d.qacc_warmstart)
        self._bad_t = wp.to_torch(self._bad)
        self._skip_t = wp.to_torch(self._skip)

    @property
    def qpos(self) -> torch.Tensor:
        return self._qpos

    @property
    def qvel(self) -> torch.Tensor:
        return self._qvel

    @property
    def ctrl(self) -> torch.Tensor:
        return self._ctrl

    @property
    def sensordata(self) -> torch.Tensor:
        return self._sensordata

    @property
    def xpos(self) -> torch.Tensor:
        return self._xpos

    @property
    def xquat(self) -> torch.Tensor:
        return self._xquat

    # -- stepping ------------------------------------------------------------------------------
    def _flag(self) -> None:
        d = self._d
        wp.launch(_flag_unstable, dim=self.num_worlds,
                  inputs=[d.qpos, d.qvel, d.qacc, d.nefc, d.nacon, d.ncollision, d.overflow,
                          d.njmax, d.naconmax, self.max_velocity, _FATAL_OVERFLOW],
                  outputs=[self._bad, self._seen])

    def _step1_keep_acc(self, skip: wp.array) -> None:
        """MuJoCo Warp's step1, then the acc-stage sensors put back (except in `skip` worlds)."""
        m, d = self._m, self._d
        ncols = self._acc_cols.shape[0]
        if ncols:
            wp.copy(self._saved, d.sensordata)
        mjw.step1(m, d)
        if ncols:
            wp.launch(_copy_columns, dim=(self.num_worlds, ncols),
                      inputs=[self._saved, self._acc_cols, skip], outputs=[d.sensordata])

    def _control_step(self, nstep: int) -> None:
        """nstep substeps from the step1 state, ending at step1 of the new state (graph body)."""
        m, d = self._m, self._d
        self._bad.zero_()
        self._seen.zero_()
        d.overflow.zero_()
        for name, snap in self._snap.items():
            wp.copy(snap, getattr(d, name))
        for k in range(nstep):
            if k > 0:
                mjw.step1(m, d)
            mjw.step2(m, d)
            self._flag()
        self._step1_keep_acc(self._no_skip)
        self._flag()

    def step(self, nstep: int) -> torch.Tensor:
        """Advance every world by nstep substeps; (N,) bool of the worlds that went unstable.

        The returned tensor is a fresh device tensor (it does not change with later calls).
        A step that overflowed a buffer is undone, the buffer doubles and the step reruns.
        """
        if nstep < 1:
            raise ValueError(f"nstep must be >= 1, got {nstep}")
        first = self.first_step_s is None
        t0 = time.perf_counter()
        with self._scope():
            self._until_fits(nstep, lambda: self._control_step(nstep), self._undo_step)
        if first:
            wp.synchronize_device(self._wpdev)
            self.first_step_s = time.perf_counter() - t0
        return self._bad_t.bool()

    def _undo_step(self) -> None:
        """Back to the state before the step (after its buffers grew): snapshot and step1."""
        for name, snap in self._snap.items():
            wp.copy(getattr(self._d, name), snap)
        mjw.forward(self._m, self._d)  # the step1 stage the step continues from

    def _launch(self, key: int | str, body: Callable[[], None]) -> None:
        """Run `body`, through its CUDA graph (captured on first use) when graphs are on."""
        if not self.use_graph:
            body()
            return
        if key not in self._graphs:
            self._graphs[key] = self._capture(body)
        wp.capture_launch(self._graphs[key])

    def _until_fits(self, key: int | str, body: Callable[[], None],
                    undo: Callable[[], None] | None = None) -> None:
        """Launch `body` until no buffer overflows: after an overflow the buffers that
        overflowed double, `undo` (if any) restores what `body` changed, and it runs again."""
        for _ in range(_MAX_GROWTH + 1):
            self._launch(key, body)
            seen = int(self._seen.numpy()[0])
            if not seen:
                return
            self._grow(seen)
            if undo is not None:
                undo()
        self._give_up()

    def _capture(self, body: Callable[[], None]) -> object:
        """A CUDA graph of `body`. The first capture loads the kernels by stepping a one-world
        copy (the real worlds do not move); captures load nothing else (not every module MuJoCo
        Warp defines)."""
        if not self._warmed:
            scratch = mjw.make_data(self.model, nworld=1, nconmax=self.nconmax, njmax=self.njmax)
            mjw.step2(self._m, scratch)
            mjw.step1(self._m, scratch)
            mjw.forward(self._m, scratch)
            wp.load_module(sys.modules[__name__], device=self._wpdev)
            wp.synchronize_device(self._wpdev)
            self._warmed = True
        with wp.ScopedCapture(device=self._wpdev, force_module_load=False) as capture:
            body()
        return capture.graph

    # -- overflow ------------------------------------------------------------------------------
    def _give_up(self) -> None:
        raise SimulationError(f"MuJoCo Warp buffers still overflow at nconmax={self.nconmax}, "
                              f"njmax={self.njmax} after {_MAX_GROWTH} doublings")

    def _grow(self, seen: int) -> None:
        """Double the buffers whose overflow bits are in `seen` (the state is kept)."""
        if seen & _OTHER:
            raise SimulationError("MuJoCo Warp overflowed a collision workspace (CCD, EPA or "
                                  "Jacobian non-zeros) that darlei does not size; see docs/warp.md")
        nconmax = self.nconmax * 2 if seen & _CONTACT else self.nconmax
        njmax = self.njmax * 2 if seen & _ROWS else self.njmax
        self._resize(nconmax, njmax)

    def _resize(self, nconmax: int, njmax: int) -> None:
        """New buffers of the given sizes; every array whose shape is unchanged carries over
        (the state among them, so views handed out stay valid). Derived fields need a pass."""
        with wp.ScopedDevice(self._wpdev):
            try:
                new = mjw.make_data(self.model, nworld=self.num_worlds, nconmax=nconmax,
                                    njmax=njmax)
            except (RuntimeError, MemoryError) as e:
                raise SimulationError(f"cannot enlarge MuJoCo Warp buffers to nconmax={nconmax}, "
                                      f"njmax={njmax}: {e}") from e
            for f in dataclasses.fields(new):
                old_a, new_a = getattr(self._d, f.name, None), getattr(new, f.name)
                if (isinstance(old_a, wp.array) and isinstance(new_a, wp.array)
                        and old_a.shape == new_a.shape and old_a.dtype == new_a.dtype):
                    setattr(new, f.name, old_a)
            self._d = new
            self.nconmax, self.njmax = nconmax, njmax
            self._saved = wp.zeros_like(new.sensordata)
            self._graphs.clear()
            self.enlargements += 1
        self._bind()

    # -- resets --------------------------------------------------------------------------------
    def set_state(self, ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """Overwrite worlds `ids`, zero their controls and warm start; run a forward pass.

        MuJoCo Warp has no per-world forward, so the pass runs over all worlds (it recomputes the
        other worlds' state unchanged) and their force/torque sensors are put back.
        """
        if ids.numel() == 0:
            return
        ids = ids.to(self.device, torch.int64)
        dtype = self._qpos.dtype
        self._qpos[ids] = qpos.to(self.device, dtype)
        self._qvel[ids] = qvel.to(self.device, dtype)
        self._ctrl[ids] = 0.0
        self._warm[ids] = 0.0
        self._skip_t.zero_()
        self._skip_t[ids] = 1
        with self._scope():
            self._until_fits("reset", self._reset_pass)  # the pass is idempotent: no undo

    def _reset_pass(self) -> None:
        """Forward pass of all worlds; the acc-stage sensors of the worlds not reset put back."""
        d = self._d
        self._seen.zero_()
        ncols = self._acc_cols.shape[0]
        if ncols:
            wp.copy(self._saved, d.sensordata)
        mjw.forward(self._m, d)
        if ncols:
            wp.launch(_copy_columns, dim=(self.num_worlds, ncols),
                      inputs=[self._saved, self._acc_cols, self._skip], outputs=[d.sensordata])
        self._flag()  # overflow bits (instability flags are cleared by the next step)

    def close(self) -> None:
        """Release the graphs and device arrays (torch views handed out keep theirs alive)."""
        self._graphs.clear()
        for name in ("_d", "_m", "_saved", "_bad", "_seen", "_skip", "_no_skip", "_qpos",
                     "_qvel", "_ctrl", "_sensordata", "_xpos", "_xquat", "_warm", "_bad_t",
                     "_skip_t"):
            self.__dict__.pop(name, None)
