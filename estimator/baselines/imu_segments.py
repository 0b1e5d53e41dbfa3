"""`imu_segments`: a non-learned floor for the estimator tables. Each instrumented segment takes
its IMU's orientation, the others are filled in from neighbours, and the root translation comes
from the torso keypoints when they are confident.

Orientation, per IMU sample:
- sensor -> camera: the IMU-global-to-camera calibration as given times the reported orientation;
  segment -> camera: that times the nominal strap frame's inverse (`sim.body.anatomy.imu_sites` of
  the mean shape: the strap's true placement and misalignment are unknown to a rig, assumed
  nominal);
- pelvis, head, both forearms (with wrists and hands), both lower legs (with ankles and feet)
  from their sensors; spine1..neck turn from the pelvis toward the head by fixed fractions; the
  collars follow spine3; each upper arm turns from its collar toward its forearm by
  `upper_arm_toward_forearm`, each thigh from the pelvis toward its lower leg by
  `thigh_toward_lower_leg` (1: straight elbows and knees);
- local rotations from those global ones; joint positions by forward kinematics of the mean-shape
  skeleton (`sim.body.skeleton.Skeleton()`: the subject's size is unknown).
A sensor whose sample is dropped or not finite holds its last usable orientation (flagged in
`imu_held`); before its first usable sample it is taken upright, facing the IMU global X (the
heading reset's facing).

Translation: on a camera frame with at least 3 of the 7 head and torso landmarks (nose, ears,
shoulders, hips) confident (>= `min_confidence`), finite and inside the image, the pelvis position
in the camera frame is the confidence-weighted linear least-squares solution of the pinhole
equations of those keypoints (undistorted) given the same landmarks on the estimated pose: the
known body size (mean shape) fixes the depth. The limbs are left out: their interpolated
segments are the least certain part of the pose. Head and torso rather than the 4 torso points
alone because a side-on camera sees only one shoulder and one hip confidently. Otherwise it is held (at `DEFAULT_DEPTH_M` on the optical axis before the first solve;
at the IMU-global origin without a camera). Contact: a zero-velocity heuristic on each lower leg's
gyro. No learning, no feedback updates.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from sim.body import anatomy
from sim.body.skeleton import JOINT_INDEX, NUM_JOINTS, PARENTS, Skeleton
from sim.errors import ConfigError
from sim.frames import matrix_to_quat, quat_conjugate, quat_multiply, quat_rotate

from estimator.interface import CameraFrame, Diagnostics, Estimate, Estimator, ImuSample, RigInfo
from estimator.registry import register

DEFAULT_DEPTH_M = 3.0  # where the pelvis is assumed before the first confident frame
SIGMA_HOLD_S = 0.2  # a frame's mean confidence is reported this long after it arrived
CONTACT_GYRO_HALF_RADPS = 2.0  # lower-leg rate at which contact probability is 0.5
TRANSLATION_LANDMARKS = ("nose", "left_ear", "right_ear", "left_shoulder", "right_shoulder", "left_hip", "right_hip")
_LOWER_LEGS = [anatomy.IMU_NAMES.index("left_lower_leg"), anatomy.IMU_NAMES.index("right_lower_leg")]
SPINE_FRACTION = {"spine1": 0.2, "spine2": 0.4, "spine3": 0.6, "neck": 0.8}


def _fraction(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Quaternions a (n, 4) turned toward b (n, 4) by fractions w (n,) along the shortest path
    (a * (a^-1 b)^w), in closed form: cheap enough for every IMU sample."""
    rel = quat_multiply(quat_conjugate(a), b)
    rel = np.where(rel[:, :1] < 0, -rel, rel)
    s = np.linalg.norm(rel[:, 1:], axis=-1)
    half = np.arctan2(s, rel[:, 0]) * w
    axis = rel[:, 1:] / np.maximum(s, 1e-300)[:, None]
    return quat_multiply(a, np.concatenate([np.cos(half)[:, None], np.sin(half)[:, None] * axis], axis=-1))


