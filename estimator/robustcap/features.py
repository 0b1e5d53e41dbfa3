"""Network inputs of RobustCap from observations only, in torch, batched over (B, W) windows.

Input is a window dict with the keys of the dataset reader (sim/datasets/reader.py, issue 8): IMU
clock `time_s`, `imu_orientation` (sensor -> IMU global, w x y z), `imu_free_accel_mps2` (IMU
global), camera frames attached where they arrived (`cam_arrived`, `cam_keypoints_px`,
`cam_confidence`), and per window `K`, `distortion`, `imu_global_to_camera` (the calibration).
`windows_from_recording` builds the same dicts from a Recording (tests, evaluation).

Choices, stated once here:
- Bone frames: each sensor orientation is turned into its segment's orientation with the NOMINAL
  strap mounting of `sim.body.anatomy` (R_bone = R_sensor @ M^T, M = site frame -> body frame), as
  a T-pose calibration would; a misplaced strap's offset stays in the input, as on a real rig.
- Root frame: the pelvis bone frame estimated that way (R_root). x_r follows TransPose/PIP's
  `normalize_and_concat` (accelerations: a_i - a_root for the five leaf sensors, a_root for the
  pelvis, all turned into the root frame by R_root^T and divided by `accel_scale_mps2`; rotations
  R_root^T R_i for the five) except the pelvis slot: TransPose keeps the raw global R_root, which
  carries the arbitrary heading of the IMU global frame; here it is R_root with its heading removed
  (Rz(-heading) R_root: the tilt, heading of the body's forward axis +X), so x_r is invariant to a
  turn about vertical and still says where gravity is. Layout: 6 x 3 accelerations then 6 x 9
  row-major rotation matrices, in `IMU_NAMES` order (72 values).
- x_c: the same normalisation in the camera frame: C (a_i - a_root), C a_root, C R_i for all six,
  C = `imu_global_to_camera` (72 values). Then x_c's rotation i = C R_root (x_r's rotation i) for
  the five leaf sensors, and the same for their accelerations.
- Keypoints: undistorted in torch (OpenCV's fixed-point iteration of the k1 k2 p1 p2 k3 model,
  `undistort_to_z1`), giving points on the Z=1 plane; root-normalised by subtracting the mid-hip
  point (BlazePose has no pelvis landmark: the mean of left_hip and right_hip). P2 runs at the IMU
  rate and the camera delivers at its own, so each arrived frame's keypoints stand for
  `keypoint_hold_s` (0.1 s: six IMU frames at 60 Hz, a 30 Hz camera's gap and a dropped frame); after that,
  or before any arrival in the window, keypoints are 0 and confidences 0. A frame that arrived
  without a detection has confidences 0 and ends the hold.
"""

from __future__ import annotations

import numpy as np
import torch

from estimator.rotations import quat_wxyz_to_matrix
from sim.body.anatomy import LANDMARK_NAMES, NUM_IMUS, NUM_LANDMARKS, ROOT_IMU_INDEX, imu_sites
from sim.body.skeleton import Skeleton
from sim.errors import ConfigError
from sim.frames import quat_to_matrix
from sim.sensors.labels import FACE

LEAVES = [i for i in range(NUM_IMUS) if i != ROOT_IMU_INDEX]
HIPS = [LANDMARK_NAMES.index("left_hip"), LANDMARK_NAMES.index("right_hip")]
SHOULDERS = [LANDMARK_NAMES.index("left_shoulder"), LANDMARK_NAMES.index("right_shoulder")]
IMU_FEATURES = NUM_IMUS * 12  # 72
KEYPOINT_FEATURES = NUM_LANDMARKS * 3  # 33 x 2 on the Z=1 plane + 33 confidences


def _segments() -> dict[str, list[int]]:
    """Landmark groups for the missing-keypoint augmentation: the face (sim.sensors.labels.FACE),
    each arm with its hand, each leg with its foot, and the torso (shoulders and hips)."""
    face = set(FACE.tolist())
    groups: dict[str, list[int]] = {"face": sorted(face)}
    arm = ("elbow", "wrist", "pinky", "index", "thumb")
    leg = ("knee", "ankle", "heel", "foot_index")
    for side in ("left", "right"):
        groups[f"{side}_arm"] = [i for i, n in enumerate(LANDMARK_NAMES)
                                 if i not in face and n.startswith(side) and n.split("_", 1)[1] in arm]
        groups[f"{side}_leg"] = [i for i, n in enumerate(LANDMARK_NAMES)
                                 if n.startswith(side) and n.split("_", 1)[1] in leg]
    groups["torso"] = [LANDMARK_NAMES.index(n) for n in ("left_shoulder", "right_shoulder", "left_hip", "right_hip")]
    return groups


