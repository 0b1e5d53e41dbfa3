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
from scipy.ndimage import gaussian_filter1d
from scipy.spatial.transform import Rotation

from sim.frames import euler_matrix, euler_quat, frame_from_axes, matrix_to_quat
from sim.body.kinematics import foot_point_positions, forward_kinematics
from sim.body.skeleton import JOINT_INDEX, JOINT_LIMITS, NUM_JOINTS, Skeleton


@dataclass
class FootTrack:
    """World-frame track of one foot: ball (T, 3) m, yaw/pitch/toe_pitch (T,) rad."""

    ball: np.ndarray
    yaw: np.ndarray
    pitch: np.ndarray
    toe_pitch: np.ndarray
    swing: np.ndarray | None = None  # (T,) bool: frames the solver fills in joint space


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
    swing_knee_deg: float = 60.0  # peak knee flexion of a swinging leg
    retraction_radps: float | np.ndarray = 0.0  # hip extension rate stopped at initial contact
    # (the impact): one value, or (T,) read at each landing frame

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
    foot = euler_matrix("ZY", np.stack([track.yaw, track.pitch], axis=1))
    toe = euler_matrix("ZY", np.stack([track.yaw, track.toe_pitch], axis=1))
    return foot, toe


def ankle_positions(skel: Skeleton, side: str, track: FootTrack) -> np.ndarray:
    foot = euler_matrix("ZY", np.stack([track.yaw, track.pitch], axis=1))  # as foot_rotations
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
    knee = euler_matrix("Y", theta[:, None])
    leg_in_hip = o_knee + knee @ o_ankle  # ankle relative to hip in the (unrotated) hip frame
    # Knee axis: the foot's lateral axis (from its yaw), expressed in the pelvis frame.
    yaw_only = euler_matrix("Z", track.yaw[:, None])
    knee_axis = np.einsum("tji,tj->ti", pelvis_rot, yaw_only[:, :, 1])
    src = frame_from_axes(leg_in_hip, np.broadcast_to([0.0, 1.0, 0.0], leg_in_hip.shape))
    dst = frame_from_axes(d_pelvis, knee_axis)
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
    pelvis = np.stack([plan.pelvis_yaw, plan.pelvis_pitch, plan.pelvis_roll], axis=1)  # as pelvis_rotation
    local[:, 0] = euler_quat("ZYX", pelvis, canonical=True)
    for name, ang in plan.angles_deg.items():
        local[:, JOINT_INDEX[name]] = euler_quat(JOINT_LIMITS[name].order, np.deg2rad(ang), canonical=True)
    pelvis_m = euler_matrix("ZYX", pelvis)
    for side in ("l", "r"):
        for name, mats in solve_leg(skel, side, plan.pelvis_pos, pelvis_m, plan.feet[side]).items():
            local[:, JOINT_INDEX[name]] = matrix_to_quat(mats)
        if plan.feet[side].swing is not None:
            _swing_in_joint_space(skel, plan, local, side)
    return local, plan.pelvis_pos.copy()


_LEG_JOINTS = ("hip", "knee", "ankle", "foot")
MIN_TOE_CLEARANCE_M = 0.01
SWING_DORSIFLEXION_DEG = 25.0


def _hermite5(p0, v0, a0, p1, v1, a1, u):
    """Quintic Hermite between p0 -> p1 matching slopes v and second derivatives a (per unit u)
    at both ends, so a joined trajectory is continuous up to acceleration."""
    u = u[:, None]
    u2, u3, u4, u5 = u**2, u**3, u**4, u**5
    h0 = 1 - 10 * u3 + 15 * u4 - 6 * u5
    h1 = u - 6 * u3 + 8 * u4 - 3 * u5
    h2 = 0.5 * (u2 - 3 * u3 + 3 * u4 - u5)
    h3 = 10 * u3 - 15 * u4 + 6 * u5
    h4 = -4 * u3 + 7 * u4 - 3 * u5
    h5 = 0.5 * (u3 - 2 * u4 + u5)
    return h0 * p0 + h1 * v0 + h2 * a0 + h3 * p1 + h4 * v1 + h5 * a1


