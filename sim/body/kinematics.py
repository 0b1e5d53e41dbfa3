"""Forward kinematics of the skeleton in numpy, vectorised over frames.

Used where a motion is being made or checked (procedural synthesis, grounding, retargeting) and no
MuJoCo model is needed; the replay uses MuJoCo's own kinematics, and a test holds the two together.
"""

from __future__ import annotations

import numpy as np

from sim.body import anatomy
from sim.frames import quat_multiply, quat_rotate
from sim.body.skeleton import JOINT_INDEX, NUM_JOINTS, PARENTS, Skeleton


CONTACT_HEIGHT_M = 0.05  # a sole point this close to the floor ...
CONTACT_SPEED_MPS = 0.25  # ... and this slow is in contact (FACTS.md section 7)


def forward_kinematics(skel: Skeleton, root_pos: np.ndarray, local_quats: np.ndarray,
                       joints: tuple[str, ...] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations (T, 24, 4) and joint positions (T, 24, 3) from a pose sequence. With
    `joints` (names), only those and their ancestors are computed (the others are NaN): for
    loops that look at one limb."""
    T = local_quats.shape[0]
    glob = np.empty((T, NUM_JOINTS, 4))
    pos = np.empty((T, NUM_JOINTS, 3))
    glob[:, 0] = local_quats[:, 0]
    pos[:, 0] = root_pos
    needed = np.ones(NUM_JOINTS, bool)
    if joints is not None:
        needed[:] = False
        for name in joints:
            j = JOINT_INDEX[name]
            while j >= 0:
                needed[j] = True
                j = PARENTS[j]
        glob[:, ~needed] = np.nan
        pos[:, ~needed] = np.nan
    for j in range(1, NUM_JOINTS):
        if not needed[j]:
            continue
        p = PARENTS[j]
        glob[:, j] = quat_multiply(glob[:, p], local_quats[:, j])
        pos[:, j] = pos[:, p] + quat_rotate(glob[:, p], skel.offsets_m[j])
    return glob, pos


# Points per block of `attached_points` (frames x points): few enough that a block's working
# arrays stay in cache (the replay's ~500 surface points over a whole chunk would not).
_ATTACHED_BLOCK_POINTS = 8192


def attached_points(global_quats: np.ndarray, joint_pos: np.ndarray, body_index: np.ndarray,
                    local_offsets: np.ndarray, dtype=float) -> np.ndarray:
    """World positions (T, P, 3) of points fixed to bodies (body index (P,), offsets (P, 3)), as
    `dtype`. The arithmetic is `quat_rotate`'s, term for term (so the same bits), written out per
    component and run over blocks of frames: on the replay's surface points this is ~3x faster
    than one pass over the whole (T, P) arrays."""
    global_quats, joint_pos = np.asarray(global_quats, float), np.asarray(joint_pos, float)
    body_index = np.asarray(body_index)
    offsets = np.asarray(local_offsets, float)
    lead = global_quats.shape[:-2]
    q = global_quats.reshape(-1, *global_quats.shape[-2:])
    pos = joint_pos.reshape(-1, *joint_pos.shape[-2:])
    T, P = q.shape[0], len(body_index)
    out = np.empty((T, P, 3), dtype)
    vx, vy, vz = (np.ascontiguousarray(offsets[..., k]) for k in range(3))
    step = max(_ATTACHED_BLOCK_POINTS // max(P, 1), 1)
    for s in range(0, T, step):
        e = min(s + step, T)
        qb = q[s:e][:, body_index]
        pb = pos[s:e][:, body_index]
        w, ux, uy, uz = qb[..., 0], qb[..., 1], qb[..., 2], qb[..., 3]
        tx = 2.0 * (uy * vz - uz * vy)  # t = 2 u x v; p + v + w t + u x t
        ty = 2.0 * (uz * vx - ux * vz)
        tz = 2.0 * (ux * vy - uy * vx)
        block = out[s:e]
        block[..., 0] = pb[..., 0] + (vx + w * tx + (uy * tz - uz * ty))
        block[..., 1] = pb[..., 1] + (vy + w * ty + (uz * tx - ux * tz))
        block[..., 2] = pb[..., 2] + (vz + w * tz + (ux * ty - uy * tx))
    return out.reshape(*lead, P, 3)


def foot_point_positions(skel: Skeleton, global_quats: np.ndarray, joint_pos: np.ndarray,
                         sides: tuple[str, ...] = ("l", "r")) -> dict[str, np.ndarray]:
    """World positions (T, 3) of each sole point of `anatomy.foot_points` (of the feet `sides`)."""
    points = anatomy.foot_points(skel)
    names = [n for n in points if n.split("_")[0] in sides]
    bodies = np.array([JOINT_INDEX[points[n][0]] for n in names])
    offsets = np.stack([points[n][1] for n in names])
    world = attached_points(global_quats, joint_pos, bodies, offsets)
    return {n: world[:, i] for i, n in enumerate(names)}


def foot_contacts(skel: Skeleton, global_quats: np.ndarray, joint_pos: np.ndarray, fps: float,
                  max_height_m: float = CONTACT_HEIGHT_M, max_speed_mps: float = CONTACT_SPEED_MPS) -> np.ndarray:
    """(T, 2) contact labels for (left, right): a sole point near the floor and nearly still.

    Speed threshold follows the anchors' convention (FACTS.md section 7), with a height condition.
    """
    return _contacts(foot_point_positions(skel, global_quats, joint_pos), fps, max_height_m, max_speed_mps)


def _contacts(pts: dict[str, np.ndarray], fps: float, max_height_m: float, max_speed_mps: float) -> np.ndarray:
    labels = []
    for side in ("l", "r"):
        on = np.zeros(pts[f"{side}_heel"].shape[0], bool)
        for name in (f"{side}_heel", f"{side}_ball"):
            p = pts[name]
            vel = np.gradient(p, 1.0 / fps, axis=0) if len(p) > 1 else np.zeros_like(p)
            on |= (p[:, 2] < max_height_m) & (np.linalg.norm(vel, axis=1) < max_speed_mps)
        labels.append(on)
    return np.stack(labels, axis=1)


def foot_skate_m(skel: Skeleton, global_quats: np.ndarray, joint_pos: np.ndarray, fps: float,
                 touch_m: float = 0.01) -> np.ndarray:
    """Foot skate per stance phase (m): within each contact phase (see `foot_contacts`), the
    largest horizontal drift of a sole point while it touches the floor (below `touch_m`)."""
    pts = foot_point_positions(skel, global_quats, joint_pos)
    contact = _contacts(pts, fps, CONTACT_HEIGHT_M, CONTACT_SPEED_MPS)
    out = []
    for k, side in enumerate(("l", "r")):
        edges = np.flatnonzero(np.diff(np.concatenate([[0], contact[:, k].astype(int), [0]])))
        for start, stop in zip(edges[::2], edges[1::2]):
            drift = 0.0
            for name in (f"{side}_heel", f"{side}_ball"):
                p = pts[name][start:stop]
                touching = p[p[:, 2] < touch_m]
                if len(touching) > 1:
                    drift = max(drift, float(np.linalg.norm(touching[:, :2] - touching[0, :2], axis=1).max()))
            out.append(drift)
    return np.array(out)
