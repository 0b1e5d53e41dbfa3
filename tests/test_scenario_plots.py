"""scenarios.plots and scenarios.video on a real 2 s session (a walk behind a sliding panel, under a
light fault) with the imu_segments estimate: the error plot's size and content, the review video's
frames read back, the overlay drawn where the truth projects, the re-rendered view equal to the
session's own render, and bad paths refused."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

import estimator
from estimator.run import run_estimator
from scenarios import metrics
from scenarios.plots import PLOT_DPI, PANEL_HEIGHT_IN, LEGEND_HEIGHT_IN, PLOT_WIDTH_IN, phase_runs, plot_errors
from scenarios.video import CameraView, TRUTH_BGR, exposure_steps, write_video
from sim.capture.session import simulate_spec
from sim.capture.spec import SessionSpec
from sim.errors import ConfigError
from sim.sensors.visibility import brightness

W, H, FPS = 192, 144, 15  # a small camera at a rate that divides the IMU's 60 Hz: 31 exposures in 2 s


@pytest.fixture(scope="module")
def session():
    """Rendered visibility, so the recording's brightness is measured on the session's own render."""
    spec = SessionSpec.from_dict({
        "version": 1, "motion": {"procedural": "walk 2 s", "seed": 3, "fps": 60},
        "scene": {"name": "door", "occluders": [
            {"type": "moving_panel", "size_m": [0.8, 0.05, 2.0], "start_m": [-2.0, 1.5, 1.0], "end_m": [2.0, 1.5, 1.0],
             "t_start_s": 0.2, "t_end_s": 1.8, "name": "door"}],
            "cameras": [{"name": "side", "width": W, "height": H, "fov_deg": 60, "position_m": [0.0, 4.0, 1.2],
                         "look_at_m": [0.0, 0.0, 0.9], "fps": FPS, "latency_s": 0.05}]},
        "faults": [{"kind": "light", "start_s": 1.2, "duration_s": 0.6, "params": {"level": 0.2, "fade_s": 0.2}}],
        "visibility": "render", "seed": 1})
    rec = simulate_spec(spec)
    est = run_estimator(estimator.make("imu_segments"), rec)
    return rec, est


def test_error_plot_has_its_size_and_draws_phases_and_lines(session, tmp_path):
    rec, est = session
    truth = metrics.camera_truth(rec)
    fe = metrics.frame_errors(est, truth)
    phase = metrics.imu_phases(truth.time_s, truth.cam_time_s, truth.cam_phase)
    assert len(np.unique(phase)) >= 3  # the panel hides the walker, the light fault darkens: several phases
    out = plot_errors(truth.time_s, phase, {"imu_segments": fe}, tmp_path / "plots" / "errors.png", title="door")
    img = cv2.imread(str(out))
    assert img.shape == (round((2 * PANEL_HEIGHT_IN + LEGEND_HEIGHT_IN) * PLOT_DPI), round(PLOT_WIDTH_IN * PLOT_DPI), 3)
    # not blank: the estimator's line (matplotlib's C0 blue, BGR ~(180, 119, 31)) and the dark phase's shading
    blue = (np.abs(img.astype(int) - (180, 119, 31)).sum(axis=2) < 40).sum()
    assert blue > 1000  # measured 2651 (0 without the estimator)
    assert img.std() > 20 and not list(tmp_path.glob("plots/.*"))  # no temporary left behind
    # runs of the phase array: contiguous, covering every frame, neighbours differ
    s, e, c = phase_runs(phase)
    assert s[0] == 0 and e[-1] == len(phase) and np.array_equal(s[1:], e[:-1]) and np.all(c[1:] != c[:-1])
    assert np.array_equal(np.repeat(c, e - s), phase)


def test_video_reads_back_with_the_overlay_where_the_truth_projects(session, tmp_path):
    rec, est = session
    out = write_video(rec, {"imu_segments": est}, tmp_path / "video.mp4")
    cap = cv2.VideoCapture(str(out))
    fps = cap.get(cv2.CAP_PROP_FPS)
    frames = []
    while True:
        ok, frame = cap.read()
        if not ok:
            break
        frames.append(frame)
    cap.release()
    F = len(rec["cam_time_s"])
    assert fps == pytest.approx(FPS)
    assert len(frames) == F == 31 and frames[0].shape == (H, 2 * W, 3)
    steps = exposure_steps(rec["time_s"], rec["cam_time_s"])
    assert np.array_equal(steps, 4 * np.arange(F))  # 15 fps on a 60 Hz clock: exposure k is IMU step 4k
    with CameraView(rec) as view:
        camera = view.camera
        pelvis_px, depth = camera.project(np.asarray(rec["gt_joint_pos_m"])[steps, 0])
        inside = np.flatnonzero(camera.in_image(pelvis_px, depth, margin_px=4))
        assert len(inside) > F // 2
        for i in inside[[0, len(inside) // 2, -1]]:
            raw = view.render(i)[..., ::-1].astype(int)  # BGR, no overlay
            drawn = frames[i][:, :W].astype(int)
            u, v = np.rint(pelvis_px[i]).astype(int)
            at_pelvis = np.abs(drawn[v - 1:v + 2, u - 1:u + 2] - raw[v - 1:v + 2, u - 1:u + 2]).mean()
            typical = np.median(np.abs(drawn - raw))  # compression noise where nothing is drawn
            assert at_pelvis > 100 and typical < 4, (i, at_pelvis, typical)  # measured ~200 and 1-2
            # the mark there is the truth's (white, measured ~6 away), not the render beneath (~200 away)
            assert np.abs(drawn[v - 1:v + 2, u - 1:u + 2] - TRUTH_BGR).mean() < 15
            assert np.abs(raw[v - 1:v + 2, u - 1:u + 2] - TRUTH_BGR).mean() > 100
        # The view is rendered again exactly as the session rendered it (panel, light fault, pose):
        # its brightness over the landmarks' box equals the recording's, measured on that render.
        again = []
        for i in range(0, F, 5):
            seen = rec["cam_landmark_status"][i] != 2
            again.append(brightness(view.render(i), rec["cam_true_px"][i][seen] if seen.any() else None))
    assert np.allclose(again, rec["cam_brightness"][::5], atol=1e-9)
    assert np.ptp(again) > 0.05  # the light fault shows


def test_bad_paths_and_inputs_are_refused_before_anything_is_written(session, tmp_path):
    rec, est = session
    truth = metrics.camera_truth(rec)
    fe = metrics.frame_errors(est, truth)
    phase = metrics.imu_phases(truth.time_s, truth.cam_time_s, truth.cam_phase)
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(ConfigError, match=r"errors\.jpg: the error plot is written as \.png"):
        plot_errors(truth.time_s, phase, {"e": fe}, tmp_path / "errors.jpg")
    with pytest.raises(ConfigError, match="a_file/errors.png: cannot make the folder"):
        plot_errors(truth.time_s, phase, {"e": fe}, blocker / "errors.png")
    (tmp_path / "folder.png").mkdir()
    with pytest.raises(ConfigError, match="folder.png: is a folder"):
        plot_errors(truth.time_s, phase, {"e": fe}, tmp_path / "folder.png")
    with pytest.raises(ConfigError, match="metric 'mpjpe' is unknown"):
        plot_errors(truth.time_s, phase, {"e": fe}, tmp_path / "e.png", metrics=("mpjpe",))
    with pytest.raises(ConfigError, match="phase must be"):
        plot_errors(truth.time_s, phase[:-1], {"e": fe}, tmp_path / "e.png")
    with pytest.raises(ConfigError, match=r"video\.avi: the video is written as \.mp4"):
        write_video(rec, {"e": est}, tmp_path / "video.avi")
    with pytest.raises(ConfigError, match="a_file/sub/video.mp4: cannot make the folder for the video: .*a_file is a"):
        write_video(rec, {"e": est}, blocker / "sub" / "video.mp4")
    short = est.__class__(**{**est.__dict__, "time_s": est.time_s[:-1]})
    with pytest.raises(ConfigError, match=r"estimates\['short'\] has 120 steps"):
        write_video(rec, {"short": short}, tmp_path / "video.mp4")
    no_spec = rec.__class__(rec.streams, {k: v for k, v in rec.meta.items() if k != "spec"})
    with pytest.raises(ConfigError, match=r"meta\['spec'\] is missing"):
        write_video(no_spec, {}, tmp_path / "video.mp4")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "folder.png"]  # nothing written