def _bump(u: np.ndarray) -> np.ndarray:
    """0 -> 1 -> 0 on [0, 1] with zero slope and curvature at both ends."""
    return np.sin(np.pi * np.clip(u, 0.0, 1.0)) ** 2


def _intervals(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return list(zip(edges[::2], edges[1::2]))  # [start, stop)


CONTACT_PULSE_S = 0.05  # the retraction is stopped over this long at initial contact
RETRACTION_WINDOW_S = 0.3


def contact_retraction(n: int, fps: float, rate_radps: float) -> np.ndarray:
    """(n - 1,) extra hip flexion (rad) over a swing's inner frames: late in the swing the leg
    is carried a little further forward, then retracted (hip extending at `rate_radps`) and
    stopped over CONTACT_PULSE_S as the foot lands. Swing-leg retraction before touch-down is what
    legs do (Seyfarth, Geyer & Herr 2003, J Exp Biol 206, "Swing-leg retraction: a simple control
    model for stable running"); its abrupt stop at contact is the impact a shank accelerometer
    shows. Zero with zero rate and acceleration at both ends of the swing, so it joins stance
    smoothly, and defined in seconds, so it is the same at any plan rate."""
    if rate_radps == 0.0 or n < 4:
        return np.zeros(max(n - 1, 0))
    dt = 1.0 / fps
    window = min(RETRACTION_WINDOW_S, 0.8 * n * dt)
    pulse = min(CONTACT_PULSE_S, 0.3 * window)
    t_rel = (np.arange(1, n) - n) * dt  # inner frames, seconds before the landing frame
    flex = _bump((t_rel + window) / (0.5 * window))  # carried forward in the first half
    back = smoothstep((t_rel + 0.5 * window) / (0.5 * window - pulse)) * (1 - smoothstep((t_rel + pulse) / pulse))
    back[t_rel < -0.5 * window] = 0.0
    rate = rate_radps * (flex * back.sum() / max(flex.sum(), 1e-12) - back)
    return np.cumsum(rate) * dt


def _swing_in_joint_space(skel: Skeleton, plan: BodyPlan, local: np.ndarray, side: str) -> None:
    """Replace a swinging leg's IK by smooth joint trajectories: each hinge angle follows a cubic
    Hermite from lift-off to touch-down matching the stance angles and rates at both ends, plus a
    knee flexion (and matching ankle) bump peaking mid-swing. The knee bump grows where a foot
    would pass closer than MIN_TOE_CLEARANCE_M to the floor."""
    T = local.shape[0]
    names = [f"{side}_{j}" for j in _LEG_JOINTS]
    ids = [JOINT_INDEX[n] for n in names]
    orders = [JOINT_LIMITS[n].order for n in names]
    limits = [np.radians(JOINT_LIMITS[n].ranges_in_order_deg()) for n in names]
    angles = [Rotation.from_quat(local[:, i], scalar_first=True).as_euler(o) for i, o in zip(ids, orders)]
    base = [a.copy() for a in angles]
    knee_axis = orders[1].index("Y")
    ankle_axis = orders[2].index("Y")
    spans = []
    for start, stop in _intervals(plan.feet[side].swing):
        a, b = start - 1, stop  # last stance frame before, first stance frame after
        if a < 2 or b > T - 3:
            continue
        n = b - a
        u = np.arange(1, n) / n
        for ang, src in zip(base, angles):  # rates of the stance ends, per unit u (second-order
            # one-sided differences, so the swing joins stance continuous in velocity)
            v0 = (3 * src[a] - 4 * src[a - 1] + src[a - 2]) * 0.5 * n
            v1 = (-3 * src[b] + 4 * src[b + 1] - src[b + 2]) * 0.5 * n
            ang[a + 1:b] = _hermite5(src[a], v0, 0.0, src[b], v1, 0.0, u)
        spans.append((a, b, u))
    hip_axis = orders[0].index("Y")
    early = {a: _bump(u**0.85) for a, b, u in spans}  # peaks 40 % into the swing
    knee_bump = {a: max(0.0, plan.swing_knee_deg
                        - np.degrees(base[1][a + 1:b, knee_axis][np.argmax(early[a])]))
                 for a, b, u in spans}
    hip_bump = {a: 10.0 for a, b, u in spans}
    rate = np.broadcast_to(plan.retraction_radps, (T,))
    retract = {a: contact_retraction(b - a, plan.fps, float(rate[b])) for a, b, u in spans}
    active = spans
    low = np.full(T, np.inf)
    chain = (f"{side}_foot",)  # the soles hang on the foot and ankle: FK of this leg only
    for _ in range(16):
        for a, b, u in active:  # only spans whose bumps changed are recomputed
            for ang, smooth in zip(angles, base):
                ang[a + 1:b] = smooth[a + 1:b]
            angles[1][a + 1:b, knee_axis] += np.radians(knee_bump[a]) * early[a]
            angles[0][a + 1:b, hip_axis] -= np.radians(hip_bump[a]) * _bump(u) + retract[a]
            # the foot comes up to neutral early in the swing, for toe clearance
            angles[2][a + 1:b, ankle_axis] -= np.radians(SWING_DORSIFLEXION_DEG) * early[a]
            taper = smoothstep(u / 0.15) * smoothstep((1 - u) / 0.15)
            for ang, lim in zip(angles, limits):  # the humanoid's joints stop at their ranges
                free = ang[a + 1:b].copy()
                ang[a + 1:b] = soft_clip(free, lim[:, 0], lim[:, 1], SOFT_LIMIT_RAD)
                # A Hermite leaving stance fast turns sharply where it meets a limit: there, smooth
                # the inner swing over SWING_SMOOTH_S (an average of in-range angles stays in range).
                hit = np.abs(ang[a + 1:b] - free).max(axis=0) > np.radians(0.5)
                if hit.any():
                    blurred = gaussian_filter1d(ang[a:b + 1], SWING_SMOOTH_S * plan.fps, axis=0, mode="nearest")
                    ang[a + 1:b, hit] += taper[:, None] * (blurred[1:-1, hit] - ang[a + 1:b, hit])
        # Only the spans that changed are converted and measured again (row by row, the same
        # numbers as converting every swing frame each round).
        inner = np.zeros(T, bool)
        for a, b, u in active:
            inner[a + 1:b] = True
        for i, o, ang in zip(ids, orders, angles):
            local[inner, i] = euler_quat(o, ang[inner], canonical=True)
        glob, pos = forward_kinematics(skel, plan.pelvis_pos[inner], local[inner], joints=chain)
        soles = foot_point_positions(skel, glob, pos, sides=(side,))
        low[inner] = np.minimum(soles[f"{side}_heel"][:, 2], soles[f"{side}_ball"][:, 2])
        # clearance counts mid-swing; near lift-off and touch-down the foot is meant to be low
        need = {a: np.where((u > 0.15) & (u < 0.75), MIN_TOE_CLEARANCE_M, np.where(u < 0.97, 0.0, -1.0))
                for a, b, u in spans}
        active = [(a, b, u) for a, b, u in spans if np.any(low[a + 1:b] < need[a])]
        if not active:
            break
        for a, _, _ in active:  # late-swing clearance comes mostly from hip flexion
            knee_bump[a] += 1.5
            hip_bump[a] += 4.0


SOFT_LIMIT_RAD = np.radians(3.0)
SWING_SMOOTH_S = 0.03


def soft_clip(x: np.ndarray, lo: np.ndarray, hi: np.ndarray, width: float) -> np.ndarray:
    """Inside [lo, hi] always, but smooth: a hard clip stops a joint in one frame (an acceleration
    spike at any sampling rate); this bends the trajectory onto the limit over about `width`."""
    y = hi - width * np.logaddexp(0.0, (hi - x) / width)
    return lo + width * np.logaddexp(0.0, (y - lo) / width)


def smoothstep(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk 0 -> 1 ramp on u in [0, 1] (zero velocity and acceleration at both ends)."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10 - 15 * u + 6 * u**2)


def ramp(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Smooth 0 -> 1 between times t0 and t1."""
    return smoothstep((t - t0) / max(t1 - t0, 1e-9))

