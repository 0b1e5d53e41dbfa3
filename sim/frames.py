"""Frame conventions of the whole project, defined once.

World frame: right-handed, Z up, metres, seconds. The floor is the plane z = 0.
Rest pose of the body ("T-pose", all local rotations identity): the person stands facing +X with
their left on +Y, arms stretched sideways. Every body frame is then aligned with the world frame.

Quaternions are (w, x, y, z), unit norm. A joint's local rotation maps the child body's frame into
its parent's frame; global rotations map body frame -> world. Rotation maths goes through
`scipy.spatial.transform.Rotation` (vectorised and well tested), wrapped here so the (w, x, y, z)
order is stated in one place.

SMPL and AMASS data come in SMPL's body frame (x = body's left, y = up, z = forward).
`SMPL_TO_WORLD` maps that frame onto the project's rest-pose frame.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

GRAVITY_MPS2 = 9.81
GRAVITY_VECTOR_MPS2 = np.array([0.0, 0.0, -GRAVITY_MPS2])

# Columns are the SMPL axes expressed in project axes: SMPL x(left) -> +Y, y(up) -> +Z, z(forward) -> +X.
SMPL_TO_WORLD = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])

# Earth-like magnetic field in the world frame, microtesla: +X is magnetic north, 65 deg inclination.
MAGNETIC_FIELD_UT = np.array([20.3, 0.0, -43.6])


def rot(quat_wxyz: np.ndarray) -> Rotation:
    """Rotation object from (..., 4) quaternions in (w, x, y, z) order."""
    q = np.asarray(quat_wxyz, dtype=float)
    return Rotation.from_quat(q.reshape(-1, 4), scalar_first=True)


def quat(r: Rotation, shape: tuple[int, ...] | None = None) -> np.ndarray:
    """(w, x, y, z) quaternions of a Rotation, canonical sign (w >= 0), optionally reshaped."""
    q = r.as_quat(canonical=True, scalar_first=True)
    return q if shape is None else q.reshape(*shape, 4)


def quat_to_matrix(quat_wxyz: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions -> (..., 3, 3) rotation matrices."""
    q = np.asarray(quat_wxyz, dtype=float)
    return rot(q).as_matrix().reshape(*q.shape[:-1], 3, 3)


