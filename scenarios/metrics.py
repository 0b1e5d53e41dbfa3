"""Scores of an estimate against the ground truth it never saw (definitions: docs/METRICS.md,
FACTS.md section 7).

Everything is compared in the camera frame (the frame estimators report in), on the IMU clock:
per-frame errors first (`frame_errors`, kept for plots of error over time), then means per phase
of what the camera could see (`phase_masks`, with the derived "reentry" phase) and overall, and the
re-entry recovery time (`recovery_times_s`). `score` does all of it for one recording.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np

from sim.body import anatomy
from sim.body.kinematics import attached_points, foot_point_positions, forward_kinematics
from sim.body.skeleton import BodyShape, Skeleton
from sim.errors import ConfigError
from sim.frames import matrix_to_quat, quat_multiply
from sim.sensors.labels import PHASES

OUT_OF_VIEW_PHASE = PHASES.index("out_of_view")
NO_EXPOSURE = -1  # IMU frames before the first camera exposure: no phase (counted in "overall" only)
REENTRY = "reentry"
REENTRY_WINDOW_S = 2.0  # the "reentry" phase: this long after each re-entry into the view
RECOVERY_THRESHOLD_CM = 20.0  # re-entry recovery: TE back under this ...
RECOVERY_HOLD_S = 0.5  # ... and staying under it this long
CLOCK_TOLERANCE_S = 1e-9  # an exposure landing on an IMU tick by arithmetic counts as at or before it
ALL_PHASES = PHASES + (REENTRY, "overall")

# Metric name -> unit; the order of the table's rows.
METRICS = {
    "mpjpe_mm": "mm", "pa_mpjpe_mm": "mm", "pve_mm": "mm", "te_cm": "cm", "jitter_mps3": "m/s^3",
    "foot_skate_cmps": "cm/s", "jitter_gt_mps3": "m/s^3", "foot_skate_gt_cmps": "cm/s",
}


# ----------------------------------------------------------------------------------- frames

def world_to_camera(points_world_m: np.ndarray, rotation_cam_to_world: np.ndarray,
                    camera_position_m: np.ndarray) -> np.ndarray:
    """(..., 3) world points in the camera frame (OpenCV axes): R^T (p - c)."""
    R = np.asarray(rotation_cam_to_world, float)
    return (np.asarray(points_world_m, float) - np.asarray(camera_position_m, float)) @ R


def world_quat_to_camera(quat_world: np.ndarray, rotation_cam_to_world: np.ndarray) -> np.ndarray:
    """(..., 4) body -> world rotations as body -> camera rotations."""
    q_wc = matrix_to_quat(np.asarray(rotation_cam_to_world, float).T)
    return quat_multiply(q_wc, quat_world)


@dataclass(frozen=True)
class CameraTruth:
    """The ground truth the scores need, in the camera frame, on the IMU clock (T frames)."""

    time_s: np.ndarray
    joint_pos_cam_m: np.ndarray  # (T, 24, 3)
    root_pos_cam_m: np.ndarray  # (T, 3)
    surface_pos_world_m: np.ndarray  # (T, P, 3) as stored (float32, world): moved in chunks by `pve_mm`
    joint_global_quat_world: np.ndarray  # (T, 24, 4), for the foot points in the world
    joint_pos_world_m: np.ndarray  # (T, 24, 3)
    foot_contact: np.ndarray  # (T, 2) bool
    rotation_cam_to_world: np.ndarray  # (3, 3)
    camera_position_m: np.ndarray  # (3,)
    skeleton: Skeleton  # the subject's (known) shape
    cam_time_s: np.ndarray | None  # (F,) exposure times
    cam_phase: np.ndarray | None  # (F,)


def camera_truth(recording) -> CameraTruth:
    """The truth of a session recording moved into its camera's frame (a replay has no camera:
    ConfigError)."""
    gt = recording.ground_truth()
    name = getattr(recording, "path", None) or "recording"
    if gt.camera_rotation_cam_to_world is None or gt.camera_position_m is None:
        raise ConfigError(f"{name}: meta camera.rotation_cam_to_world / camera.position_m missing: "
                          "scores are taken in the camera frame, so the recording needs a camera (a replay has none)")
    R, c = np.asarray(gt.camera_rotation_cam_to_world, float), np.asarray(gt.camera_position_m, float)
    shape = recording.meta.get("body_shape")
    skel = Skeleton(BodyShape(**shape)) if shape else Skeleton()
    streams = recording.streams
    return CameraTruth(
        time_s=np.asarray(recording["time_s"], float),
        joint_pos_cam_m=world_to_camera(gt.gt_joint_pos_m, R, c),
        root_pos_cam_m=world_to_camera(gt.gt_root_pos_m, R, c),
        surface_pos_world_m=gt.gt_surface_pos_m,
        joint_global_quat_world=np.asarray(gt.gt_joint_global_quat, float),
        joint_pos_world_m=np.asarray(gt.gt_joint_pos_m, float),
        foot_contact=np.asarray(gt.gt_foot_contact, bool),
        rotation_cam_to_world=R, camera_position_m=c, skeleton=skel,
        cam_time_s=np.asarray(streams["cam_time_s"], float) if "cam_time_s" in streams else None,
        cam_phase=None if gt.cam_phase is None else np.asarray(gt.cam_phase, np.int64),
    )


# ----------------------------------------------------------------------------------- errors

def mpjpe_mm(est_joints_m: np.ndarray, true_joints_m: np.ndarray) -> np.ndarray:
    """(T,) mean joint position error after moving both roots (joint 0) to the origin, mm."""
    e = est_joints_m - est_joints_m[:, :1]
    t = true_joints_m - true_joints_m[:, :1]
    return 1000.0 * np.linalg.norm(e - t, axis=-1).mean(axis=-1)


def similarity_align(source: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(T, N, 3) `source` moved by the per-frame similarity (scale, rotation, translation) that
    best fits it onto `target` in least squares (Umeyama 1991, closed form, reflections excluded).
    scipy.spatial.procrustes is not this: it rescales both sets to unit norm, so its residual is not
    in the truth's units."""
    mu_s, mu_t = source.mean(axis=1, keepdims=True), target.mean(axis=1, keepdims=True)
    s, t = source - mu_s, target - mu_t
    var_s = (s ** 2).sum(axis=(1, 2)) / source.shape[1]
    cov = np.einsum("tni,tnj->tij", t, s) / source.shape[1]  # target x source^T
    U, D, Vt = np.linalg.svd(cov)
    sign = np.sign(np.linalg.det(U) * np.linalg.det(Vt))
    sign[sign == 0] = 1.0
    S = np.ones((len(source), 3))
    S[:, 2] = sign
    R = np.einsum("tij,tj,tjk->tik", U, S, Vt)
    scale = (D * S).sum(axis=1) / np.where(var_s > 0, var_s, 1.0)
    return scale[:, None, None] * np.einsum("tij,tnj->tni", R, s) + mu_t


