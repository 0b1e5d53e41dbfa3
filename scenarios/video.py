"""A review video of a scenario run: for each camera exposure, the camera's view rendered again with
the detector's keypoints, the true skeleton and each estimate's skeleton drawn on it, and beside it
a side view of the skeletons (depth against height in the camera frame, where a monocular estimate
goes wrong first), with a legend, the time and the camera phase.

The camera view is rendered by the session's own machinery (`sim.world.scene.build_scene_cached`,
`sim.capture.session.scene_schedule`, `SceneModel.pose_scheduled`, `sim.sensors.visibility.RenderVisibility`, the lens map of
`sim.world.camera.PinholeCamera`), from the session spec the recording stores (`meta["spec"]`) and
its ground-truth poses (`gt_qpos`); skeletons are projected with the same `PinholeCamera.project`
(intrinsics and distortion). The side view is drawn with cv2 in 2D (no second render: cheap, and
it cannot fail on a scene a side camera would see badly).

Clocks: estimates and ground truth are on the IMU clock; exposure i shows IMU step
`exposure_steps(...)[i]`, the latest step at or before its exposure time (the estimate at a step
is the estimator's pose for that instant, so estimate, truth and picture show the same instant;
with a camera rate that divides the IMU rate it is the exposure itself). Frames are encoded as they
are drawn (no frame kept) into a temporary file beside the target, checked to read back with
cv2.VideoCapture, then renamed (`sim.atomic.atomic_path`).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import cv2
import mujoco
import numpy as np

from estimator.run import EstimateSequence
from scenarios.metrics import CLOCK_TOLERANCE_S
from scenarios.plots import check_output_path
from sim.atomic import atomic_path
from sim.body.skeleton import PARENTS, Skeleton
from sim.capture.session import scene_schedule
from sim.capture.spec import SessionSpec
from sim.errors import ConfigError
from sim.sensors.labels import PHASES
from sim.sensors.visibility import RenderVisibility
from sim.world.scene import build_scene, build_scene_cached

FOURCC = "mp4v"  # what this OpenCV (opencv-python-headless, no H.264 encoder) writes into .mp4
BONES = np.array([(PARENTS[j], j) for j in range(1, len(PARENTS))])  # (23, 2) parent, child
TRUTH_BGR = (255, 255, 255)
# Estimator skeletons, in the order of the `estimates` dict (never red/green: those are confidences).
ESTIMATE_BGR = ((255, 160, 0), (255, 0, 255), (0, 200, 255), (255, 255, 0), (0, 120, 255), (203, 150, 255),
                (160, 160, 0), (255, 70, 60), (40, 90, 160), (150, 110, 230))
SIDE_BACKGROUND_BGR = (32, 32, 32)
SIDE_MARGIN_M = 0.6  # the side view shows the truth's extent over the whole recording plus this ...
SIDE_REACH_M = 3.0  # ... and most of each estimate's, up to this far beyond the truth's
MIN_DEPTH_M = 0.05  # a joint nearer than this to the camera plane is not projected (as PinholeCamera.in_image)
FONT = cv2.FONT_HERSHEY_SIMPLEX


def exposure_steps(imu_time_s: np.ndarray, cam_time_s: np.ndarray) -> np.ndarray:
    """(F,) index of the latest IMU step at or before each exposure time (within CLOCK_TOLERANCE_S,
    so an exposure that lands on an IMU tick by arithmetic is that tick); 0 before the first step."""
    k = np.searchsorted(np.asarray(imu_time_s, float), np.asarray(cam_time_s, float) + CLOCK_TOLERANCE_S,
                        side="right") - 1
    return np.clip(k, 0, None)


def _session_spec(recording) -> SessionSpec:
    where = getattr(recording, "path", None) or "recording"
    if "cam_time_s" not in recording.streams:
        raise ConfigError(f"{where}: has no camera streams (cam_*): a video needs a session with a camera")
    data = recording.meta.get("spec")
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: meta['spec'] is missing: the video renders the scene from the session spec "
                          "the recording stores; make the recording with sim.capture.session.simulate_spec")
    spec = SessionSpec.from_dict(data, where=f"{where}: meta['spec']")
    if spec.scene is None or len(spec.scene.cameras) != 1:
        raise ConfigError(f"{where}: meta['spec'].scene must hold the one camera the session used")
    cam, meta = spec.scene.cameras[0], recording.meta.get("camera", {})
    same = (np.allclose(cam.K, np.asarray(meta.get("K", np.zeros((3, 3))), float))
            and np.allclose(cam.rotation_cam_to_world, np.asarray(meta.get("rotation_cam_to_world", np.zeros((3, 3)))))
            and np.allclose(cam.position_m, np.asarray(meta.get("position_m", np.zeros(3)), float))
            and list(cam.distortion) == list(meta.get("distortion", [])))
    if not same:
        raise ConfigError(f"{where}: meta['camera'] does not describe meta['spec']'s camera '{cam.name}' "
                          "(K, distortion or pose differ): the recording's metadata is inconsistent")
    return spec


class CameraView:
    """The recording's camera view rendered again off-screen, one image per exposure, without any
    overlay: `with CameraView(rec) as view: rgb = view.render(i)`. The body is posed from the
    ground truth (`gt_qpos`) at `steps[i]`; panels and lights as the session had them. Straps are
    not placed: IMU sites are markers the renderer does not draw."""

    def __init__(self, recording) -> None:
        spec = _session_spec(recording)
        self.camera = spec.scene.cameras[0]
        self.cam_time_s = np.asarray(recording["cam_time_s"], float)
        imu_time_s = np.asarray(recording["time_s"], float)
        self.steps = exposure_steps(imu_time_s, self.cam_time_s)
        self._qpos = recording["gt_qpos"]
        self.sm = build_scene_cached(spec.scene, Skeleton(spec.body), build_scene)
        self._mocap, self._lights = scene_schedule(self.sm, spec.faults, self.cam_time_s, imu_time_s,
                                                    np.asarray(recording["gt_root_pos_m"], float))
        self._data = mujoco.MjData(self.sm.model)
        self._renderer: RenderVisibility | None = RenderVisibility(self.sm, self.camera)

    def __len__(self) -> int:
        return len(self.cam_time_s)

    def render(self, i: int) -> np.ndarray:
        """(H, W, 3) uint8 RGB of exposure i as the camera saw it (through its lens)."""
        if self._renderer is None:
            raise ConfigError("CameraView: render() after close()")
        qpos = np.asarray(self._qpos[self.steps[i]], float)
        self.sm.pose_scheduled(self._data, qpos, self._mocap[i], self._lights[i])
        return self._renderer.rgb(self._data)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> "CameraView":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _check_estimates(recording, estimates, path: Path) -> dict[str, EstimateSequence]:
    if not isinstance(estimates, Mapping):
        raise ConfigError(f"{path}: estimates must be a dict name -> EstimateSequence, not {type(estimates).__name__}")
    t = np.asarray(recording["time_s"], float)
    for name, est in estimates.items():
        if not isinstance(est, EstimateSequence):
            raise ConfigError(f"{path}: estimates['{name}'] is a {type(est).__name__}, not an "
                              "estimator.run.EstimateSequence")
        if len(est.time_s) != len(t) or not np.allclose(est.time_s, t, atol=1e-6):
            raise ConfigError(f"{path}: estimates['{name}'] has {len(est.time_s)} steps whose times do not match the "
                              f"recording's {len(t)} IMU frames (run it with estimator.run_estimator on that "
                              "recording)")
        if np.shape(est.joint_pos_cam_m) != (len(t), len(PARENTS), 3):
            raise ConfigError(f"{path}: estimates['{name}'].joint_pos_cam_m has shape {np.shape(est.joint_pos_cam_m)}, "
                              f"expected {(len(t), len(PARENTS), 3)}")
    if len(estimates) > len(ESTIMATE_BGR):
        raise ConfigError(f"{path}: {len(estimates)} estimates; the video draws at most {len(ESTIMATE_BGR)}")
    return dict(estimates)


def _project(camera, points_cam_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (..., 2) of camera-frame points through the camera's lens, and whether each can be
    drawn (finite, in front of the camera). Far-off pixels are clipped to a sane range for cv2."""
    world = points_cam_m @ camera.rotation_cam_to_world.T + np.asarray(camera.position_m)
    finite = np.isfinite(world).all(axis=-1)
    uv, depth = camera.project(np.where(finite[..., None], world, 0.0))
    ok = finite & (depth > MIN_DEPTH_M) & np.isfinite(uv).all(axis=-1)
    lim = 4 * max(camera.width, camera.height)
    return np.clip(np.nan_to_num(uv), -lim, lim), ok