@register("imu_segments", tags=("baseline", "imu", "camera"))
class ImuSegments(Estimator):
    """Segment orientations from their IMUs, neighbours interpolated, translation from the head and
    torso keypoints (module docstring)."""

    def __init__(self, upper_arm_toward_forearm: float = 0.75, thigh_toward_lower_leg: float = 0.75,
                 min_confidence: float = 0.5):
        for key, v in (("upper_arm_toward_forearm", upper_arm_toward_forearm),
                       ("thigh_toward_lower_leg", thigh_toward_lower_leg), ("min_confidence", min_confidence)):
            if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
                raise ConfigError(f"imu_segments: {key}={v!r} must be a number in [0, 1]")
        self.upper_arm_toward_forearm = float(upper_arm_toward_forearm)
        self.thigh_toward_lower_leg = float(thigh_toward_lower_leg)
        self.min_confidence = float(min_confidence)
        skel = Skeleton()
        self._offsets = skel.offsets_m
        ancestors = np.zeros((NUM_JOINTS, NUM_JOINTS))  # ancestors[j, k]: bone k lies on the path to j
        for j in range(1, NUM_JOINTS):
            k = j
            while k > 0:
                ancestors[j, k] = 1.0
                k = PARENTS[k]
        self._ancestors = ancestors
        sites = anatomy.imu_sites(skel, None)
        self._mount = np.stack([s.quat for s in sites])  # nominal sensor -> body
        lm = {s.name[3:]: s for s in anatomy.landmark_sites(skel)}
        self._torso_lm = [anatomy.LANDMARK_NAMES.index(n) for n in TRANSLATION_LANDMARKS]
        self._torso_body = np.array([JOINT_INDEX[lm[n].body] for n in TRANSLATION_LANDMARKS])
        self._torso_pos = np.stack([lm[n].pos for n in TRANSLATION_LANDMARKS])
        self._spine_j = [JOINT_INDEX[n] for n in SPINE_FRACTION]
        self._spine_w = np.array(list(SPINE_FRACTION.values()))
        self._end_j = [JOINT_INDEX[n] for n in ("l_shoulder", "r_shoulder", "l_hip", "r_hip")]
        self._end_w = np.array([self.upper_arm_toward_forearm] * 2 + [self.thigh_toward_lower_leg] * 2)
        self._parents = list(PARENTS[1:])
        self._rig: RigInfo | None = None

    def reset(self, rig: RigInfo) -> None:
        missing = [n for n in anatomy.IMU_NAMES if n not in rig.imu_names]
        if missing:
            raise ConfigError(f"imu_segments: the rig has no {', '.join(missing)} sensor (it has {rig.imu_names})")
        self._rig = rig
        self._order = np.array([rig.imu_names.index(n) for n in anatomy.IMU_NAMES])
        cal = rig.imu_global_to_camera
        self._to_cam = np.array([1.0, 0, 0, 0]) if cal is None else matrix_to_quat(np.asarray(cal, float))
        # before a sensor's first usable sample: its segment upright, facing global X
        self._sensor_global = self._mount.copy()
        self._gyro_norm = np.zeros(anatomy.NUM_IMUS)
        cam = rig.camera
        self._root_pos = np.zeros(3) if cam is None else np.array([0.0, 0.0, DEFAULT_DEPTH_M])
        self._sigma, self._sigma_time = 0.0, -np.inf

    # -- orientation ------------------------------------------------------------------------------
    def _update_sensors(self, imu: ImuSample) -> np.ndarray:
        q = np.asarray(imu.orientation, float)[self._order]
        acc = np.asarray(imu.free_accel_mps2, float)[self._order]
        valid = np.asarray(imu.valid, bool)[self._order]
        norm = np.linalg.norm(q, axis=-1)
        with np.errstate(invalid="ignore"):
            usable = valid & np.isfinite(q).all(-1) & np.isfinite(acc).all(-1) & (np.abs(norm - 1.0) < 0.1)
        if usable.any():
            self._sensor_global[usable] = q[usable] / norm[usable, None]
        gyro = np.asarray(imu.gyro_radps, float)[self._order]
        fresh = usable & np.isfinite(gyro).all(-1)
        self._gyro_norm[fresh] = np.linalg.norm(gyro[fresh], axis=-1)
        held = np.zeros(len(self._order), bool)
        held[self._order] = ~usable  # back in the rig's sensor order
        return held

    def _globals(self) -> np.ndarray:
        """(24, 4) global rotations body -> camera."""
        seg = quat_multiply(self._to_cam, quat_multiply(self._sensor_global, quat_conjugate(self._mount)))
        s = {n: seg[i] for i, n in enumerate(anatomy.IMU_NAMES)}
        g = np.empty((NUM_JOINTS, 4))
        g[0] = s["pelvis"]
        g[JOINT_INDEX["head"]] = s["head"]
        for side, name in (("l", "left"), ("r", "right")):
            for j in ("elbow", "wrist", "hand"):
                g[JOINT_INDEX[f"{side}_{j}"]] = s[f"{name}_forearm"]
            for j in ("knee", "ankle", "foot"):
                g[JOINT_INDEX[f"{side}_{j}"]] = s[f"{name}_lower_leg"]
        spine = _fraction(np.repeat(s["pelvis"][None], 4, 0), np.repeat(s["head"][None], 4, 0), self._spine_w)
        g[self._spine_j] = spine
        g[[JOINT_INDEX["l_collar"], JOINT_INDEX["r_collar"]]] = spine[2]
        g[self._end_j] = _fraction(np.stack([spine[2], spine[2], s["pelvis"], s["pelvis"]]),
                                   np.stack([s["left_forearm"], s["right_forearm"], s["left_lower_leg"],
                                             s["right_lower_leg"]]), self._end_w)
        return g

    # -- translation ------------------------------------------------------------------------------
    def _solve_root(self, frame: CameraFrame, g: np.ndarray, rel_joints: np.ndarray) -> np.ndarray | None:
        cam = self._rig.camera
        uv = np.asarray(frame.keypoints_px, float)[self._torso_lm]
        conf = np.nan_to_num(np.asarray(frame.confidence, float)[self._torso_lm], nan=0.0)
        with np.errstate(invalid="ignore"):
            ok = (np.isfinite(uv).all(-1) & (conf >= self.min_confidence) & (uv[:, 0] >= 0) & (uv[:, 1] >= 0)
                  & (uv[:, 0] <= cam.width) & (uv[:, 1] <= cam.height))
        if ok.sum() < 3:
            return None
        K, dist = np.asarray(cam.K, float), np.asarray(cam.distortion, float)
        if dist.size and np.any(dist != 0):
            xy = cv2.undistortPoints(uv[ok].reshape(-1, 1, 2), K, dist).reshape(-1, 2)
        else:
            xy = (uv[ok] - K[:2, 2]) / np.diag(K)[:2]
        body = self._torso_body[ok]
        X = rel_joints[body] + quat_rotate(g[body], self._torso_pos[ok])  # pelvis-relative, camera axes
        # (X + t)_x = x (X + t)_z and the same for y: linear in t
        a = np.zeros((2 * len(xy), 3))
        a[0::2, 0], a[1::2, 1] = 1.0, 1.0
        a[0::2, 2], a[1::2, 2] = -xy[:, 0], -xy[:, 1]
        b = np.empty(2 * len(xy))
        b[0::2] = xy[:, 0] * X[:, 2] - X[:, 0]
        b[1::2] = xy[:, 1] * X[:, 2] - X[:, 1]
        w = np.repeat(conf[ok], 2)
        t, *_ = np.linalg.lstsq(a * w[:, None], b * w, rcond=None)
        return t if np.isfinite(t).all() and t[2] > 0.3 else None

    def step(self, imu: ImuSample, frame: CameraFrame | None) -> Estimate:
        if self._rig is None:
            raise ConfigError("imu_segments: call reset(rig) before step")
        start = time.perf_counter()
        held = self._update_sensors(imu)
        g = self._globals()
        local = np.empty_like(g)
        local[0] = g[0]
        local[1:] = quat_multiply(quat_conjugate(g[self._parents]), g[1:])
        local = np.where(local[:, :1] < 0, -local, local)
        local /= np.linalg.norm(local, axis=-1, keepdims=True)
        bones = quat_rotate(g[self._parents], self._offsets[1:])
        rel = self._ancestors[:, 1:] @ bones  # joint positions relative to the pelvis
        used = False
        if frame is not None and self._rig.camera is not None:
            conf = np.nan_to_num(np.asarray(frame.confidence, float), nan=0.0, posinf=0.0, neginf=0.0)
            self._sigma, self._sigma_time = float(np.clip(conf, 0.0, 1.0).mean()), imu.time_s
            t = self._solve_root(frame, g, rel)
            if t is not None:
                self._root_pos, used = t, True
        sigma = self._sigma if imu.time_s - self._sigma_time <= SIGMA_HOLD_S else 0.0
        contact = 1.0 / (1.0 + (self._gyro_norm[_LOWER_LEGS] / CONTACT_GYRO_HALF_RADPS) ** 4)
        lq = local
        diag = Diagnostics(sigma=sigma, branch_weight_vision=1.0 if used else 0.0, contact_prob=contact,
                           imu_held=held, camera_used=used, step_time_s=time.perf_counter() - start)
        return Estimate(time_s=float(imu.time_s), local_quat=lq, root_quat_cam=lq[0].copy(),
                        root_pos_cam_m=self._root_pos.copy(), joint_pos_cam_m=rel + self._root_pos, diagnostics=diag)

