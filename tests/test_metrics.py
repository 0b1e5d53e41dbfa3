"""scenarios.metrics: each metric against a case computed by hand, the phase mapping onto the IMU
clock, re-entry detection and recovery time, the camera-frame truth of a real session, and one
end-to-end score of the imu_segments baseline."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import estimator
from scenarios import metrics
from sim.body.skeleton import BodyShape, Skeleton
from sim.capture.session import SensorSetup, simulate
from sim.errors import ConfigError
from sim.frames import euler_matrix, matrix_to_quat, quat_conjugate, quat_rotate, quat_to_matrix
from sim.motions.procedural.library import make_clip
from sim.sensors.labels import PHASES
from sim.world.camera import PinholeCamera
from sim.world.scene import Scene

V, P, H, O, D = (PHASES.index(n) for n in ("visible", "partly_occluded", "hidden", "out_of_view", "dark"))


def _joints(T=5, seed=0):
    rng = np.random.default_rng(seed)
    return Skeleton().rest_joint_positions()[None] + rng.normal(0.0, 0.05, (T, 24, 3)) + np.array([0.3, -0.2, 3.0])


def test_translation_offset_gives_te_exactly_and_no_pose_error():
    truth = _joints()
    est = truth + np.array([0.03, 0.04, 0.0])  # 5 cm
    assert np.allclose(metrics.te_cm(est[:, 0], truth[:, 0]), 5.0, atol=1e-12)
    assert np.allclose(metrics.mpjpe_mm(est, truth), 0.0, atol=1e-9)
    assert np.allclose(metrics.pa_mpjpe_mm(est, truth), 0.0, atol=1e-9)


def test_mpjpe_of_one_displaced_joint_is_its_share():
    truth = _joints()
    est = truth.copy()
    est[:, 7] += np.array([0.0, 0.024, 0.0])  # 24 mm on one of 24 joints -> 1 mm
    assert np.allclose(metrics.mpjpe_mm(est, truth), 1.0, atol=1e-9)
    est_root = truth.copy()
    est_root[:, 0] += 0.024  # the root moved alone: every other joint is 24 mm off after root alignment
    assert np.allclose(metrics.mpjpe_mm(est_root, truth), 23 / 24 * 24 * np.sqrt(3), atol=1e-9)


def test_similarity_of_the_truth_has_zero_pa_mpjpe_but_not_zero_mpjpe():
    truth = _joints(T=4, seed=1)
    R = euler_matrix("zyx", np.array([[0.7, -0.3, 0.2], [2.5, 0.1, -1.0], [0.0, 0.0, 0.0], [-1.2, 0.9, 0.4]]))
    scale = np.array([1.3, 0.8, 1.0, 1.1])
    est = scale[:, None, None] * np.einsum("tij,tnj->tni", R, truth) + np.array([0.5, 1.0, -2.0])
    assert np.all(metrics.pa_mpjpe_mm(est, truth) < 1e-9)
    mp = metrics.mpjpe_mm(est, truth)
    assert np.all(mp[[0, 1, 3]] > 10.0) and mp[2] < 1e-9  # frame 2 is a translation only
    # a mirror image is not a rotation: the alignment may not undo it
    mirrored = truth * np.array([1.0, -1.0, 1.0])
    assert np.all(metrics.pa_mpjpe_mm(mirrored, truth) > 40.0)  # measured 80-107 mm


def test_similarity_alignment_matches_the_least_squares_optimum():
    """The closed form beats any nearby perturbation of its own scale, rotation and translation."""
    rng = np.random.default_rng(3)
    truth = _joints(T=1, seed=2)
    est = truth + rng.normal(0.0, 0.03, truth.shape)
    best = ((metrics.similarity_align(est, truth) - truth) ** 2).sum()
    for _ in range(20):
        a = metrics.similarity_align(est, truth)
        dR = euler_matrix("zyx", rng.normal(0.0, 0.01, (1, 3)))[0]
        b = (1 + rng.normal(0.0, 0.01)) * (a - a.mean(axis=1, keepdims=True)) @ dR.T + a.mean(axis=1, keepdims=True) \
            + rng.normal(0.0, 0.002, 3)
        assert ((b - truth) ** 2).sum() >= best


def test_jitter_of_constant_velocity_is_zero_and_of_a_cubic_its_third_derivative():
    dt = 1 / 60
    t = np.arange(30) * dt
    lin = np.broadcast_to((np.array([1.0, -2.0, 0.5]) * t[:, None])[:, None], (30, 24, 3))
    j = metrics.jitter_mps3(lin, dt)
    assert np.isnan(j[[0, 1, -1]]).all() and np.allclose(j[2:-1], 0.0, atol=1e-6)
    a = np.array([2.0, 0.0, -1.0])  # p = a t^3: third derivative 6a, |6a| = 6 sqrt(5)
    cubic = np.broadcast_to((a * t[:, None] ** 3)[:, None], (30, 24, 3))
    assert np.allclose(metrics.jitter_mps3(cubic, dt)[2:-1], 6 * np.sqrt(5), rtol=1e-6)


def test_phase_of_each_imu_frame_is_that_of_the_latest_exposure():
    imu_t = np.arange(13) / 60.0
    cam_t = 0.05 + np.arange(5) / 30.0  # the camera starts 50 ms late; delivery latency plays no part
    phase = np.array([V, P, O, H, D])
    got = metrics.imu_phases(imu_t, cam_t, phase)
    # IMU 0,1,2 (0, 16.7, 33.3 ms) precede the first exposure; IMU 3 (50 ms) lands on it exactly
    assert got.tolist() == [-1, -1, -1, V, V, P, P, O, O, H, H, D, D]
    masks = metrics.phase_masks(imu_t, got)
    assert masks["overall"].sum() == 13 and sum(masks[p].sum() for p in PHASES) == 10
    assert not masks["reentry"][:9].any() and masks["reentry"][9:].all()  # out_of_view -> hidden at IMU 9


def test_reentry_and_recovery_time_on_a_synthetic_te_curve():
    t = np.arange(600) / 60.0  # 10 s
    phase = np.full(600, V)
    phase[60:120] = O  # out 1-2 s, back at 2 s
    phase[300:360] = O  # out 5-6 s, back at 6 s
    starts = metrics.reentries(phase)
    assert starts.tolist() == [120, 360]
    te = np.full(600, 50.0)
    te[168:186] = 10.0  # 0.8 s after the first re-entry: under for 0.3 s only
    te[210:300] = 10.0  # 1.5 s after: under for 1.5 s -> recovered at 1.5 s
    te[570:] = 10.0  # under for 0.5 s to the end, less one frame: not held
    rec = metrics.recovery_times_s(t, te, starts)
    assert rec[0] == pytest.approx(1.5) and rec[1] is None
    assert metrics.recovery_times_s(t, te, starts, threshold_cm=60.0) == [0.0, 0.0]
    assert metrics.recovery_times_s(t, te, starts, hold_s=0.25)[0] == pytest.approx(0.8)
    masks = metrics.phase_masks(t, phase)
    assert masks["reentry"].sum() == 240 and masks["reentry"][120:240].all() and not masks["reentry"][240:360].any()


@pytest.fixture(scope="module")
def recording():
    """4 s of walking into the view of a narrow camera (out of view for the first half, then in), ideal sensors,
    a tall subject (not the mean shape)."""
    walk = make_clip("walk", seed=4, duration_s=4.0, speed_mps=1.2, shape=BodyShape(height_m=1.84, leg_ratio=1.05))
    camera = PinholeCamera(width=320, height=240, fov_deg=20, position_m=(1.6, 4.0, 1.0), look_at_m=(1.6, 0.0, 0.9),
                           fps=30.0, latency_s=0.05)
    return simulate(walk, SensorSetup(scene=Scene(cameras=(camera,)), imu="ideal", detector="ideal"), seed=5)


@pytest.fixture(scope="module")
def imu_segments(recording):
    return estimator.run_estimator(estimator.make("imu_segments"), recording)


def test_camera_truth_agrees_with_the_frames_helpers_and_the_projections(recording):
    truth = metrics.camera_truth(recording)
    gt = recording.ground_truth()
    R, c = gt.camera_rotation_cam_to_world, gt.camera_position_m
    q_cw = matrix_to_quat(R)
    by_quat = quat_rotate(quat_conjugate(q_cw), gt.gt_joint_pos_m - c)
    assert np.allclose(truth.joint_pos_cam_m, by_quat, atol=1e-12)
    q_cam = metrics.world_quat_to_camera(gt.gt_joint_global_quat, R)
    assert np.allclose(quat_to_matrix(q_cam), R.T @ quat_to_matrix(gt.gt_joint_global_quat), atol=1e-12)
    # OpenCV axes: the landmarks in the camera frame project through K onto the true pixels
    K = np.array(recording.meta["camera"]["K"])
    k = np.arange(len(gt.cam_phase))  # exposure k at k / 30 s is IMU frame 2k at 60 Hz
    lm = metrics.world_to_camera(gt.gt_landmark_pos_m[2 * k], R, c)
    seen = gt.cam_landmark_status != 2
    px = (lm @ K.T)[..., :2] / lm[..., 2:]
    assert seen.sum() > 100 and np.abs(px[seen] - gt.cam_true_px[seen]).max() < 1e-6
    # the phases: 30 fps camera, 60 Hz IMU, 50 ms latency (ignored: exposures count)
    assert np.array_equal(metrics.imu_phases(truth.time_s, truth.cam_time_s, truth.cam_phase), gt.cam_phase[np.arange(len(truth.time_s)) // 2])


def test_the_truth_as_an_estimate_scores_zero_and_bad_input_is_refused(recording, imu_segments, monkeypatch):
    gt = recording.ground_truth()
    truth = metrics.camera_truth(recording)
    R = gt.camera_rotation_cam_to_world
    local = np.array(gt.gt_joint_local_quat, float)
    local[:, 0] = metrics.world_quat_to_camera(gt.gt_root_quat, R)
    perfect = dataclasses.replace(imu_segments, name="truth", local_quat=local, root_pos_cam_m=truth.root_pos_cam_m,
                                  joint_pos_cam_m=truth.joint_pos_cam_m)
    e = metrics.frame_errors(perfect, truth).values
    assert np.abs(e["pve_mm"]).max() < 1e-4  # float32 surface points: measured 4e-5 mm
    assert np.abs(e["mpjpe_mm"]).max() < 1e-9 and np.abs(e["te_cm"]).max() < 1e-9
    assert np.allclose(e["foot_skate_cmps"], e["foot_skate_gt_cmps"], equal_nan=True, atol=1e-9)
    assert np.allclose(e["jitter_mps3"], e["jitter_gt_mps3"], equal_nan=True)
    mean = metrics.frame_errors(perfect, truth, shape="mean").values["pve_mm"]
    assert mean.mean() > 4.0  # the subject is not the mean shape (measured 8.5 mm)
    monkeypatch.setattr(metrics, "PVE_CHUNK_FRAMES", 7)  # chunks of frames: the same figures
    chunked = metrics.frame_errors(imu_segments, truth).values["pve_mm"]
    monkeypatch.undo()
    assert np.array_equal(chunked, metrics.frame_errors(imu_segments, truth).values["pve_mm"])
    with pytest.raises(ConfigError, match="steps whose times do not match"):
        metrics.frame_errors(dataclasses.replace(perfect, time_s=perfect.time_s[:-1]), truth)
    with pytest.raises(ConfigError, match="shape='tall'"):
        metrics.frame_errors(perfect, truth, shape="tall")
    with pytest.raises(ConfigError, match="recovery_threshold_cm"):
        metrics.score(perfect, recording, truth=truth, recovery_threshold_cm=float("nan"))


def test_imu_segments_end_to_end_scores_are_finite_per_phase(recording, imu_segments):
    s = metrics.score(imu_segments, recording)
    d = json.loads(s.to_json())  # allow_nan=False: raises on NaN
    assert set(d["frames"]) == {"visible", "partly_occluded", "out_of_view", "reentry", "overall"}
    assert d["frames"]["overall"] == 241 and len(s.reentry_s) == 1 and len(s.recovery_s) == 1
    for m in ("mpjpe_mm", "pa_mpjpe_mm", "pve_mm", "te_cm", "jitter_mps3", "foot_skate_cmps"):
        assert set(s.values[m]) == set(d["frames"]) and all(np.isfinite(v) for v in s.values[m].values())
    # measured: MPJPE ~71 mm, PA ~64, PVE ~79 overall; TE ~1.3 m (no translation from IMUs alone)
    assert 30 < s.values["mpjpe_mm"]["overall"] < 150
    assert s.values["pa_mpjpe_mm"]["overall"] < s.values["mpjpe_mm"]["overall"]
    assert s.values["te_cm"]["overall"] > 40
    table = s.table()
    assert "hidden" not in table and "reentry" in table and "nan" not in table.lower()