def pa_mpjpe_mm(est_joints_m: np.ndarray, true_joints_m: np.ndarray) -> np.ndarray:
    """(T,) mean joint position error after the per-frame similarity alignment of the estimate onto
    the truth, mm."""
    aligned = similarity_align(est_joints_m, true_joints_m)
    return 1000.0 * np.linalg.norm(aligned - true_joints_m, axis=-1).mean(axis=-1)


def te_cm(est_root_m: np.ndarray, true_root_m: np.ndarray) -> np.ndarray:
    """(T,) root (pelvis joint) position error, cm."""
    return 100.0 * np.linalg.norm(est_root_m - true_root_m, axis=-1)


def jitter_mps3(joints_m: np.ndarray, dt_s: float) -> np.ndarray:
    """(T,) mean magnitude over joints of the third time derivative of the joint positions, m/s^3,
    from the third finite difference (exact on cubics); the value over frames k..k+3 is given to
    frame k+2, and the first two frames and the last one have none (NaN)."""
    out = np.full(joints_m.shape[0], np.nan)
    if joints_m.shape[0] >= 4:
        d3 = np.diff(joints_m, n=3, axis=0) / dt_s ** 3
        out[2:-1] = np.linalg.norm(d3, axis=-1).mean(axis=-1)
    return out


