"""Losses of the RobustCap networks (FACTS.md section 1): mean squared errors on joints, velocity and
position, binary cross-entropy on contact, and P3's 1 * rotation MSE + 100 * FK-position MSE.

P3's FK term runs forward kinematics of the predicted local rotations (Gram-Schmidt of the 6D
output, estimator.rotations) over the subject's bone offsets from the window's ground truth, in the root frame,
and compares the 23 joints with the root-frame targets.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from estimator.robustcap.targets import fk_positions
from estimator.rotations import sixd_to_matrix


def joint_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """MSE over (B, W, 69) root-relative joints (m^2)."""
    return F.mse_loss(pred, target)


def rotation_losses(pred6d: torch.Tensor, target6d: torch.Tensor, offsets_m: torch.Tensor,
                    joints_root: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(rotation MSE on the 6D values, FK-position MSE in m^2) of (B, W, 144) predictions against
    the targets, with (B, 24, 3) bone offsets and (B, W, 69) root-frame joints."""
    rot = F.mse_loss(pred6d, target6d)
    B, W = pred6d.shape[:2]
    R = sixd_to_matrix(pred6d.reshape(B, W, 24, 6))
    pos = fk_positions(R, offsets_m[:, None])[..., 1:, :].reshape(B, W, -1)
    return rot, F.mse_loss(pos, joints_root)


def contact_loss(logits: torch.Tensor, contact: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy of (B, W, 2) contact logits against 0/1 labels."""
    return F.binary_cross_entropy_with_logits(logits, contact)


def vector_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """MSE of (B, W, 3) velocities (m/s)^2 or positions m^2."""
    return F.mse_loss(pred, target)
