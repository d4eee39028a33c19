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


def observe(pos: torch.Tensor, quat: torch.Tensor, lin_vel_world: torch.Tensor,
            ang_vel_local: torch.Tensor, to_target: torch.Tensor, joint_pos_unit: torch.Tensor,
            joint_vel_scaled: torch.Tensor, foot_wrench: torch.Tensor, actions: torch.Tensor,
            contact_force_scale: float, full_foot_wrench: bool
            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(obs, up projection, heading projection) for N envs.

    pos (N, 3) torso position (z above the floor); quat (N, 4); lin_vel_world (N, 3) as in a
    free joint's qvel; ang_vel_local (N, 3) likewise in the torso frame; to_target (N, 2)
    horizontal vector from the torso to the target; joint_pos_unit, joint_vel_scaled (N, A);
    foot_wrench (N, F, 2, 3) force and torque per foot; actions (N, A).
    """
    ax, ay, az = quat_axes(quat)
    rot = torch.stack((ax, ay, az), -1)  # columns are the torso axes
    lin_vel_local = torch.einsum("nij,ni->nj", rot, lin_vel_world)
    yaw, roll = yaw_roll(quat)
    dist = torch.linalg.vector_norm(to_target, dim=-1).clamp_min(1e-9)
    target_dir = to_target / dist.unsqueeze(-1)
    angle_to_target = wrap_angle(torch.atan2(to_target[:, 1], to_target[:, 0]) - yaw)
    up_proj = az[:, 2]
    heading_proj = ax[:, 0] * target_dir[:, 0] + ax[:, 1] * target_dir[:, 1]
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
