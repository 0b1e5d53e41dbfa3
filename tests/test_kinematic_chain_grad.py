"""The differentiable entry of the pytorch-kinematics chain: from local rotation matrices (what an
estimator produces) to joint, IMU and landmark positions, equal to MuJoCo and the numpy FK, with
gradients that reach every rotation and agree with finite differences."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import roma
import torch
from scipy.spatial.transform import Rotation

from sim.body.humanoid import qpos_from_pose
from sim.body.kinematic_chain import KinematicChain
from sim.body.kinematics import forward_kinematics
from sim.body.skeleton import JOINT_NAMES, NUM_JOINTS
from sim.frames import quat, quat_to_matrix


@pytest.fixture(scope="module")
def chain(humanoid):
    return KinematicChain(humanoid.skeleton)


def _poses(rng, batch):
    local = quat(Rotation.from_rotvec(rng.normal(0, 0.6, (batch * NUM_JOINTS, 3))), (batch, NUM_JOINTS))
    return rng.normal(0, 1, (batch, 3)), local


def test_rotmat_entry_matches_mujoco_and_numpy_fk(humanoid, chain):
    rng = np.random.default_rng(3)
    root, local = _poses(rng, 8)
    frames = chain.joint_frames + chain.imu_frames + chain.landmark_frames
    out = chain.forward_rotmat(torch.tensor(quat_to_matrix(local)), torch.tensor(root), frames).numpy()
    d = mujoco.MjData(humanoid.model)
    qpos = qpos_from_pose(humanoid, root, local[:, 0], local)
    for b in range(len(root)):
        d.qpos[:] = qpos[b]
        mujoco.mj_kinematics(humanoid.model, d)
        ref = np.concatenate([d.xpos[humanoid.body_ids], d.site_xpos[humanoid.imu_site_ids],
                              d.site_xpos[humanoid.landmark_site_ids]])
        assert np.abs(out[b] - ref).max() < 4e-8  # measured 1.8e-8 m (the MJCF's 9-digit offsets)
    _, joints = forward_kinematics(humanoid.skeleton, root, local)
    assert np.abs(out[:, :NUM_JOINTS] - joints).max() < 4e-8  # measured 1.4e-8 m
    # the same as the hinge-angle entry fed by the numpy decomposition
    same = chain.forward_pose(root, local[:, 0], local, frames).numpy()
    assert np.abs(out - same).max() < 1e-12


def test_rotmat_gradients_reach_every_rotation_and_match_finite_differences(chain):
    """Directional derivatives along right-multiplied small rotations (and root moves) of a
    weighted sum of positions: autograd against central differences."""
    rng = np.random.default_rng(4)
    root, local = _poses(rng, 2)
    base = torch.tensor(quat_to_matrix(local))
    root_t = torch.tensor(root)
    frames = chain.joint_frames + chain.landmark_frames
    weights = torch.tensor(rng.normal(0, 1, (2, len(frames), 3)))

    def energy(omega, shift):
        r = base @ roma.rotvec_to_rotmat(omega)
        return (chain.forward_rotmat(r, root_t + shift, frames) * weights).sum()

    omega = torch.zeros(2, NUM_JOINTS, 3, dtype=torch.float64, requires_grad=True)
    shift = torch.zeros(2, 3, dtype=torch.float64, requires_grad=True)
    g_omega, g_shift = torch.autograd.grad(energy(omega, shift), (omega, shift))
    assert torch.isfinite(g_omega).all() and torch.isfinite(g_shift).all()
    # every joint moves some frame (the hand landmarks hang below l_hand / r_hand)
    moved = g_omega.abs().amax(dim=(0, 2))
    assert (moved > 1e-3).all(), [n for n, m in zip(JOINT_NAMES, moved.tolist()) if m <= 1e-3]
    eps = 1e-6
    for _ in range(4):
        d_omega = torch.tensor(rng.normal(0, 1, omega.shape))
        d_shift = torch.tensor(rng.normal(0, 1, shift.shape))
        with torch.no_grad():
            plus = energy(eps * d_omega, eps * d_shift)
            minus = energy(-eps * d_omega, -eps * d_shift)
        numeric = float((plus - minus) / (2 * eps))
        analytic = float((g_omega * d_omega).sum() + (g_shift * d_shift).sum())
        assert analytic == pytest.approx(numeric, rel=1e-6, abs=1e-8)