def foot_skate_cmps(skel: Skeleton, global_quats_world: np.ndarray, joints_world_m: np.ndarray,
                    contact: np.ndarray, dt_s: float) -> np.ndarray:
    """(T,) horizontal speed of the sole points (heel and ball of `anatomy.foot_points`) of the
    feet the truth has in contact (`gt_foot_contact`), averaged over those points, cm/s; NaN in
    frames with no foot in contact. A foot that is planted should not move."""
    pts = foot_point_positions(skel, global_quats_world, joints_world_m)
    speeds = []
    for side in ("l", "r"):
        v = [np.linalg.norm(np.gradient(pts[f"{side}_{p}"][:, :2], dt_s, axis=0), axis=-1) for p in ("heel", "ball")]
        speeds.append(0.5 * (v[0] + v[1]))
    speed = np.stack(speeds, axis=1)  # (T, 2)
    n = contact.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, 100.0 * (speed * contact).sum(axis=1) / np.maximum(n, 1), np.nan)


PVE_CHUNK_FRAMES = 2048  # frames per chunk of `pve_mm`: a 30-min session's surface never held whole in float64


def pve_mm(skel: Skeleton, est_global_quat_cam: np.ndarray, est_joints_cam_m: np.ndarray, truth: CameraTruth) -> np.ndarray:
    """(T,) mean surface-point error after root alignment, mm: the surface points of `skel`
    (`anatomy.surface_points`) carried by the estimated joints and global rotations (camera frame)
    against the recorded ones moved into the camera frame, in chunks of frames."""
    bodies, offsets = anatomy.surface_points(skel)
    R, c = truth.rotation_cam_to_world, truth.camera_position_m
    out = np.empty(len(est_joints_cam_m))
    for s in range(0, len(out), PVE_CHUNK_FRAMES):
        e = slice(s, s + PVE_CHUNK_FRAMES)
        est = attached_points(est_global_quat_cam[e], est_joints_cam_m[e], bodies, offsets) - est_joints_cam_m[e, :1]
        true = world_to_camera(truth.surface_pos_world_m[e], R, c) - truth.joint_pos_cam_m[e, :1]
        out[e] = 1000.0 * np.linalg.norm(est - true, axis=-1).mean(axis=-1)
    return out


@dataclass(frozen=True)
class FrameErrors:
    """Per-frame errors on the IMU clock (T,); NaN where a metric has no value at that frame
    (jitter at the ends, foot skate with no foot in contact)."""

    time_s: np.ndarray
    values: dict  # metric name (METRICS) -> (T,)


def frame_errors(est, truth: CameraTruth, shape: str = "known") -> FrameErrors:
    """Per-frame errors of an EstimateSequence against the camera-frame truth. `shape`: the body
    shape whose surface points the estimate carries for PVE, "known" (the subject's, as the truth)
    or "mean" (the mean shape)."""
    if shape not in ("known", "mean"):
        raise ConfigError(f"frame_errors: shape={shape!r}: expected 'known' or 'mean'")
    T = len(truth.time_s)
    if len(est.time_s) != T or not np.allclose(est.time_s, truth.time_s, atol=1e-6):
        raise ConfigError(f"frame_errors: estimate '{est.name}' has {len(est.time_s)} steps whose times do not match "
                          f"the recording's {T} IMU frames (run it with estimator.run_estimator on that recording)")
    dt = float(np.median(np.diff(truth.time_s))) if T > 1 else 1.0
    est_j = np.asarray(est.joint_pos_cam_m, float)
    skel = truth.skeleton if shape == "known" else Skeleton()
    est_glob_cam, _ = forward_kinematics(skel, est_j[:, 0], np.asarray(est.local_quat, float))
    pve = pve_mm(skel, est_glob_cam, est_j, truth)
    # Foot skate is horizontal, so it is taken in the world: the estimate moved there with the true camera pose.
    R, c = truth.rotation_cam_to_world, truth.camera_position_m
    est_j_world = est_j @ R.T + c
    est_glob_world = quat_multiply(matrix_to_quat(R), est_glob_cam)
    values = {
        "mpjpe_mm": mpjpe_mm(est_j, truth.joint_pos_cam_m),
        "pa_mpjpe_mm": pa_mpjpe_mm(est_j, truth.joint_pos_cam_m),
        "pve_mm": pve,
        "te_cm": te_cm(np.asarray(est.root_pos_cam_m, float), truth.root_pos_cam_m),
        "jitter_mps3": jitter_mps3(est_j, dt),
        "foot_skate_cmps": foot_skate_cmps(skel, est_glob_world, est_j_world, truth.foot_contact, dt),
        "jitter_gt_mps3": jitter_mps3(truth.joint_pos_cam_m, dt),
        "foot_skate_gt_cmps": foot_skate_cmps(truth.skeleton, truth.joint_global_quat_world, truth.joint_pos_world_m,
                                              truth.foot_contact, dt),
    }
    return FrameErrors(time_s=truth.time_s, values=values)


