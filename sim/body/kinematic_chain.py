"""The same skeleton as a differentiable `pytorch-kinematics` chain (for estimators and optimisers).

pytorch-kinematics loads one hinge per body, so each 3-DoF joint becomes three nested bodies with
one hinge each, in the joint's Euler order from `sim.body.skeleton.JOINT_LIMITS`; hinge angles are then
exactly `joint_angles_deg` in radians. The chain is rooted at the pelvis; the root pose is applied
here. The sites (IMUs, landmarks) are the ones `sim.body.anatomy` defines for the MuJoCo model.

Entries: `forward` from hinge angles, `forward_rotmat` from local rotation matrices (the form
estimators produce; decomposed into the hinge angles in torch with `roma`, so gradients reach
the rotations), `forward_pose` from numpy quaternion poses.
"""

from __future__ import annotations

import numpy as np
import pytorch_kinematics as pk
import pytorch_kinematics.mjcf as pk_mjcf
import roma
import torch
from dm_control import mjcf

from sim.body import anatomy
from sim.frames import rot
from sim.body.skeleton import JOINT_LIMITS, JOINT_NAMES, NUM_JOINTS, PARENTS, Skeleton

_AXES = {"X": "1 0 0", "Y": "0 1 0", "Z": "0 0 1"}


def _patch_pk_for_mujoco4() -> None:
    """pytorch-kinematics 0.10 keys its joint-type table by mujoco enum members, while mujoco 4
    reports joint types as numpy ints (`KeyError: np.int32(3)`); re-key the table by int."""
    table = pk_mjcf.JOINT_TYPE_MAP
    pk_mjcf.JOINT_TYPE_MAP = {int(k): v for k, v in table.items()}


_patch_pk_for_mujoco4()


def hinge_chain_xml(skel: Skeleton, straps=None) -> str:
    """MJCF of the skeleton with three single-hinge bodies per joint, pelvis at the origin; IMU
    sites where `straps` (see `sim.body.anatomy.StrapPlacement`; None: nominal) put them."""
    root = mjcf.RootElement(model="smpl_hinges")
    root.compiler.angle = "radian"
    root.compiler.boundmass = 1e-3
    root.compiler.boundinertia = 1e-6
    outer: dict[str, mjcf.Element] = {}  # the body that carries a joint's geoms, sites and children
    pelvis = root.worldbody.add("body", name="pelvis")
    outer["pelvis"] = pelvis
    for j in range(1, NUM_JOINTS):
        name = JOINT_NAMES[j]
        lim = JOINT_LIMITS[name]
        parent = outer[JOINT_NAMES[PARENTS[j]]]
        body = parent.add("body", name=name, pos=" ".join(f"{v:.9g}" for v in skel.offsets_m[j]))
        for k, axis in enumerate(lim.order):
            if k:
                body = body.add("body", name=f"{name}_{k}")
            lo, hi = np.radians(getattr(lim, axis.lower()))
            body.add("joint", name=f"{name}_{axis.lower()}", type="hinge", axis=_AXES[axis],
                     range=f"{lo:.6g} {hi:.6g}")
        outer[name] = body
    for site in anatomy.imu_sites(skel, straps) + anatomy.landmark_sites(skel):
        outer[site.body].add("site", name=site.name, pos=" ".join(f"{v:.9g}" for v in site.pos),
                             quat=" ".join(f"{v:.9g}" for v in site.quat))
    return root.to_xml_string()