SEGMENTS = _segments()


def _nominal_mounts() -> torch.Tensor:
    """(6, 3, 3) nominal sensor frame -> body frame rotations (the strap sites of the mean shape;
    the site frames do not depend on the body's size)."""
    quats = np.stack([site.quat for site in imu_sites(Skeleton(), None)])
    return torch.as_tensor(quat_to_matrix(quats), dtype=torch.float64)


NOMINAL_MOUNTS = _nominal_mounts()


def heading_matrix(R: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotations about vertical by the heading of the body's forward axis (+X, first
    column) projected on the floor."""
    yaw = torch.atan2(R[..., 1, 0], R[..., 0, 0])
    c, s = torch.cos(yaw), torch.sin(yaw)
    z, o = torch.zeros_like(c), torch.ones_like(c)
    return torch.stack([c, -s, z, s, c, z, z, z, o], dim=-1).reshape(*yaw.shape, 3, 3)


def bone_orientations(orientation_wxyz: torch.Tensor) -> torch.Tensor:
    """(..., 6, 4) sensor -> global quaternions -> (..., 6, 3, 3) segment (bone) -> global, through
    the nominal mounts."""
    R = quat_wxyz_to_matrix(orientation_wxyz)
    M = NOMINAL_MOUNTS.to(R)
    return R @ M.transpose(-1, -2)


def imu_features(orientation_wxyz: torch.Tensor, free_accel_mps2: torch.Tensor,
                 imu_global_to_camera: torch.Tensor, accel_scale_mps2: float = 30.0) -> dict[str, torch.Tensor]:
    """x_r (..., 72) and x_c (..., 72) from (..., 6, 4) orientations and (..., 6, 3) free
    accelerations; `imu_global_to_camera` (B, 3, 3) broadcast over the window axis when the inputs
    are (B, W, ...). Also gives `root_rot` (..., 3, 3), the pelvis bone -> IMU global estimate
    (used to turn P2's camera-frame joints into the root frame, and T2's velocity into the world)."""
    R = bone_orientations(orientation_wxyz)
    a = free_accel_mps2.to(R)
    root = R[..., ROOT_IMU_INDEX, :, :]
    a_root = a[..., ROOT_IMU_INDEX:ROOT_IMU_INDEX + 1, :]
    rel = torch.cat([a[..., LEAVES, :] - a_root, a_root], dim=-2)  # leaves, then the pelvis
    order = LEAVES + [ROOT_IMU_INDEX]
    back = [order.index(i) for i in range(NUM_IMUS)]  # back to IMU_NAMES order
    rel = rel[..., back, :] / accel_scale_mps2
    rt = root.transpose(-1, -2)
    acc_r = torch.einsum("...ij,...sj->...si", rt, rel)
    rot_r = rt[..., None, :, :] @ R
    rot_r[..., ROOT_IMU_INDEX, :, :] = heading_matrix(root).transpose(-1, -2) @ root
    C = imu_global_to_camera.to(R)
    while C.dim() < root.dim():
        C = C[:, None] if C.dim() >= 3 else C[None]
    acc_c = torch.einsum("...ij,...sj->...si", C, rel)
    rot_c = C[..., None, :, :] @ R
    lead = R.shape[:-3]
    x_r = torch.cat([acc_r.reshape(*lead, -1), rot_r.reshape(*lead, -1)], dim=-1)
    x_c = torch.cat([acc_c.reshape(*lead, -1), rot_c.reshape(*lead, -1)], dim=-1)
    return {"x_r": x_r, "x_c": x_c, "root_rot": root}


def undistort_to_z1(uv_px: torch.Tensor, K: torch.Tensor, distortion: torch.Tensor,
                    iterations: int = 10) -> torch.Tensor:
    """(B, ..., 2) pixels -> (B, ..., 2) points on the Z=1 plane of the camera: the inverse of
    OpenCV's k1 k2 p1 p2 k3 lens by its fixed-point iteration (cv2.undistortPoints), vectorised;
    K (B, 3, 3), distortion (B, 5) (zeros: the pinhole)."""
    B = uv_px.shape[0]
    extra = uv_px.dim() - 2
    shape = (B,) + (1,) * extra
    fx, fy = K[:, 0, 0].reshape(shape), K[:, 1, 1].reshape(shape)
    cx, cy = K[:, 0, 2].reshape(shape), K[:, 1, 2].reshape(shape)
    d = torch.nn.functional.pad(distortion, (0, max(0, 5 - distortion.shape[-1])))[:, :5]
    k1, k2, p1, p2, k3 = (d[:, i].reshape(shape) for i in range(5))
    x0 = (uv_px[..., 0] - cx) / fx
    y0 = (uv_px[..., 1] - cy) / fy
    x, y = x0, y0
    if bool((d != 0).any()):
        for _ in range(iterations):
            r2 = x * x + y * y
            icdist = 1.0 / (1.0 + ((k3 * r2 + k2) * r2 + k1) * r2)
            dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
            dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
            x, y = (x0 - dx) * icdist, (y0 - dy) * icdist
    return torch.stack([x, y], dim=-1)


def hold_frames(imu_rate_hz: float, keypoint_hold_s: float) -> int:
    """IMU frames a camera frame's keypoints stand for (at least the arrival frame itself)."""
    return max(1, int(round(keypoint_hold_s * imu_rate_hz)))