# ----------------------------------------------------------------------------------- phases

def imu_phases(imu_time_s: np.ndarray, cam_time_s: np.ndarray, cam_phase: np.ndarray) -> np.ndarray:
    """(T,) phase index (PHASES) of each IMU frame: that of the latest exposure at or before it
    (exposure time, not delivery: the phase is what the camera could see at that instant);
    NO_EXPOSURE before the first exposure."""
    k = np.searchsorted(np.asarray(cam_time_s, float), np.asarray(imu_time_s, float) + CLOCK_TOLERANCE_S, side="right") - 1
    phase = np.asarray(cam_phase, np.int64)
    return np.where(k >= 0, phase[np.clip(k, 0, None)], NO_EXPOSURE)


def reentries(phase: np.ndarray) -> np.ndarray:
    """Indices of IMU frames where the person re-enters the view: the phase is in view (any phase
    but out_of_view) and the last labelled phase before it was out_of_view."""
    labelled = np.flatnonzero(phase != NO_EXPOSURE)
    p = phase[labelled]
    hit = (p[1:] != OUT_OF_VIEW_PHASE) & (p[:-1] == OUT_OF_VIEW_PHASE)
    return labelled[1:][hit]


def phase_masks(time_s: np.ndarray, phase: np.ndarray, window_s: float = REENTRY_WINDOW_S) -> dict[str, np.ndarray]:
    """(T,) boolean masks per phase name: the camera phases, "reentry" (the `window_s` after each
    re-entry, overlapping the camera phases) and "overall" (every frame)."""
    masks = {name: phase == i for i, name in enumerate(PHASES)}
    re = np.zeros(len(time_s), bool)
    for k in reentries(phase):  # few re-entries per recording
        re |= (time_s >= time_s[k]) & (time_s < time_s[k] + window_s - CLOCK_TOLERANCE_S)
    masks[REENTRY] = re
    masks["overall"] = np.ones(len(time_s), bool)
    return masks


def recovery_times_s(time_s: np.ndarray, te: np.ndarray, starts: np.ndarray,
                     threshold_cm: float = RECOVERY_THRESHOLD_CM, hold_s: float = RECOVERY_HOLD_S) -> list[float | None]:
    """Per start index (re-entries): the time until TE is under `threshold_cm` and stays under it
    for `hold_s` (frames i..j all under, t_j - t_i >= hold_s, inside the recording); None if never."""
    T = len(time_s)
    below = np.asarray(te) < threshold_cm
    # first frame at or after i that is not below (T if none): runs of "below" end just before it
    idx = np.where(~below, np.arange(T), T)
    next_fail = np.minimum.accumulate(idx[::-1])[::-1]
    last = np.clip(next_fail - 1, 0, T - 1)
    ok = below & (time_s[last] - time_s >= hold_s - CLOCK_TOLERANCE_S)
    ok_at = np.flatnonzero(ok)
    out: list[float | None] = []
    for k in np.asarray(starts, int):
        j = np.searchsorted(ok_at, k)
        out.append(None if j == len(ok_at) else float(time_s[ok_at[j]] - time_s[k]))
    return out


