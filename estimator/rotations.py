"""Rotation conversions in torch, thin wrappers over `roma` that pin the two conventions roma
leaves to the caller. Everything else (axis-angle, Euler, Procrustes) call roma directly.

- Quaternions: the project orders them (w, x, y, z) (`sim.frames`); roma orders them
  (x, y, z, w). These wrappers take and give (w, x, y, z).
- 6D (Zhou et al. 2019, "On the continuity of rotation representations"): the first two
  COLUMNS of the rotation matrix, column 0 then column 1 (as TransPose, PIP and RobustCap store
  them); back to a matrix by Gram-Schmidt (`roma.special_gramschmidt`). pytorch3d's and
  pytorch-kinematics' `matrix_to_rotation_6d` take the first two ROWS instead: a network trained on
  one layout and decoded with the other gives the transposed (inverse) rotation.
"""

from __future__ import annotations

import roma
import torch


def quat_wxyz_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) quaternions (w, x, y, z), normalised here -> (..., 3, 3) rotation matrices."""
    return roma.unitquat_to_rotmat(roma.quat_normalize(q[..., [1, 2, 3, 0]]))


def matrix_to_quat_wxyz(r: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation matrices -> (..., 4) quaternions (w, x, y, z), w >= 0."""
    q = roma.rotmat_to_unitquat(r)[..., [3, 0, 1, 2]]
    return torch.where(q[..., :1] < 0, -q, q)


def matrix_to_sixd(r: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 6): column 0, then column 1 (Zhou et al.'s layout)."""
    return r[..., :, :2].transpose(-1, -2).reshape(*r.shape[:-2], 6)


def sixd_to_matrix(d6: torch.Tensor) -> torch.Tensor:
    """(..., 6) two 3-vectors (any length, not parallel) -> (..., 3, 3) rotation matrices whose
    first column is the first vector normalised and whose second column lies in their plane."""
    return roma.special_gramschmidt(torch.stack([d6[..., :3], d6[..., 3:]], dim=-1))
