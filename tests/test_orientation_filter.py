"""The orientation filter against the true sensor orientation from the replay, the heading reset,
and the gyro Allan deviation against the profile's datasheet figures (longer versions of all three:
scripts/validate_imu.py)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sim.body.anatomy import ROOT_IMU_INDEX
from sim.errors import ConfigError
from sim.frames import heading_of, quat_rotate
from sim.sensors.imu_errors import (HUBER_K, PROFILES, RESET_FORWARD_AXIS_SENSOR, _filter_kernel, _rotvec_matrix_into,
                            allan_deviation, allan_figures, heading_error_deg, orientation_error_deg,
                            static_gyro_error_radps)
from sim.motions.procedural.library import make_clip, sequence
from sim.capture.replay import replay
from sim.validation import held_pose, imu_errors_on, reported_truth

FPS = 60.0


def _errors(rec, **kw):
    return imu_errors_on(rec, FPS, **kw)


_truth = reported_truth  # the strapped sensor's true orientation in the IMU global frame


@pytest.fixture(scope="module")
def dynamic_recordings():
    return {"walk": replay(make_clip("walk", seed=0, fps=FPS, duration_s=10.0)),
            "jog": replay(make_clip("jog", seed=0, fps=FPS, duration_s=10.0)),
            "jumps": replay(sequence("jump, jump_forward", seed=0, fps=FPS))}


# Worst sensor's RMS error (deg) with `xsens`, IMU error seeds 0-3, on these 10 s clips (the 60 s
# walk, 20 s jog and jump sequence: scripts/validate_imu.py): measured 0.83 walk, 1.19 jog, 0.63 jumps.
# Before the world-frame averaged tilt measurement: 60 s walk 3.51, 20 s jog 2.31.
WORST_SENSOR_MEASURED_DEG = {"walk": 0.83, "jog": 1.19, "jumps": 0.63}


@pytest.mark.parametrize("clip", ["walk", "jog", "jumps"])
def test_filter_holds_the_published_dynamic_accuracy(dynamic_recordings, clip):
    rec = dynamic_recordings[clip]
    worst = []
    for seed in range(4):
        out = _errors(rec, imu="xsens", seed=seed)
        total, _, _ = orientation_error_deg(out.orientation, _truth(rec, out))
        valid = out.valid  # a dropped sample repeats the last orientation: transmission, not filter
        worst.append(max(np.sqrt(np.mean(np.square(total[valid[:, s], s]))) for s in range(total.shape[1])))
    # xsens: at most 2 deg RMS dynamic per sensor (Xsens MTi/MTx manual, FACTS.md section 5), and
    # within about 2x of what was measured
    assert max(worst) < min(2.0, 2 * WORST_SENSOR_MEASURED_DEG[clip]), worst
    # ideal sensors: the limb's own acceleration must not pull the estimate (it did by 7 deg RMS);
    # measured 0.0001-0.0005 deg RMS (0.003-0.019 with the xsens filter tuning at rest)
    ideal = _errors(rec, imu="ideal", seed=1)
    total, _, _ = orientation_error_deg(ideal.orientation, _truth(rec, ideal))
    assert np.sqrt(np.mean(np.square(total))) < 0.001


def test_error_metrics_split_a_known_rotation_into_tilt_and_heading():
    # an error of 3 deg about world up after 4 deg about world x: heading 3, tilt 4, total from scipy
    true = Rotation.random(50, random_state=3)
    err = Rotation.from_rotvec([0, 0, 3.0], degrees=True) * Rotation.from_rotvec([4.0, 0, 0], degrees=True)
    est = err * true
    q_est, q_true = est.as_quat(scalar_first=True), true.as_quat(scalar_first=True)
    total, tilt, heading = orientation_error_deg(q_est, q_true)
    np.testing.assert_allclose(tilt, 4.0, atol=1e-9)
    np.testing.assert_allclose(heading, 3.0, atol=1e-9)
    np.testing.assert_allclose(total, err.magnitude() * 180 / np.pi, atol=1e-9)
    np.testing.assert_allclose(heading_error_deg(q_est, q_true), 3.0, atol=1e-9)


def test_static_tilt_and_heading_within_the_published_figures():
    first = make_clip("idle", seed=0, fps=FPS, duration_s=1.0)
    rec = replay(held_pose(first, 20.0))
    for seed in (0, 1):
        out = _errors(rec, imu="xsens", seed=seed)
        _, tilt, heading = orientation_error_deg(out.orientation, _truth(rec, out))
        # Xsens: 0.5 deg roll/pitch and 1 deg heading static (FACTS.md section 5); measured 0.14 / 0.17 RMS
        assert np.sqrt(np.mean(tilt**2)) < 0.5 and np.sqrt(np.mean(heading**2)) < 1.0, (seed, tilt.max(), heading.max())


def test_heading_reset_aligns_the_global_frame_with_the_subjects_facing(dynamic_recordings):
    rec = dynamic_recordings["walk"]
    facing = heading_of(rec["gt_root_quat"][0])
    offsets = []
    for seed in range(5):
        out = _errors(rec, imu="xsens", seed=seed)
        offsets.append(np.angle(np.exp(1j * (heading_of(out.global_to_world) - facing))))
        # the pelvis sensor's reported heading of the subject's front is zero after the reset
        fwd = quat_rotate(out.orientation[0, ROOT_IMU_INDEX], RESET_FORWARD_AXIS_SENSOR)
        assert abs(np.arctan2(fwd[1], fwd[0])) < 1e-9
    # spread from strap misalignment only (5 deg per axis); was 89 deg with the spine axis
    assert np.degrees(np.abs(offsets)).max() < 15.0, np.degrees(offsets)


def test_gyro_allan_deviation_reproduces_the_datasheet_figures():
    # xsens: minimum near tau = 2,000 s and the rate random walk visible beyond 1e5 s: 400 h at 1 Hz
    p = PROFILES["xsens"]
    rate_dph = np.degrees(static_gyro_error_radps(p, 1.0, 400 * 3600.0, n_sensors=1, seed=2))[:, 0] * 3600
    taus = np.unique(np.round(np.logspace(0, np.log10(400 * 3600 / 10), 30)))
    fig = allan_figures(taus, allan_deviation(rate_dph, 1.0, taus).mean(axis=1))
    assert fig["arw"] / 3600 == pytest.approx(p.gyro_noise_dps_rthz, rel=0.05)  # at tau = 1 s
    assert fig["bias_instability"] == pytest.approx(p.gyro_bias_instability_dph, rel=0.15)  # min ADEV / 0.664
    assert fig["rrw"] / 3600 == pytest.approx(p.gyro_bias_walk_dps_rts, rel=0.35)  # K sqrt(tau / 3)
    assert 500 < fig["tau_at_min_s"] < 2e4


def test_inconsistent_allan_figures_and_bad_settle_are_rejected(dynamic_recordings):
    with pytest.raises(ConfigError, match="gyro_bias_instability_dph"):
        PROFILES["xsens"].with_(gyro_bias_instability_dph=1.0)  # the white noise alone is above 0.664 B
    with pytest.raises(ConfigError, match="settle_s"):
        _errors(dynamic_recordings["jumps"], imu="xsens", settle_s=-1.0)


def test_session_records_each_sensors_drawn_time_offset():
    from sim.capture.session import SensorSetup, simulate

    late = PROFILES["ideal"].with_(name="late", time_offset_s=0.05)
    rec = simulate(make_clip("walk", seed=0, duration_s=3.0, fps=FPS), SensorSetup(imu=late), seed=3)
    offsets = np.array(rec.meta["imu_time_offset_s"])
    assert offsets.shape == (6,) and np.abs(offsets).max() * FPS > 2
    ideal, gyro = rec["imu_gyro_ideal_radps"], rec["imu_gyro_radps"]
    lags = np.arange(-12, 13)
    for s in np.flatnonzero(np.abs(offsets) * FPS > 1.5):  # the stream lags the truth by the recorded offset
        y = gyro[:, s]
        score = [np.sum(np.roll(ideal[:, s], k, axis=0)[15:-15] * y[15:-15]) for k in lags]
        assert lags[int(np.argmax(score))] == pytest.approx(offsets[s] * FPS, abs=1.0), (s, offsets[s])


def _scipy_filter_steps(rate_dt, accel_in, mag, f_world0, q0, P0, q_angle, q_bias, r_up, r_heading, keep, dt, north):
    """The filter's steps written the plain way (scipy rotations composed as quaternions, a linear
    solve for the gain, the Joseph form as a product): the reference for the compiled kernel."""
    T, S, _ = accel_in.shape
    att, bias, P, f_world = Rotation.from_quat(q0, scalar_first=True), np.zeros((S, 3)), P0.copy(), f_world0.copy()
    out = [att.as_matrix()]
    for k in range(1, T):
        turn = Rotation.from_rotvec(rate_dt[k] - dt * bias)
        att = att * turn
        F = np.zeros((S, 6, 6))
        F[:, :3, :3], F[:, :3, 3:], F[:, 3:, 3:] = turn.as_matrix().transpose(0, 2, 1), -dt * np.eye(3), np.eye(3)
        P = F @ P @ F.transpose(0, 2, 1) + np.diag([1.0, 1, 1, 0, 0, 0]) * q_angle[k][:, None, None] + np.diag([0.0, 0, 0, 1, 1, 1]) * q_bias
        f_world = keep * f_world + att.apply(accel_in[k])
        up_meas = att.apply(f_world / np.linalg.norm(f_world, axis=1, keepdims=True), inverse=True)
        up_pred = att.apply([0.0, 0.0, 1.0], inverse=True)
        H = np.zeros((S, 3, 6))
        H[:, :, :3] = np.cross(up_pred[:, None, :], np.eye(3)[None]).transpose(0, 2, 1)  # [up_pred]x
        innov, innov_cov = up_meas - up_pred, H @ P @ H.transpose(0, 2, 1)
        spread = np.sqrt(0.5 * np.trace(innov_cov, axis1=1, axis2=2) + r_up[k])
        r_eff = r_up[k] * np.maximum(1.0, np.linalg.norm(innov, axis=1) / (HUBER_K * spread))
        gain = P @ H.transpose(0, 2, 1) @ np.linalg.inv(innov_cov + r_eff[:, None, None] * np.eye(3))
        dx = (gain @ innov[:, :, None])[..., 0]
        P = (np.eye(6) - gain @ H) @ P
        if mag is not None:
            m_world = att.apply(mag[k])
            h = np.concatenate([up_pred, np.zeros((S, 3))], axis=1)
            innov_h = np.angle(np.exp(1j * (north - np.arctan2(m_world[:, 1], m_world[:, 0])))) - np.sum(h * dx, axis=1)
            gain_h = (P @ h[:, :, None])[..., 0] / (np.sum(h * (P @ h[:, :, None])[..., 0], axis=1) + r_heading)[:, None]
            gain_h[:, :3] = up_pred * np.sum(gain_h[:, :3] * up_pred, axis=1, keepdims=True)
            A = np.eye(6) - gain_h[:, :, None] * h[:, None, :]
            P = A @ P @ A.transpose(0, 2, 1) + r_heading * gain_h[:, :, None] * gain_h[:, None, :]
            dx = dx + gain_h * innov_h[:, None]
        att, bias = att * Rotation.from_rotvec(dx[:, :3]), bias + dx[:, 3:]
        P = 0.5 * (P + P.transpose(0, 2, 1))
        out.append(att.as_matrix())
    return np.array(out)


@pytest.mark.parametrize("with_mag", [True, False])
def test_compiled_filter_steps_match_the_plain_scipy_steps(with_mag):
    # random sensors turning at up to a few rad/s, with accelerations that set the Huber weight
    # off and on, and a magnetometer that disagrees with the start heading
    rng = np.random.default_rng(4)
    T, S, dt = 240, 3, 1 / 60
    q0 = Rotation.random(S, random_state=5).as_quat(scalar_first=True)
    truth = Rotation.from_quat(np.repeat(q0, T, axis=0), scalar_first=True)
    accel = truth.apply([0.0, 0.0, 9.81], inverse=True).reshape(S, T, 3).transpose(1, 0, 2) + rng.normal(0, 3.0, (T, S, 3))
    mag = rng.normal(0, 5.0, (T, S, 3)) + np.array([20.3, 5.0, -43.6])
    keep = np.exp(-dt / 3.0)
    P0 = np.zeros((S, 6, 6))
    P0[:, :3, :3], P0[:, 3:, 3:] = 1e-3 * np.eye(3), 1e-6 * np.eye(3)
    inputs = dict(rate_dt=rng.normal(0, 2.0, (T, S, 3)) * dt, accel_in=(1 - keep) * accel,
                  f_world0=Rotation.from_quat(q0, scalar_first=True).apply(accel[0]), P0=P0,
                  q_angle=rng.uniform(1e-8, 1e-6, (T, S)), q_bias=1e-11, r_up=rng.uniform(1e-5, 1e-3, (T, S)),
                  r_heading=0.015, keep=keep, dt=dt, north=0.3)
    compiled = np.empty((T, S, 3, 3))
    _filter_kernel(inputs["rate_dt"], inputs["accel_in"], mag if with_mag else np.zeros((1, S, 3)), with_mag,
                   inputs["f_world0"], Rotation.from_quat(q0, scalar_first=True).as_matrix(), P0, inputs["q_angle"],
                   inputs["q_bias"], inputs["r_up"], inputs["r_heading"], keep, dt, inputs["north"], compiled)
    plain = _scipy_filter_steps(mag=mag if with_mag else None, q0=q0, **inputs)
    assert np.abs(plain - np.eye(3)).max() > 0.5  # the sensors did turn
    np.testing.assert_allclose(compiled, plain, atol=1e-12)  # measured 5e-15
    # the kernel's rotation-vector conversion, down to tiny and zero vectors
    vectors = np.concatenate([rng.normal(0, 1.5, (20, 3)), rng.normal(0, 1e-7, (5, 3)), np.zeros((1, 3))])
    for v in vectors:
        matrix = np.empty((3, 3))
        _rotvec_matrix_into(v[0], v[1], v[2], matrix)
        np.testing.assert_allclose(matrix, Rotation.from_rotvec(v).as_matrix(), atol=1e-15)