class KinematicChain:
    """Differentiable forward kinematics of joints, IMU sites and landmarks for batches of poses.

    `forward` takes and returns torch tensors, so gradients flow from positions back to the hinge
    angles and the root pose (for estimators and optimisers); `forward_pose` is the numpy entry
    from quaternion poses, used to hold the chain against MuJoCo.
    """

    def __init__(self, skel: Skeleton | None = None, dtype: torch.dtype = torch.float64,
                 device: str = "cpu", straps=None):
        self.skeleton = skel or Skeleton()
        self.chain = pk.build_chain_from_mjcf(hinge_chain_xml(self.skeleton, straps), body="pelvis")
        self.chain = self.chain.to(dtype=dtype, device=device)
        self.dtype, self.device = dtype, device
        self.joint_frames = list(JOINT_NAMES)
        self.imu_frames = [f"imu_{n}" for n in anatomy.IMU_NAMES]
        self.landmark_frames = [f"lm_{n}" for n in anatomy.LANDMARK_NAMES]
        names = self.chain.get_joint_parameter_names()
        # Order of our (joint, axis) hinge angles within the chain's parameter vector.
        wanted = [f"{n}_{a.lower()}" for n in JOINT_NAMES[1:] for a in JOINT_LIMITS[n].order]
        self._param_index = torch.tensor([names.index(w) for w in wanted], device=device)
        self.num_angles = len(wanted)

    def hinge_angles(self, local_quats: np.ndarray) -> np.ndarray:
        """(B, 24, 4) local rotations -> (B, 69) hinge angles (rad) in our joint/axis order."""
        q = np.asarray(local_quats, float)
        cols = [rot(q[:, j]).as_euler(JOINT_LIMITS[n].order) for j, n in enumerate(JOINT_NAMES) if j]
        return np.concatenate(cols, axis=1)

    def forward(self, angles_rad: torch.Tensor, root_pos_m: torch.Tensor, root_quat: torch.Tensor,
                frames: list[str]) -> torch.Tensor:
        """World positions (B, len(frames), 3) of named frames from hinge angles (B, 69) in
        `hinge_angles` order, root positions (B, 3) and root quaternions (B, 4, w x y z); all
        torch tensors, differentiable in each."""
        r = pk.transforms.quaternion_to_matrix(root_quat / root_quat.norm(dim=-1, keepdim=True))
        return torch.einsum("bij,bfj->bfi", r, self._pelvis_frame_positions(angles_rad, frames)) + root_pos_m[:, None, :]

    def _pelvis_frame_positions(self, angles_rad: torch.Tensor, frames: list[str]) -> torch.Tensor:
        theta = angles_rad.new_zeros(angles_rad.shape[0], len(self._param_index))
        theta = theta.index_copy(1, self._param_index, angles_rad)
        tfs = self.chain.forward_kinematics(theta, frame_indices=self.chain.get_frame_indices(*frames))
        return torch.stack([tfs[f].get_matrix()[:, :3, 3] for f in frames], dim=1)

    def hinge_angles_torch(self, local_rotmat: torch.Tensor) -> torch.Tensor:
        """(B, 24, 3, 3) local rotation matrices -> (B, 69) hinge angles (rad) in `hinge_angles`
        order, in torch (roma's intrinsic Euler decomposition, the same as scipy's `as_euler` with
        upper-case axes). Positions are exact for any rotation; gradients are exact away from each
        joint's gimbal lock (middle angle +-90 deg: the orders put the smallest range in the middle,
        so common poses stay far from it; a shoulder twisted by 90 deg reaches it)."""
        cols = [roma.rotmat_to_euler(JOINT_LIMITS[n].order, local_rotmat[:, j]) for j, n in enumerate(JOINT_NAMES) if j]
        return torch.cat(cols, dim=1)

    def forward_rotmat(self, local_rotmat: torch.Tensor, root_pos_m: torch.Tensor, frames: list[str]) -> torch.Tensor:
        """Positions (B, len(frames), 3) of named frames from local rotation matrices (B, 24, 3, 3)
        child -> parent, whose joint 0 is the root orientation (pelvis body -> output frame, the
        project's convention), and root (pelvis joint) positions (B, 3) in the output frame; torch
        in and out, gradients reach every rotation and the root position."""
        angles = self.hinge_angles_torch(local_rotmat)
        local = self._pelvis_frame_positions(angles, frames)
        return torch.einsum("bij,bfj->bfi", local_rotmat[:, 0], local) + root_pos_m[:, None, :]

    def forward_pose(self, root_pos: np.ndarray, root_quat: np.ndarray, local_quats: np.ndarray,
                     frames: list[str]) -> torch.Tensor:
        """`forward` from numpy poses: root position (B, 3), root quaternion (B, 4), local
        rotations (B, 24, 4)."""
        def tensor(x):
            return torch.as_tensor(np.asarray(x, float), dtype=self.dtype, device=self.device)

        return self.forward(tensor(self.hinge_angles(local_quats)), tensor(root_pos), tensor(root_quat), frames)
