"""The CPU backend: N worlds of one model stepped by MuJoCo's native thread pool.

Built on `mujoco.batch.Batch`: its state rows (qpos, qvel, ctrl) and output fields (sensordata,
xpos, xquat) are live NumPy arrays, exposed here as zero-copy torch tensors, so a task reads and
writes them without copies and nothing loops over worlds in Python.

Two modes. By default (`current_outputs=True`, the protocol's contract) the batch is persistent
(one MjData per world) and every step ends with the position and velocity stages at the new
state (as `mj_step1`), which costs nothing extra because the next step continues from them.
With `current_outputs=False` the batch shares one MjData per thread (hot in cache) and skips
that final stage: qpos/qvel are current, while sensordata, xpos and xquat describe the state
before the last substep, exactly as MjData does after a plain `mj_step`. That is ~10 % cheaper
and is what the locomotion task uses: it reads the torso from qpos/qvel, and its force/torque
sensors (acceleration stage) lag one substep in both modes.
"""

from __future__ import annotations

import warnings

import mujoco
import numpy as np
import torch
from mujoco import batch as mjbatch

from darlei.errors import ConfigError
from darlei.memory import available_memory

_STAGE_NONE = int(mujoco.mjtStage.mjSTAGE_NONE)
_STAGE_VEL = int(mujoco.mjtStage.mjSTAGE_VEL)
_STAGE_ACC = int(mujoco.mjtStage.mjSTAGE_ACC)


def world_bytes(model: mujoco.MjModel, persistent: bool) -> int:
    """Memory one world of a batch needs, roughly (bytes).

    Every world keeps its state rows and the bound fields (qpos, qvel, ctrl, warm start,
    sensordata, xpos/xquat, warnings). A persistent batch also keeps a whole MjData per world:
    its buffer (`nbuffer`) and the part of its arena MuJoCo touches, which is far below the
    arena's size (`narena`, 14.7 MB by default, allocated but mostly never used): about 181 kB
    resident for a 6-body creature, under nbuffer + narena / 64.
    """
    n = model
    rows = (mujoco.mj_stateSize(n, mujoco.mjtState.mjSTATE_INTEGRATION) + n.nq + 3 * n.nv + n.nu
            + n.nsensordata + 7 * n.nbody)
    per = 8 * rows + 8 * int(mujoco.mjtWarning.mjNWARNING) + 1
    if persistent:
        data = mujoco.MjData(n)
        per += int(data.nbuffer) + int(n.narena) // 64
    return per


def _gb(n: float) -> str:
    return f"{n / 1e9:,.1f} GB" if n >= 1e8 else f"{n / 1e6:.1f} MB"


def check_memory(model: mujoco.MjModel, num_worlds: int, persistent: bool,
                 batches: int = 1) -> None:
    """ConfigError naming task.num_envs when `batches` batches of `num_worlds` worlds (one per
    worker) would not fit in the free memory: MuJoCo would otherwise fail with std::bad_alloc,
    or the kernel kill the process, part way."""
    have = available_memory()
    if have is None:
        return
    per = world_bytes(model, persistent)
    need = per * num_worlds * batches
    if need > have:
        what = f"{batches} workers x {num_worlds:,}" if batches > 1 else f"{num_worlds:,}"
        raise ConfigError(
            f"task.num_envs: {what} simulated worlds need about {_gb(need)} of memory "
            f"({per:,} bytes each) for the simulator alone, and this machine has {_gb(have)} "
            "available: lower task.num_envs" + (" or the workers" if batches > 1 else ""))


