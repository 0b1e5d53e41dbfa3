"""Training targets of the RobustCap networks from a window's ground truth (never from observations).

The true root frame is the pelvis body orientation `gt_root_quat` (body -> world); the inputs'
root frame is the pelvis SENSOR's estimate of it (estimator.robustcap.features), which differs by
the strap placement and the sensor's errors: the networks learn that difference.
Per window (B, W, ...):
- `joints_root` (69): the 23 non-root joints minus the pelvis, in the true root frame (P1);
- `joints_cam` (69): the same offsets in the camera frame (P2), R_cam^T (p_j - p_0);
- `rot6d` (24 x 6): local rotations child -> parent in Zhou et al.'s 6D form
  (`estimator.rotations.matrix_to_sixd`: column 0, then column 1); joint 0's slot is the pelvis tilt,
  Rz(-heading) R_root (its heading about world vertical removed, heading of the body's +X), which
  root-frame forward kinematics does not use (P3);
- `bone_offsets_m` (24 x 3): the subject's parent-relative rest offsets, read from the ground truth
  (constant over time), so FK of the target rotations gives the target joints (P3's FK loss);
- `contact` (2): left/right foot contact (T1);
- `root_vel_root_mps` (3): pelvis velocity (central differences on the IMU clock, one-sided at the
  window's ends) in the true root frame (T2);
- `root_pos_cam_m` (3): the pelvis in the camera frame (T3).
"""

from __future__ import annotations

import torch

from sim.body.skeleton import NUM_JOINTS, PARENTS
from estimator.robustcap.features import heading_matrix
from estimator.rotations import matrix_to_sixd, quat_wxyz_to_matrix


def global_rotations(local: torch.Tensor, root: torch.Tensor) -> torch.Tensor:
    """(..., 24, 3, 3) local rotations (child -> parent) with the root's (..., 3, 3) -> body -> world."""
    out = [root]
    for j in range(1, NUM_JOINTS):
        out.append(out[PARENTS[j]] @ local[..., j, :, :])
    return torch.stack(out, dim=-3)


def fk_positions(local: torch.Tensor, offsets_m: torch.Tensor, root: torch.Tensor | None = None) -> torch.Tensor:
    """Differentiable forward kinematics of the joints over ANY bone offsets: (..., 24, 3, 3) local
    rotations, (..., 24, 3) offsets (broadcast: one subject per window), optional root rotation
    (identity: the root frame) -> (..., 24, 3) joint positions relative to the pelvis; joint 0's
    local slot is ignored. P3's FK loss uses it rather than `sim.body.kinematic_chain.KinematicChain
    .forward_rotmat` (which it matches on one skeleton, tests): that chain is built for one subject,
    goes through hinge angles (gradients inexact at gimbal lock) and costs more at training batch
    sizes (B x W poses)."""
    if root is None:
        root = torch.eye(3, dtype=local.dtype, device=local.device).expand(*local.shape[:-3], 3, 3)
    rots = [root]
    pos = [torch.zeros_like(offsets_m[..., 0, :]).expand(*local.shape[:-3], 3)]
    for j in range(1, NUM_JOINTS):
        p = PARENTS[j]
        pos.append(pos[p] + torch.einsum("...ij,...j->...i", rots[p], offsets_m[..., j, :]))
        rots.append(rots[p] @ local[..., j, :, :])
    return torch.stack(pos, dim=-2)


def window_targets(window: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """All targets of a batch of windows (B, W, ...), float32."""
    f = torch.float64
    root_R = quat_wxyz_to_matrix(window["gt_root_quat"].to(f))            # B W 3 3, body -> world
    joints = window["gt_joint_pos_m"].to(f)                                 # B W 24 3, world
    rel = joints - joints[..., :1, :]
    cam_R = window["camera_rotation_cam_to_world"].to(f)[:, None]           # B 1 3 3
    joints_root = torch.einsum("bwji,bwkj->bwki", root_R, rel)[..., 1:, :]
    joints_cam = torch.einsum("bwji,bwkj->bwki", cam_R, rel)[..., 1:, :]
    local = quat_wxyz_to_matrix(window["gt_joint_local_quat"].to(f))       # B W 24 3 3
    glob = global_rotations(local, root_R)
    parents = list(PARENTS[1:])
    bone = joints[..., 1:, :] - joints[..., parents, :]
    offsets = torch.einsum("bwkji,bwkj->bwki", glob[..., parents, :, :], bone).mean(dim=1)
    offsets = torch.cat([torch.zeros_like(offsets[:, :1]), offsets], dim=1)  # B 24 3
    tilt = heading_matrix(root_R).transpose(-1, -2) @ root_R
    rot6d = matrix_to_sixd(torch.cat([tilt[..., None, :, :], local[..., 1:, :, :]], dim=-3))
    t = window["time_s"].to(f)
    p = window["gt_root_pos_m"].to(f)
    vel = torch.empty_like(p)
    vel[:, 1:-1] = (p[:, 2:] - p[:, :-2]) / (t[:, 2:] - t[:, :-2])[..., None]
    vel[:, 0] = (p[:, 1] - p[:, 0]) / (t[:, 1] - t[:, 0])[..., None]
    vel[:, -1] = (p[:, -1] - p[:, -2]) / (t[:, -1] - t[:, -2])[..., None]
    vel_root = torch.einsum("bwji,bwj->bwi", root_R, vel)
    pos_cam = torch.einsum("bwji,bwj->bwi", cam_R, p - window["camera_position_m"].to(f)[:, None])
    B, W = t.shape
    out = {
        "joints_root": joints_root.reshape(B, W, -1), "joints_cam": joints_cam.reshape(B, W, -1),
        "rot6d": rot6d.reshape(B, W, -1), "bone_offsets_m": offsets,
        "contact": window["gt_foot_contact"].to(f), "root_vel_root_mps": vel_root,
        "root_pos_cam_m": pos_cam,
    }
    return {k: v.float() for k, v in out.items()}
