"""The observation of the locomotion task (DARLEI's, docs/task.md), as batched torch functions.

Layout, A = motors, F = feet:

    0        torso height (z above the floor)
    1:4      torso linear velocity in the torso frame
    4:7      torso angular velocity in the torso frame
    7        yaw, wrapped to (-pi, pi]
    8        roll, wrapped to (-pi, pi]
    9        angle to the target (direction to the target minus yaw), wrapped to (-pi, pi]
    10       up projection (z of the torso's z axis)
    11       heading projection (torso x axis . unit horizontal direction to the target)
    12:12+A  joint positions mapped from their range to [-1, 1]
    +A       joint velocities x dof_velocity_scale
    +2F      |force| of each foot, then |torque| of each foot, x contact_force_scale
             (full_foot_wrench: +6F, each foot's force (3) then torque (3), in the foot frame)
    +A       the actions of this step (after clipping)
"""

from __future__ import annotations

import math

import torch


def obs_dim(num_motors: int, num_feet: int, full_foot_wrench: bool) -> int:
    """12 + 3A + 2F (or + 6F with the full foot wrench)."""
    return 12 + 3 * num_motors + (6 if full_foot_wrench else 2) * num_feet


def foot_force_columns(num_motors: int, num_feet: int) -> slice:
    """The columns of each foot's |force| (x contact_force_scale) in this layout (without the
    full foot wrench)."""
    start = 12 + 2 * num_motors
    return slice(start, start + num_feet)


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Angles wrapped to (-pi, pi]."""
    return math.pi - torch.remainder(math.pi - a, 2.0 * math.pi)


def quat_axes(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The world-frame x, y, z axes of the frames with quaternions q (N, 4), w-x-y-z."""
    w, x, y, z = q.unbind(-1)
    ax = torch.stack((1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)), -1)
    ay = torch.stack((2 * (x * y - w * z), 1 - 2 * (x * x + z * z), 2 * (y * z + w * x)), -1)
    az = torch.stack((2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)), -1)
    return ax, ay, az


def yaw_roll(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Yaw and roll of the x-y-z Euler decomposition of q (N, 4), each in (-pi, pi]."""
    w, x, y, z = q.unbind(-1)
    roll = torch.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    yaw = torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return yaw, roll


def scale_to_unit(q: torch.Tensor, low: torch.Tensor, high: torch.Tensor) -> torch.Tensor:
    """Map positions from [low, high] to [-1, 1] (linearly; outside the range goes past +-1)."""
    return (2.0 * q - (high + low)) / (high - low)


# The rotation matrix's entries from the products q_i q_j (w, x, y, z = 0..3, flat index
# 4i + j), each the expression of `quat_axes`: the diagonal x, y, z as 1 - 2 (a + b), then
# 2 (a + b) and 2 (a - b) of the same three pairs. One gather and a few calls on (9, N) rows
# instead of ~60 small ones: the step's fixed cost is its number of torch calls.
_A = (10, 5, 5, 6, 11, 7, 6, 11, 7)  # yy xx xx | xy yz xz | xy yz xz
_B = (15, 15, 10, 3, 1, 2, 3, 1, 2)  # zz zz yy | wz wx wy | wz wx wy (subtracted)
# entry rows -> rot[n, i, j] = axis j's component i, row-major: x axis in rows 0 3 8,
# y axis in 6 1 4, z axis in 5 7 2
_ROT = (0, 6, 5, 3, 1, 7, 8, 4, 2)


def rotation_index(device: torch.device | str = "cpu") -> tuple[torch.Tensor, torch.Tensor]:
    """The gathers `rotation` needs, made once by a caller that calls it every step."""
    return (torch.tensor(_A + _B, device=device), torch.tensor(_ROT, device=device))


def rotation(q: torch.Tensor, index: tuple[torch.Tensor, torch.Tensor] | None = None
             ) -> tuple[torch.Tensor, torch.Tensor]:
    """(rot (N, 3, 3) with the torso axes as columns, entries (9, N)) of q (N, 4); the entries'
    rows are ax_x ay_y az_z | ax_y ay_z az_x | ay_x az_y ax_z (axis_component).

    Bit for bit `quat_axes`: the same products, sums and scalings (IEEE + and * commute,
    a - b is a + (-b) and 1 - c is -c + 1), the rows contiguous like its results."""
    pairs, to_rot = rotation_index(q.device) if index is None else index
    qt = q.T
    g = (qt.unsqueeze(1) * qt.unsqueeze(0)).flatten(0, 1).index_select(0, pairs)
    g[15:].neg_()
    e = (g[:9] + g[9:]).mul_(2)
    e[:3].neg_().add_(1)
    return e.T.index_select(1, to_rot).view(-1, 3, 3), e


def observe(pos: torch.Tensor, quat: torch.Tensor, lin_vel_world: torch.Tensor,
            ang_vel_local: torch.Tensor, to_target: torch.Tensor, joint_pos_unit: torch.Tensor,
            joint_vel_scaled: torch.Tensor, foot_wrench: torch.Tensor, actions: torch.Tensor,
            contact_force_scale: float, full_foot_wrench: bool,
            target_distance: torch.Tensor | None = None,
            index: tuple[torch.Tensor, torch.Tensor] | None = None
            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(obs, up projection, heading projection) for N envs.

    pos (N, 3) torso position (z above the floor); quat (N, 4); lin_vel_world (N, 3) as in a
    free joint's qvel; ang_vel_local (N, 3) likewise in the torso frame; to_target (N, 2)
    horizontal vector from the torso to the target; joint_pos_unit, joint_vel_scaled (N, A);
    foot_wrench (N, F, 2, 3) force and torque per foot; actions (N, A); target_distance (N,)
    the norm of to_target where the caller has it already; index: `rotation_index()`.
    """
    rot, e = rotation(quat, index)
    lin_vel_local = torch.bmm(lin_vel_world.unsqueeze(1), rot).squeeze(1)  # einsum nij,ni->nj
    # yaw = atan2(ax_y, ax_x), roll = atan2(ay_z, az_z): `yaw_roll`'s arguments exactly, and
    # contiguous as there, so that atan2 takes the same (vectorized) path
    yaw = torch.atan2(e[3], e[0])
    roll = torch.atan2(e[4], e[2])
    if target_distance is None:
        target_distance = torch.linalg.vector_norm(to_target, dim=-1)
    dist = target_distance.clamp_min(1e-9)
    target_dir = to_target / dist.unsqueeze(-1)
    angle_to_target = wrap_angle(torch.atan2(to_target[:, 1], to_target[:, 0]) - yaw)
    up_proj = e[2]
    heading_proj = e[0] * target_dir[:, 0] + e[3] * target_dir[:, 1]
    if full_foot_wrench:
        feet = foot_wrench.flatten(1) * contact_force_scale
    else:
        feet = torch.linalg.vector_norm(foot_wrench, dim=-1).transpose(1, 2).flatten(1)
        feet = feet * contact_force_scale
    obs = torch.cat((
        pos[:, 2:3], lin_vel_local, ang_vel_local, yaw.unsqueeze(-1), roll.unsqueeze(-1),
        angle_to_target.unsqueeze(-1), up_proj.unsqueeze(-1), heading_proj.unsqueeze(-1),
        joint_pos_unit, joint_vel_scaled, feet, actions,
    ), dim=-1)
    return obs, up_proj, heading_proj