def _tensor(array: np.ndarray) -> torch.Tensor:
    """A torch view of a batch array (outputs are flagged read-only: views must not be written)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="The given NumPy array is not writable")
        return torch.from_numpy(array)


class CpuPhysics:
    """`BatchedPhysics` on `mujoco.batch.Batch` (see darlei.sim.base for the contract)."""

    def __init__(self, model: mujoco.MjModel, num_worlds: int, *, nthread: int = 0,
                 max_velocity: float = 100.0, current_outputs: bool = True) -> None:
        if num_worlds < 1:
            raise ValueError(f"num_worlds must be >= 1, got {num_worlds}")
        self.model = model
        self.num_worlds = num_worlds
        self.device = torch.device("cpu")
        self.max_velocity = float(max_velocity)
        self.current_outputs = current_outputs
        self._stage = _STAGE_VEL if current_outputs else _STAGE_NONE
        check_memory(model, num_worlds, persistent=current_outputs)
        self.batch = mjbatch.Batch(model, num_worlds, nthread, persistent=current_outputs)
        self.batch.reset()
        b = self.batch
        self._qpos_np, self._qvel_np = b.bind("qpos"), b.bind("qvel")
        self._ctrl_np, self._warm_np = b.bind("ctrl"), b.bind("qacc_warmstart")
        self._warning_np = b.warning  # (N, mjNWARNING, 2): lastinfo, count
        self._warning_np[...] = 0
        self._qpos, self._qvel, self._ctrl = map(_tensor, (self._qpos_np, self._qvel_np,
                                                            self._ctrl_np))
        self._outputs: dict[str, torch.Tensor] = {}
        self._output("sensordata")
        self._bad = np.zeros(num_worlds, dtype=bool)
        self._bad_t = torch.from_numpy(self._bad)
        self._scratch = np.empty(self._qvel_np.shape, dtype=self._qvel_np.dtype)

    @property
    def nthread(self) -> int:
        """Threads the batch steps on (the caller's included)."""
        return self.batch.nthread

    @property
    def qpos(self) -> torch.Tensor:
        return self._qpos

    @property
    def qvel(self) -> torch.Tensor:
        return self._qvel

    @property
    def ctrl(self) -> torch.Tensor:
        return self._ctrl

    def _output(self, name: str) -> torch.Tensor:
        """An output field, bound on first use: every bound output is copied out after each
        call, so fields nobody reads (the task never reads xpos/xquat) cost nothing."""
        out = self._outputs.get(name)
        if out is None:
            out = _tensor(self.batch.bind(name))
            self._outputs[name] = out
            # a newly bound output reads zero until the next call: fill it now (mj_forward, so
            # that no output of a shared MjData is left half computed)
            self.batch.forward(stage=_STAGE_ACC)
        return out

    @property
    def sensordata(self) -> torch.Tensor:
        return self._output("sensordata")

    @property
    def xpos(self) -> torch.Tensor:
        return self._output("xpos")

    @property
    def xquat(self) -> torch.Tensor:
        return self._output("xquat")

    def step(self, nstep: int) -> torch.Tensor:
        """Advance every world by nstep substeps; (N,) bool of the worlds that went unstable.

        A world is unstable when MuJoCo raised in it (it then kept its previous state), when a
        MuJoCo warning fired in it (bad qpos/qvel/qacc make MuJoCo reset it silently), or when
        any generalized velocity is NaN or above `max_velocity`. The returned tensor is reused by
        the next call.
        """
        bad = self._bad
        try:
            self.batch.step(nstep=nstep, stage=self._stage)
            bad[:] = False
        except mjbatch.SimulationError as e:
            bad[:] = False
            bad[e.ids] = True
        bad |= self._warning_np[:, :, 1].any(axis=1)
        # NaN compares False, so "not below the limit" catches it along with huge velocities
        np.abs(self._qvel_np, out=self._scratch)
        bad |= ~(self._scratch <= self.max_velocity).all(axis=1)
        return self._bad_t

    def set_state(self, ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """Overwrite worlds `ids`, zero their controls, warm start and warnings; run mj_forward.

        mj_forward (not just the velocity stage) so that force and torque sensors describe the
        applied state too.
        """
        idx = ids.cpu().numpy().astype(np.int64, copy=False)
        if idx.size == 0:
            return
        self._qpos_np[idx] = qpos.detach().cpu().numpy()
        self._qvel_np[idx] = qvel.detach().cpu().numpy()
        self._ctrl_np[idx] = 0.0
        self._warm_np[idx] = 0.0
        self._warning_np[idx] = 0
        try:
            self.batch.forward(idx, stage=_STAGE_ACC)
        except mjbatch.SimulationError as e:
            # a state that MuJoCo cannot even evaluate: report it as unstable at the next step
            self._warning_np[e.ids, 0, 1] = 1

    def close(self) -> None:
        """Drop the batch (its threads and MjData go with it)."""
        self.__dict__.pop("batch", None)