class _SideView:
    """The skeletons seen from the camera's side (orthographic, along the camera's x axis): depth z
    to the right, height (-y) up, on a fixed scale that fits the truth's extent over the recording."""

    def __init__(self, size_px: tuple[int, int], truth_cam_m: np.ndarray, estimates_cam_m: list[np.ndarray],
                 camera) -> None:
        self.width, self.height = size_px
        zy = lambda p: np.stack([p[..., 2], -p[..., 1]], axis=-1).reshape(-1, 2)  # noqa: E731
        truth = zy(truth_cam_m)
        lo, hi = truth.min(axis=0), truth.max(axis=0)
        for est in estimates_cam_m:  # most of each estimate too, but not a runaway one
            pts = zy(est)
            pts = pts[np.isfinite(pts).all(axis=1)]
            if len(pts):
                lo = np.minimum(lo, np.maximum(np.percentile(pts, 2, axis=0), truth.min(axis=0) - SIDE_REACH_M))
                hi = np.maximum(hi, np.minimum(np.percentile(pts, 98, axis=0), truth.max(axis=0) + SIDE_REACH_M))
        lo, hi = lo - SIDE_MARGIN_M, hi + SIDE_MARGIN_M
        top = 60  # legend rows above the plot
        self.scale = min(self.width / (hi[0] - lo[0]), (self.height - top) / (hi[1] - lo[1]))
        self.lo, self.hi = lo, hi
        self.background = self._background(camera)

    def to_px(self, points_cam_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        z, up = points_cam_m[..., 2], -points_cam_m[..., 1]
        px = np.stack([(z - self.lo[0]) * self.scale, self.height - 1 - (up - self.lo[1]) * self.scale], axis=-1)
        ok = np.isfinite(px).all(axis=-1)
        lim = 4 * max(self.width, self.height)
        return np.clip(np.nan_to_num(px), -lim, lim), ok

    def _background(self, camera) -> np.ndarray:
        img = np.empty((self.height, self.width, 3), np.uint8)
        img[:] = SIDE_BACKGROUND_BGR
        # the floor (world z = 0) in the camera's y-z plane: c_z + R[2, 1] y + R[2, 2] z = 0
        R, c = camera.rotation_cam_to_world, np.asarray(camera.position_m, float)
        if abs(R[2, 1]) > 1e-6:
            z = np.array([self.lo[0], self.hi[0]])
            floor = np.stack([np.zeros(2), -(c[2] + R[2, 2] * z) / R[2, 1], z], axis=1)
            px, _ = self.to_px(floor)
            cv2.line(img, tuple(int(v) for v in px[0]), tuple(int(v) for v in px[1]), (90, 90, 90), 1, cv2.LINE_AA)
        for d in np.arange(np.ceil(self.lo[0]), self.hi[0]):  # a tick per metre of depth
            u = int((d - self.lo[0]) * self.scale)
            cv2.line(img, (u, self.height - 1), (u, self.height - 8), (150, 150, 150), 1)
            cv2.putText(img, f"{d:.0f} m", (u + 2, self.height - 10), FONT, 0.35, (150, 150, 150), 1, cv2.LINE_AA)
        return img


def _draw_skeleton(img: np.ndarray, px: np.ndarray, ok: np.ndarray, bgr, thickness: int) -> None:
    """Bones (both ends drawable) as one polyline call, joints as dots; px (24, 2), ok (24,)."""
    keep = ok[BONES[:, 0]] & ok[BONES[:, 1]]
    if keep.any():
        segs = np.rint(px[BONES[keep]]).astype(np.int32)  # (n, 2 ends, 2)
        cv2.polylines(img, list(segs), False, bgr, thickness, cv2.LINE_AA)
    for u, v in np.rint(px[ok]).astype(int):
        cv2.circle(img, (int(u), int(v)), thickness + 1, bgr, -1, cv2.LINE_AA)


def _draw_keypoints(img: np.ndarray, keypoints_px: np.ndarray, confidence: np.ndarray) -> None:
    """Detections coloured by confidence: red (0) to green (1), as sim.capture.overlay draws them."""
    for (u, v), c in zip(keypoints_px[confidence > 0], confidence[confidence > 0]):
        cv2.circle(img, (int(round(u)), int(round(v))), 3, (0, int(255 * c), int(255 * (1 - c))), -1)


def _label(img: np.ndarray, text: str, org: tuple[int, int], bgr=(255, 255, 255), scale: float = 0.45) -> None:
    """Text on a dark box, legible on any background."""
    (w, h), base = cv2.getTextSize(text, FONT, scale, 1)
    x, y = org
    cv2.rectangle(img, (x - 2, y - h - 3), (x + w + 2, y + base), (0, 0, 0), -1)
    cv2.putText(img, text, (x, y), FONT, scale, bgr, 1, cv2.LINE_AA)


def _legend(img: np.ndarray, names: list[str], org: tuple[int, int], caption: str = "") -> None:
    """Skeleton colours, the keypoint confidence scale and an optional caption, in rows from `org`
    wrapped at the image's width."""
    x0, width = org[0], img.shape[1]
    x, y = org
    entries = [("truth", TRUTH_BGR)] + [(n, ESTIMATE_BGR[k]) for k, n in enumerate(names)]
    entries += [("keypoint confidence", None)] + [(f"{c:g}", c) for c in (0.0, 0.5, 1.0)]
    for text, colour in entries:
        w = cv2.getTextSize(text, FONT, 0.4, 1)[0][0] + (0 if colour is None else 22)
        if x > x0 and x + w > width - 2:
            x, y = x0, y + 16
        if isinstance(colour, tuple):
            cv2.line(img, (x, y - 4), (x + 16, y - 4), colour, 2, cv2.LINE_AA)
        elif colour is not None:
            cv2.circle(img, (x + 8, y - 4), 4, (0, int(255 * colour), int(255 * (1 - colour))), -1)
        _label(img, text, (x + (0 if colour is None else 20), y), scale=0.4)
        x += w + 12
    if caption:
        _label(img, caption, (x0, y + 16), (170, 170, 170), scale=0.4)


def write_video(recording, estimates: Mapping[str, EstimateSequence], path: str | os.PathLike,
                progress: bool = False, side_view: bool = True) -> Path:
    """Write the review video of `recording` with `estimates` (name -> EstimateSequence on its IMU
    clock; may be empty) to `path` (.mp4, 'mp4v', at the camera's fps, one frame per exposure):
    left the re-rendered camera view with the detector's keypoints (confidence-coloured), the true
    skeleton and each estimate's skeleton projected through the camera's lens, the time and the
    phase; right (side_view) the skeletons seen from the side with the legend. Frame size: the
    camera's (twice its width with the side view), rounded up to even pixels for the encoder.
    Written atomically; a tqdm bar with `progress`."""
    path = check_output_path(path, ".mp4", "video")
    estimates = _check_estimates(recording, estimates, path)
    names = list(estimates)
    with CameraView(recording) as view:
        camera, steps = view.camera, view.steps
        W, H = camera.width, camera.height
        side_w = W if side_view else 0
        size = (W + side_w + (W + side_w) % 2, H + H % 2)  # the mp4v encoder needs even sizes
        truth_cam = (np.asarray(recording["gt_joint_pos_m"], float)[steps] - np.asarray(camera.position_m)) \
            @ camera.rotation_cam_to_world  # (F, 24, 3)
        est_cam = [np.asarray(e.joint_pos_cam_m, float)[steps] for e in estimates.values()]
        truth_px = _project(camera, truth_cam)
        est_px = [_project(camera, e) for e in est_cam]
        side = _SideView((side_w, H), truth_cam, est_cam, camera) if side_view else None
        if side is not None:
            truth_side = side.to_px(truth_cam)
            est_side = [side.to_px(e) for e in est_cam]
        keypoints = np.asarray(recording["cam_keypoints_px"], float)
        confidence = np.asarray(recording["cam_confidence"], float)
        valid = np.asarray(recording["cam_frame_valid"], bool)
        phase = np.asarray(recording["cam_phase"], int)
        F = len(view)
        with atomic_path(path) as tmp:
            writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*FOURCC), float(camera.fps), size)
            try:
                if not writer.isOpened():
                    raise ConfigError(f"{path}: OpenCV cannot open an MP4 ({FOURCC}) writer here")
                frame = np.zeros((size[1], size[0], 3), np.uint8)
                from tqdm import tqdm

                for i in tqdm(range(F), disable=not progress, desc=path.name, unit="frame", dynamic_ncols=True):
                    cam = np.ascontiguousarray(view.render(i)[..., ::-1])  # RGB -> BGR
                    if not valid[i]:
                        cam = (cam * 0.3).astype(np.uint8)
                    else:
                        _draw_keypoints(cam, keypoints[i], confidence[i])
                    for k, (px, ok) in enumerate(est_px):
                        _draw_skeleton(cam, px[i], ok[i], ESTIMATE_BGR[k], 1)
                    _draw_skeleton(cam, truth_px[0][i], truth_px[1][i], TRUTH_BGR, 1)
                    status = PHASES[phase[i]].replace("_", " ") + ("" if valid[i] else "  (no frame)")
                    _label(cam, f"t = {view.cam_time_s[i]:6.2f} s   {status}", (6, 16))
                    if side is None:
                        _legend(cam, names, (6, 34))
                    frame[:H, :W] = cam
                    if side is not None:
                        img = side.background.copy()
                        for k, (px, ok) in enumerate(est_side):
                            _draw_skeleton(img, px[i], ok[i], ESTIMATE_BGR[k], 1)
                        _draw_skeleton(img, truth_side[0][i], truth_side[1][i], TRUTH_BGR, 1)
                        _legend(img, names, (6, 16), "side view: depth ->")
                        frame[:H, W:W + side_w] = img
                    writer.write(frame)
            finally:
                writer.release()
            _check_readback(tmp, path, F, size)
    return path


def _check_readback(tmp: Path, path: Path, frames: int, size: tuple[int, int]) -> None:
    """The encoded file opens with cv2.VideoCapture at the expected size and frame count."""
    cap = cv2.VideoCapture(str(tmp))
    try:
        got = (cap.isOpened(), int(cap.get(cv2.CAP_PROP_FRAME_COUNT)),
               (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))))
    finally:
        cap.release()
    if got != (True, frames, size):
        raise ConfigError(f"{path}: the encoded video does not read back as {frames} frames of {size[0]}x{size[1]} "
                          f"(opened {got[0]}, {got[1]} frames, {got[2][0]}x{got[2][1]})")