def matrix_to_quat(matrix: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices -> (..., 4) quaternions (w >= 0)."""
    m = np.asarray(matrix, dtype=float)
    return quat(Rotation.from_matrix(m.reshape(-1, 3, 3)), m.shape[:-2])


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of broadcastable (..., 4) quaternions (w, x, y, z)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, float), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    return np.asarray(q, float) * np.array([1.0, -1.0, -1.0, -1.0])


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of broadcastable (..., 3) arrays; np.cross's axis handling costs more than
    the arithmetic on the small arrays of per-frame loops."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate broadcastable (..., 3) vectors by (..., 4) unit quaternions."""
    q = np.asarray(q, float)
    v = np.asarray(v, float)
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * cross3(u, v)
    return v + w * t + cross3(u, t)


def quat_to_axis_angle(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, float)
    return rot(q).as_rotvec().reshape(*q.shape[:-1], 3)


def yaw_quat(yaw_rad: np.ndarray) -> np.ndarray:
    """Quaternions of rotations about world Z by `yaw_rad`."""
    half = 0.5 * np.asarray(yaw_rad, float)
    zeros = np.zeros_like(half)
    return np.stack([np.cos(half), zeros, zeros, np.sin(half)], axis=-1)


def heading_of(quat_wxyz: np.ndarray) -> np.ndarray:
    """Yaw angle (rad) of the body's forward axis (+X) projected on the floor."""
    fwd = quat_rotate(quat_wxyz, np.array([1.0, 0.0, 0.0]))
    return np.arctan2(fwd[..., 1], fwd[..., 0])


def euler_to_matrix(seq: str, angles_rad: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotation matrices of intrinsic Euler angles (T, len(seq)), e.g. seq "ZXY".

    The same as scipy's `Rotation.from_euler(seq.upper(), ...).as_matrix()`, composed directly
    from elementary rotations: several times faster on the long arrays BVH files produce."""
    angles = np.asarray(angles_rad, float)
    out = np.broadcast_to(np.eye(3), (angles.shape[0], 3, 3)).copy()
    for k, axis in enumerate(seq.upper()):
        c, s = np.cos(angles[:, k]), np.sin(angles[:, k])
        m = np.zeros((angles.shape[0], 3, 3))
        i = "XYZ".index(axis)
        j, l = (i + 1) % 3, (i + 2) % 3
        m[:, i, i] = 1.0
        m[:, j, j], m[:, j, l], m[:, l, j], m[:, l, l] = c, -s, s, c
        out = out @ m
    return out


def euler_quat(seq: str, angles_rad: np.ndarray, canonical: bool = False) -> np.ndarray:
    """(N, 4) (w, x, y, z) quaternions of Euler angles (N, len(seq)), intrinsic for "XYZ"-style
    `seq`, extrinsic for "xyz": scipy's `Rotation.from_euler(seq, angles).as_quat(canonical,
    scalar_first=True)` term for term (the same bits), without scipy's ~2 us per row (scipy 1.17),
    for procedural synthesis, which converts long tracks many times."""
    angles = np.asarray(angles_rad, float).reshape(-1, len(seq))
    axes = ["xyz".index(c) for c in seq.lower()]

    def elementary(axis: int, angle: np.ndarray) -> np.ndarray:  # scalar last, as scipy composes
        e = np.zeros((len(angle), 4))
        e[:, 3] = np.cos(angle / 2)
        e[:, axis] = np.sin(angle / 2)
        return e

    def compose(p: np.ndarray, q: np.ndarray) -> np.ndarray:
        (px, py, pz, pw), (qx, qy, qz, qw) = p.T, q.T
        return np.stack([pw * qx + qw * px + (py * qz - pz * qy), pw * qy + qw * py + (pz * qx - px * qz),
                         pw * qz + qw * pz + (px * qy - py * qx), pw * qw - px * qx - py * qy - pz * qz], axis=1)

    q = elementary(axes[0], angles[:, 0])
    for k in range(1, len(seq)):
        e = elementary(axes[k], angles[:, k])
        q = compose(q, e) if seq.isupper() else compose(e, q)
    if canonical:  # scipy's rule: w >= 0, ties broken by the first non-zero of x, y, z
        x, y, z, w = q.T
        flip = (w < 0) | ((w == 0) & ((x < 0) | ((x == 0) & ((y < 0) | ((y == 0) & (z < 0))))))
        q = np.where(flip[:, None], -q, q)
    return q[:, [3, 0, 1, 2]]


def euler_matrix(seq: str, angles_rad: np.ndarray) -> np.ndarray:
    """(N, 3, 3) `Rotation.from_euler(seq, angles).as_matrix()`, the same bits (see `euler_quat`;
    `euler_to_matrix` composes matrices instead, which rounds differently)."""
    w, x, y, z = euler_quat(seq, angles_rad).T
    x2, y2, z2, w2 = x * x, y * y, z * z, w * w
    xy, zw, xz, yw, yz, xw = x * y, z * w, x * z, y * w, y * z, x * w
    return np.stack([x2 - y2 - z2 + w2, 2 * (xy - zw), 2 * (xz + yw),
                     2 * (xy + zw), -x2 + y2 - z2 + w2, 2 * (yz - xw),
                     2 * (xz - yw), 2 * (yz + xw), -x2 - y2 + z2 + w2], axis=1).reshape(-1, 3, 3)


def frame_from_axes(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations whose columns are `primary`, `secondary` made orthogonal to it, and
    their cross product (the "triad" construction): a frame fixed by two directions. Degenerate
    directions (zero or parallel) give NaN frames without a warning: callers name the bad input."""
    with np.errstate(invalid="ignore", divide="ignore"):
        a = primary / np.linalg.norm(primary, axis=-1, keepdims=True)
        b = secondary - np.sum(secondary * a, axis=-1, keepdims=True) * a
        b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.stack([a, b, np.cross(a, b)], axis=-1)


def quat_continuous(q: np.ndarray) -> np.ndarray:
    """Flip signs along the first axis (time) so consecutive quaternions share a hemisphere."""
    q = np.asarray(q, float)
    step_sign = np.where(np.sum(q[1:] * q[:-1], axis=-1) < 0, -1.0, 1.0)
    sign = np.concatenate([np.ones_like(step_sign[:1]), np.cumprod(step_sign, axis=0)], axis=0)
    return q * sign[..., None]


def rotate_xy(yaw_rad: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Floor-plane vectors (..., 2) turned by yaw angles (...) about world Z (broadcasting), for
    code that places things on the floor (feet beside a pelvis, paths)."""
    xy = np.asarray(xy, float)
    v = np.concatenate([xy, np.zeros(xy.shape[:-1] + (1,))], axis=-1)
    return quat_rotate(yaw_quat(yaw_rad), v)[..., :2]


def twist_angle(q: np.ndarray, axis: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """Angle (rad, wrapped to +-pi) of the twist of (..., 4) quaternions about a unit `axis` (the
    swing-twist decomposition q = swing * twist with twist about `axis`); about world Z this is a
    rotation's heading part."""
    q = np.asarray(q, float)
    along = q[..., 1:] @ np.asarray(axis, float)
    return np.angle(np.exp(2j * np.arctan2(along, q[..., 0])))


def swing_twist(q: np.ndarray, axis: np.ndarray = np.array([0.0, 0.0, 1.0])) -> tuple[np.ndarray, np.ndarray]:
    """(swing quaternions (..., 4), twist angles (...) rad) with q = swing * twist, the twist about
    the unit `axis` and the swing about an axis perpendicular to it."""
    twist = twist_angle(q, axis)
    half = 0.5 * twist[..., None]
    twist_q = np.concatenate([np.cos(half), np.sin(half) * np.asarray(axis, float)], axis=-1)
    return quat_multiply(q, quat_conjugate(twist_q)), twist


def look_at_rotation(forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of a camera looking along `forward` with `up` above it, OpenCV axes: columns
    are x (right), y (down), z (forward) in the world."""
    z = np.asarray(forward, float) / np.linalg.norm(forward)
    x = np.cross(z, up)
    x = x / np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], axis=1)
