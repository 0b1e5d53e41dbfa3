"""From a motion plan (pelvis path, foot tracks, upper-body angles) to a pose sequence.

Clips are authored as plans: where the pelvis goes, where each foot is (a stance foot stays put),
and the upper body's hinge angles. Legs are then solved by closed-form inverse kinematics so that a
planted foot cannot slide: foot skate comes out zero by construction rather than tuned away.

A foot is described by its ball (the SMPL foot joint, the pivot of heel-off), its yaw, the pitch of
the foot segment (+ = heel raised) and the pitch of the toes; with both pitches zero the sole lies
flat on the floor.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from sim.frames import matrix_to_quat, quat
from sim.skeleton import JOINT_INDEX, JOINT_LIMITS, NUM_JOINTS, Skeleton


@dataclass
class FootTrack:
    """World-frame track of one foot: ball (T, 3) m, yaw/pitch/toe_pitch (T,) rad."""

    ball: np.ndarray
    yaw: np.ndarray
    pitch: np.ndarray
    toe_pitch: np.ndarray


@dataclass
class BodyPlan:
    """Everything a clip decides; `solve` turns it into local rotations and root positions."""

    fps: float
    pelvis_pos: np.ndarray  # (T, 3) pelvis joint, world
    pelvis_yaw: np.ndarray  # (T,) rad
    pelvis_pitch: np.ndarray  # (T,) rad, + leans forward
    pelvis_roll: np.ndarray  # (T,) rad, + drops the right side
    feet: dict[str, FootTrack]  # "l", "r"
    angles_deg: dict[str, np.ndarray] = field(default_factory=dict)  # joint -> (T, 3) hinge angles

    @property
    def num_frames(self) -> int:
        return self.pelvis_pos.shape[0]

    def set(self, joint: str, axis: str, values_deg) -> None:
        """Set one hinge angle track (axis 'x', 'y' or 'z') of an upper-body joint."""
        if joint not in self.angles_deg:
            self.angles_deg[joint] = np.zeros((self.num_frames, 3))
        k = JOINT_LIMITS[joint].order.lower().index(axis)
        self.angles_deg[joint][:, k] = np.broadcast_to(values_deg, (self.num_frames,))

    def add(self, joint: str, axis: str, values_deg) -> None:
        if joint not in self.angles_deg:
            self.set(joint, axis, 0.0)
        k = JOINT_LIMITS[joint].order.lower().index(axis)
        self.angles_deg[joint][:, k] += np.broadcast_to(values_deg, (self.num_frames,))


def pelvis_rotation(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> Rotation:
    return Rotation.from_euler("ZYX", np.stack([yaw, pitch, roll], axis=1))


def foot_rotations(track: FootTrack) -> tuple[np.ndarray, np.ndarray]:
    """Global rotation matrices (T, 3, 3) of the foot segment and the toes."""
    foot = Rotation.from_euler("ZY", np.stack([track.yaw, track.pitch], axis=1)).as_matrix()
    toe = Rotation.from_euler("ZY", np.stack([track.yaw, track.toe_pitch], axis=1)).as_matrix()
    return foot, toe


def ankle_positions(skel: Skeleton, side: str, track: FootTrack) -> np.ndarray:
    foot, _ = foot_rotations(track)
    return track.ball - foot @ skel.offsets_m[JOINT_INDEX[f"{side}_foot"]]


def max_reach_m(skel: Skeleton, side: str) -> float:
    """Hip-to-ankle distance with the knee straight (the IK's reach)."""
    o = skel.offsets_m
    return float(np.linalg.norm(o[JOINT_INDEX[f"{side}_knee"]] + o[JOINT_INDEX[f"{side}_ankle"]]))


def max_pelvis_height(skel: Skeleton, side: str, pelvis_xy: np.ndarray, rotation: Rotation,
                      ankle: np.ndarray, margin: float = 0.985) -> np.ndarray:
    """(T,) highest pelvis height at which that leg still reaches its ankle target."""
    hip_off = rotation.apply(skel.offsets_m[JOINT_INDEX[f"{side}_hip"]])
    reach = margin * max_reach_m(skel, side)
    horiz = np.linalg.norm(pelvis_xy + hip_off[:, :2] - ankle[:, :2], axis=1)
    vert = np.sqrt(np.maximum(reach**2 - horiz**2, 0.0))
    return ankle[:, 2] - hip_off[:, 2] + vert


def _knee_angle(o_knee: np.ndarray, o_ankle: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Knee flexion (rad, about +Y) that puts the ankle `dist` from the hip."""
    kx, ky, kz = o_knee
    ax, ay, az = o_ankle
    p = kx * ax + kz * az
    q = kx * az - kz * ax
    rhs = 0.5 * (dist**2 - o_knee @ o_knee - o_ankle @ o_ankle) - ky * ay
    m = np.hypot(p, q)
    phi = np.arctan2(q, p)
    theta = phi + np.arccos(np.clip(rhs / m, -1.0, 1.0))
    return np.maximum(theta, 0.0)


def _frame_from(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray:
    """(T, 3, 3) orthonormal frames with columns (primary, secondary made orthogonal, cross)."""
    a = primary / np.linalg.norm(primary, axis=-1, keepdims=True)
    b = secondary - np.sum(secondary * a, axis=-1, keepdims=True) * a
    b /= np.linalg.norm(b, axis=-1, keepdims=True)
    return np.stack([a, b, np.cross(a, b)], axis=-1)


def solve_leg(skel: Skeleton, side: str, pelvis_pos: np.ndarray, pelvis_rot: np.ndarray,
              track: FootTrack) -> dict[str, np.ndarray]:
    """Local rotation matrices (T, 3, 3) of hip, knee, ankle and toes for one leg."""
    o = skel.offsets_m
    o_hip, o_knee, o_ankle = (o[JOINT_INDEX[f"{side}_{n}"]] for n in ("hip", "knee", "ankle"))
    foot, toe = foot_rotations(track)
    ankle = track.ball - foot @ o[JOINT_INDEX[f"{side}_foot"]]
    hip = pelvis_pos + pelvis_rot @ o_hip
    d_pelvis = np.einsum("tji,tj->ti", pelvis_rot, ankle - hip)  # target in the pelvis frame
    theta = _knee_angle(o_knee, o_ankle, np.linalg.norm(d_pelvis, axis=1))
    knee = Rotation.from_euler("Y", theta[:, None]).as_matrix()
    leg_in_hip = o_knee + knee @ o_ankle  # ankle relative to hip in the (unrotated) hip frame
    # Knee axis: the foot's lateral axis (from its yaw), expressed in the pelvis frame.
    yaw_only = Rotation.from_euler("Z", track.yaw[:, None]).as_matrix()
    knee_axis = np.einsum("tji,tj->ti", pelvis_rot, yaw_only[:, :, 1])
    src = _frame_from(leg_in_hip, np.broadcast_to([0.0, 1.0, 0.0], leg_in_hip.shape))
    dst = _frame_from(d_pelvis, knee_axis)
    hip_local = dst @ np.swapaxes(src, 1, 2)
    shank_global = pelvis_rot @ hip_local @ knee
    ankle_local = np.swapaxes(shank_global, 1, 2) @ foot
    toe_local = np.swapaxes(foot, 1, 2) @ toe
    return {f"{side}_hip": hip_local, f"{side}_knee": knee, f"{side}_ankle": ankle_local,
            f"{side}_foot": toe_local}


def solve(plan: BodyPlan, skel: Skeleton) -> tuple[np.ndarray, np.ndarray]:
    """(local_quats (T, 24, 4), root_pos (T, 3)) realising the plan."""
    T = plan.num_frames
    local = np.zeros((T, NUM_JOINTS, 4))
    local[..., 0] = 1.0
    pelvis = pelvis_rotation(plan.pelvis_yaw, plan.pelvis_pitch, plan.pelvis_roll)
    local[:, 0] = quat(pelvis)
    for name, ang in plan.angles_deg.items():
        local[:, JOINT_INDEX[name]] = quat(
            Rotation.from_euler(JOINT_LIMITS[name].order, ang, degrees=True))
    pelvis_m = pelvis.as_matrix()
    for side in ("l", "r"):
        for name, mats in solve_leg(skel, side, plan.pelvis_pos, pelvis_m, plan.feet[side]).items():
            local[:, JOINT_INDEX[name]] = matrix_to_quat(mats)
    return local, plan.pelvis_pos.copy()


def smoothstep(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk 0 -> 1 ramp on u in [0, 1] (zero velocity and acceleration at both ends)."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)


def ramp(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Smooth 0 -> 1 between times t0 and t1."""
    return smoothstep((t - t0) / max(t1 - t0, 1e-9))