def hold_keypoints(arrived: torch.Tensor, keypoints: torch.Tensor, confidence: torch.Tensor,
                   frames: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, W) arrivals, (B, W, 33, 2) keypoints, (B, W, 33) confidences -> the latest arrived frame's
    keypoints and confidences at every IMU frame for `frames` frames (its own included), zeros after
    and before the first arrival."""
    B, W = arrived.shape
    t = torch.arange(W, device=arrived.device).expand(B, W)
    last = torch.cummax(torch.where(arrived, t, torch.full_like(t, -1)), dim=1).values
    live = (last >= 0) & (t - last < frames)
    idx = last.clamp(min=0)
    kp = torch.gather(keypoints, 1, idx[:, :, None, None].expand_as(keypoints))
    conf = torch.gather(confidence, 1, idx[:, :, None].expand_as(confidence))
    return kp * live[..., None, None], conf * live[..., None]


def keypoint_features(arrived: torch.Tensor, keypoints_px: torch.Tensor, confidence: torch.Tensor,
                      K: torch.Tensor, distortion: torch.Tensor, frames: int) -> dict[str, torch.Tensor]:
    """Z=1 keypoints (B, W, 33, 2), root-normalised ones (mid-hip subtracted), confidences (B, W, 33)
    and sigma (B, W), the mean confidence, at the IMU rate; zeros where no keypoint stands."""
    kp, conf = hold_keypoints(arrived, keypoints_px, confidence, frames)
    z1 = undistort_to_z1(kp, K.to(kp.dtype), distortion.to(kp.dtype))
    present = (conf > 0)[..., None]
    z1 = z1 * present
    mid_hip = z1[..., HIPS, :].mean(dim=-2, keepdim=True)
    rel = (z1 - mid_hip) * present
    return {"kp_z1": z1, "kp_rel": rel, "conf": conf, "sigma": conf.mean(dim=-1)}


class KeypointHold:
    """The streaming form of `keypoint_features` for one person (batch 1): fed once per IMU frame
    with the camera frame that arrived at it (or None), it gives the same Z=1 keypoints,
    root-normalised keypoints, confidences and sigma as the windowed function, so an estimator
    sees at run time what the networks saw in training."""

    def __init__(self, K: np.ndarray, distortion: np.ndarray, frames: int):
        self.K = torch.tensor(np.asarray(K, float))[None]
        d = np.zeros(5)
        dist = np.asarray(distortion, float).reshape(-1)
        d[:dist.size] = dist[:5]
        self.distortion = torch.as_tensor(d)[None]
        self.frames = frames
        self._last: dict[str, torch.Tensor] | None = None
        self._age = 0

    def step(self, keypoints_px: np.ndarray | None, confidence: np.ndarray | None) -> dict[str, torch.Tensor]:
        """(33, 2) pixels and (33,) confidences of a frame that arrived now, or None: features (1, 33, 2)
        / (1, 33) / (1,) as in `keypoint_features`."""
        if keypoints_px is not None:
            kp = torch.tensor(np.asarray(keypoints_px, float))[None, None]
            conf = torch.tensor(np.asarray(confidence, float))[None, None]
            out = keypoint_features(torch.ones(1, 1, dtype=torch.bool), kp, conf, self.K, self.distortion, 1)
            self._last, self._age = {k: v[:, 0] for k, v in out.items()}, 0
        else:
            self._age += 1
        if self._last is None or self._age >= self.frames:
            zeros = torch.zeros(1, NUM_LANDMARKS, dtype=torch.float64)
            return {"kp_z1": torch.zeros(1, NUM_LANDMARKS, 2, dtype=torch.float64),
                    "kp_rel": torch.zeros(1, NUM_LANDMARKS, 2, dtype=torch.float64), "conf": zeros,
                    "sigma": zeros.mean(dim=-1)}
        return dict(self._last)


def window_inputs(window: dict[str, torch.Tensor], accel_scale_mps2: float = 30.0,
                  keypoint_hold_s: float = 0.1, t3_geometry: bool = False) -> dict[str, torch.Tensor]:
    """All network inputs of a batch of windows (B, W, ...): x_r, x_c, root_rot, kp_z1, kp_rel, conf,
    sigma, and the assembled P2 / T3 inputs (x_c, keypoints, confidences: 171 values)."""
    t = window["time_s"]
    if t.dim() != 2 or t.shape[1] < 2:
        raise ConfigError(f"window time_s: expected (B, W >= 2), got {tuple(t.shape)}")
    rate_hz = (float(window["imu_rate_hz"].reshape(-1)[0]) if "imu_rate_hz" in window
               else float((t.shape[1] - 1) / (t[:, -1] - t[:, 0]).double().mean()))
    imu = imu_features(window["imu_orientation"].double(), window["imu_free_accel_mps2"].double(),
                       window["imu_global_to_camera"].double(), accel_scale_mps2)
    kp = keypoint_features(window["cam_arrived"].bool(), window["cam_keypoints_px"].double(),
                           window["cam_confidence"].double(), window["K"].double(),
                           window["distortion"].double(), hold_frames(rate_hz, keypoint_hold_s))
    out = {k: v.float() for k, v in {**imu, **kp}.items()}
    return {**out, **assemble_vision(out["x_c"], out["kp_rel"], out["kp_z1"], out["conf"], t3_geometry)}


def _rest_torso_m() -> float:
    """Mid-shoulder to mid-hip landmark distance (m) of the mean skeleton at rest."""
    from sim.body.anatomy import landmark_sites
    from sim.body.skeleton import JOINT_INDEX, Skeleton

    skel = Skeleton()
    rest = skel.rest_joint_positions()
    pos = np.stack([rest[JOINT_INDEX[s.body]] + np.asarray(s.pos, float) for s in landmark_sites(skel)])  # BlazePose order
    return float(np.linalg.norm(pos[SHOULDERS].mean(axis=0) - pos[HIPS].mean(axis=0)))


TORSO_M = _rest_torso_m()
GEOMETRY_FEATURES = 4           # keypoint_geometry: [ok, depth, x, y] / 10 m
GEOMETRY_MIN_CONFIDENCE = 0.3   # all four torso landmarks at least this confident, else the features are 0
GEOMETRY_DEPTH_M = (0.5, 20.0)  # the weak-perspective depth is clipped to this range


def keypoint_geometry(kp_z1: torch.Tensor, conf: torch.Tensor) -> torch.Tensor:
    """(..., 4) weak-perspective position of the torso from (..., 33, 2) Z=1 keypoints and (..., 33)
    confidences: [ok, Z, X, Y] with Z = TORSO_M / (mid-shoulder to mid-hip distance on the Z=1
    plane) and (X, Y) = the mid-hip keypoint times Z, in units of 10 m; all 0 unless the shoulders
    and hips are seen (GEOMETRY_MIN_CONFIDENCE). T3 alone learns depth from the raw keypoints poorly
    (a division by the body's image size); given this estimate it only has to correct it for the
    subject's proportions and posture (docs/ESTIMATORS.md, T3)."""
    hip = kp_z1[..., HIPS, :].mean(dim=-2)
    torso = (kp_z1[..., SHOULDERS, :].mean(dim=-2) - hip).norm(dim=-1)
    ok = (conf[..., HIPS + SHOULDERS].min(dim=-1).values >= GEOMETRY_MIN_CONFIDENCE) & (torso > 0)
    z = (TORSO_M / torso.clamp(min=1e-6)).clamp(*GEOMETRY_DEPTH_M)
    out = torch.stack([torch.ones_like(z), z, hip[..., 0] * z, hip[..., 1] * z], dim=-1) / torch.tensor([1.0, 10, 10, 10])
    return out * ok[..., None]


def t3_input(x_c: torch.Tensor, kp_z1: torch.Tensor, conf: torch.Tensor, geometry: bool) -> torch.Tensor:
    """T3's input [x_c, Z=1 keypoints, confidences] (171), plus keypoint_geometry (4) with `geometry`
    (RobustCapConfig.t3_geometry)."""
    lead = conf.shape[:-1]
    parts = [x_c, kp_z1.reshape(*lead, -1), conf]
    if geometry:
        parts.append(keypoint_geometry(kp_z1, conf).to(x_c.dtype))
    return torch.cat(parts, dim=-1)


def assemble_vision(x_c: torch.Tensor, kp_rel: torch.Tensor, kp_z1: torch.Tensor,
                    conf: torch.Tensor, t3_geometry: bool = False) -> dict[str, torch.Tensor]:
    """P2's input [x_c, root-normalised keypoints, confidences] and T3's (t3_input; the T3 feedback
    replaces its keypoints by projections of the fused pose)."""
    lead = conf.shape[:-1]
    return {"p2_in": torch.cat([x_c, kp_rel.reshape(*lead, -1), conf], dim=-1),
            "t3_in": t3_input(x_c, kp_z1, conf, t3_geometry)}


def variant_imu_inputs(x_r: torch.Tensor, x_c: torch.Tensor, dual_coordinate: bool = True,
                       visual_uses_imu: bool = True) -> dict[str, torch.Tensor]:
    """The IMU part of each network's input under the variant flags (RobustCapConfig): `body` for
    P1, T1 and T2 (x_r; x_c without dual coordinates), `p3` for P3's IMU part (as `body`; zeros
    when the visual networks see no IMU, i.e. vision_only), `visual` for P2 and T3 (x_c; zeros
    without IMU). Zeros rather than narrower layers: a zero input column gets no gradient, so the
    networks cannot use it, and every variant keeps the same shapes and checkpoint layout."""
    body = x_r if dual_coordinate else x_c
    return {"body": body, "p3": body if visual_uses_imu else torch.zeros_like(body),
            "visual": x_c if visual_uses_imu else torch.zeros_like(x_c)}


def occlude_segments(kp_rel: torch.Tensor, kp_z1: torch.Tensor, conf: torch.Tensor, prob: float,
                     generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The authors' missing-keypoint augmentation: per window and landmark segment (SEGMENTS) with
    probability `prob`, the segment's keypoints and confidences are zeroed for the whole window,
    so the networks learn what occlusion looks like."""
    B = conf.shape[0]
    keep = torch.ones(B, NUM_LANDMARKS, dtype=conf.dtype, device=conf.device)
    drop = torch.rand(B, len(SEGMENTS), generator=generator) < prob
    for s, idx in enumerate(SEGMENTS.values()):
        keep[:, idx] = keep[:, idx] * (~drop[:, s:s + 1]).to(conf.dtype)
    shape = (B,) + (1,) * (conf.dim() - 2) + (NUM_LANDMARKS,)
    k = keep.reshape(shape)
    return kp_rel * k[..., None], kp_z1 * k[..., None], conf * k


# ---- windows straight from a Recording (the reader's item layout) ---------------------------------

def _arrivals(time_s: np.ndarray, delivered_s: np.ndarray, valid: np.ndarray, rate_hz: float) -> np.ndarray:
    """(T,) index of the valid camera frame that arrived at each IMU frame, -1 where none did: the
    latest delivered in (time_s[t-1], time_s[t]] (at the first frame: (time_s[0] - 1/rate, time_s[0]]),
    the reader's rule."""
    frames = np.flatnonzero(valid)
    delivered = delivered_s[frames]
    prev = np.concatenate([[time_s[0] - 1.0 / rate_hz], time_s[:-1]])
    hi = np.searchsorted(delivered, time_s, side="right")
    lo = np.searchsorted(delivered, prev, side="right")
    return np.where(hi > lo, frames[np.maximum(hi - 1, 0)] if frames.size else -1, -1)


def windows_from_recording(rec, window_frames: int, stride: int | None = None) -> list[dict[str, torch.Tensor]]:
    """Fixed-length windows of a simulated session with the keys and rules of the dataset reader's
    items (sim.datasets.reader.make_window: `time_s` float32 from the window's first frame,
    `window_start_s`, camera frames attached where they arrived, IMU-clock ground truth, per-session
    constants), straight from a Recording (tests, evaluation); frames after the last whole window
    are not used."""
    obs = rec.observations()
    cam = obs.camera
    if cam is None:
        raise ConfigError("windows_from_recording: the recording has no camera (a replay); simulate a session")
    time_s = np.asarray(obs.imu.time_s, float)
    T = len(time_s)
    if not isinstance(window_frames, int) or not 2 <= window_frames <= T:
        raise ConfigError(f"windows_from_recording: window_frames={window_frames!r} must be a whole number in [2, {T}]")
    stride = window_frames if stride is None else stride
    if not isinstance(stride, int) or stride < 1:
        raise ConfigError(f"windows_from_recording: stride={stride!r} must be a whole number >= 1")
    rate_hz = float(obs.imu.rate_hz)
    arr = _arrivals(time_s, np.asarray(cam.delivered_s), np.asarray(cam.frame_valid), rate_hz)
    got = arr >= 0

    def attach(x, fill=0):
        x = np.asarray(x)
        out = np.full((T, *x.shape[1:]), fill, dtype=x.dtype)
        out[got] = x[arr[got]]
        return out

    exposure = attach(cam.exposure_s)
    series = {
        "imu_orientation": obs.imu.orientation, "imu_free_accel_mps2": obs.imu.free_accel_mps2,
        "imu_valid": obs.imu.valid, "cam_arrived": got,
        "cam_keypoints_px": attach(cam.keypoints_px), "cam_confidence": attach(cam.confidence),
        "cam_detected": attach(cam.detected),
        "gt_joint_local_quat": rec["gt_joint_local_quat"], "gt_joint_pos_m": rec["gt_joint_pos_m"],
        "gt_root_pos_m": rec["gt_root_pos_m"], "gt_root_quat": rec["gt_root_quat"],
        "gt_foot_contact": rec["gt_foot_contact"], "fault_any": rec["fault_active"].any(axis=1),
    }
    dist = np.zeros(5)
    dist[:len(cam.intrinsics.distortion)] = cam.intrinsics.distortion
    const = {
        "K": cam.intrinsics.K, "distortion": dist,
        "image_size": np.array([cam.intrinsics.width, cam.intrinsics.height]),
        "imu_global_to_camera": obs.imu_global_to_camera,
        "camera_rotation_cam_to_world": np.asarray(rec.meta["camera"]["rotation_cam_to_world"]),
        "camera_position_m": np.asarray(rec.meta["camera"]["position_m"]),
        "imu_global_to_world": np.asarray(rec.meta["imu_global_to_world"]),
        "imu_rate_hz": np.asarray(rate_hz), "camera_fps": np.asarray(cam.intrinsics.fps),
        "camera_latency_s": np.asarray(cam.intrinsics.latency_s),
    }

    def tensor(x):
        x = np.array(x)  # a copy: recording streams may be read-only memory maps
        return torch.from_numpy(x) if x.dtype == bool else torch.from_numpy(x).to(torch.float32)

    constants = {k: tensor(v) for k, v in const.items()}
    out = []
    for start in range(0, T - window_frames + 1, stride):
        sl = slice(start, start + window_frames)
        t0 = time_s[start]
        item = {"time_s": tensor(time_s[sl] - t0), "window_start_s": torch.tensor(t0, dtype=torch.float64)}
        item.update({k: tensor(v[sl]) for k, v in series.items()})
        item["cam_exposure_s"] = tensor(np.where(got[sl], exposure[sl] - t0, 0.0))
        item.update({k: v.clone() for k, v in constants.items()})
        out.append(item)
    return out