# ----------------------------------------------------------------------------------- scores

@dataclass(frozen=True)
class Scores:
    """Mean of each metric per phase (only phases with frames holding a value: no NaN), frames per
    phase, and the re-entry times with their recovery times (None: never recovered)."""

    estimator: str
    values: dict  # metric -> {phase -> float}
    frames: dict  # phase -> number of IMU frames
    reentry_s: list = field(default_factory=list)
    recovery_s: list = field(default_factory=list)
    recovery_threshold_cm: float = RECOVERY_THRESHOLD_CM
    recovery_hold_s: float = RECOVERY_HOLD_S

    def table(self) -> str:
        """Rows metrics, columns phases (those with frames); "-" where a metric has no value."""
        cols = [p for p in ALL_PHASES if self.frames.get(p, 0) > 0]
        head = ["metric"] + cols
        rows = [["frames"] + [str(self.frames[p]) for p in cols]]
        for m in METRICS:
            rows.append([m] + [f"{self.values[m][p]:.1f}" if p in self.values.get(m, {}) else "-" for p in cols])
        widths = [max(len(r[i]) for r in [head] + rows) for i in range(len(head))]
        lines = ["  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths))) for r in [head] + rows]
        rec = ", ".join("never" if r is None else f"{r:.2f} s" for r in self.recovery_s) or "no re-entry"
        lines.append(f"re-entry recovery (TE < {self.recovery_threshold_cm:g} cm for {self.recovery_hold_s:g} s): {rec}")
        return f"{self.estimator}\n" + "\n".join(lines)

    def to_dict(self) -> dict:
        """JSON-ready (finite floats, None for a re-entry never recovered from)."""
        return {"estimator": self.estimator, "units": dict(METRICS), "values": self.values, "frames": self.frames,
                "reentry_s": self.reentry_s, "recovery_s": self.recovery_s,
                "recovery_threshold_cm": self.recovery_threshold_cm, "recovery_hold_s": self.recovery_hold_s}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), allow_nan=False)


def aggregate(errors: FrameErrors, masks: dict[str, np.ndarray]) -> dict:
    """metric -> {phase -> mean over the phase's frames that hold a value}; phases without any left out."""
    out = {}
    for m, v in errors.values.items():
        row = {}
        for p, mask in masks.items():
            sel = v[mask & np.isfinite(v)]
            if len(sel):
                row[p] = float(sel.mean())
        out[m] = row
    return out


def score(est, recording, *, truth: CameraTruth | None = None, shape: str = "known",
          recovery_threshold_cm: float = RECOVERY_THRESHOLD_CM, recovery_hold_s: float = RECOVERY_HOLD_S,
          reentry_window_s: float = REENTRY_WINDOW_S) -> Scores:
    """Scores of an EstimateSequence on the recording it was run on (`truth`: a `camera_truth`
    of it, to reuse across estimators)."""
    for key, v in (("recovery_threshold_cm", recovery_threshold_cm), ("recovery_hold_s", recovery_hold_s),
                   ("reentry_window_s", reentry_window_s)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ConfigError(f"score: {key}={v!r} must be a positive number")
    truth = camera_truth(recording) if truth is None else truth
    errors = frame_errors(est, truth, shape)
    if truth.cam_phase is None or truth.cam_time_s is None:
        phase = np.full(len(truth.time_s), NO_EXPOSURE)
    else:
        phase = imu_phases(truth.time_s, truth.cam_time_s, truth.cam_phase)
    masks = phase_masks(truth.time_s, phase, reentry_window_s)
    starts = reentries(phase)
    return Scores(
        estimator=est.name, values=aggregate(errors, masks),
        frames={p: int(m.sum()) for p, m in masks.items() if m.any()},
        reentry_s=[float(truth.time_s[k]) for k in starts],
        recovery_s=recovery_times_s(truth.time_s, errors.values["te_cm"], starts, recovery_threshold_cm, recovery_hold_s),
        recovery_threshold_cm=float(recovery_threshold_cm), recovery_hold_s=float(recovery_hold_s))
