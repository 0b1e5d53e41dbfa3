"""IMU error models: what a real strapped sensor reports instead of the ideal readings.

Applied to the ideal sensor-frame readings of a Recording: white noise at the configured noise
densities, turn-on bias, bias instability (first-order Gauss-Markov) and bias random walk, scale
factor and cross-axis errors, saturation, sensor-to-segment misalignment, time offset, and dropped
samples. The estimator-facing values are then derived from the erroneous readings the way sensor
firmware does it: an orientation filter (mode `filter`) or a fast drift model (mode `parametric`),
and free acceleration = R_estimated * f_measured + g.

The orientation filter is a complementary filter of the Mahony type (gyro integration corrected
towards gravity from the accelerometer and towards magnetic north from the magnetometer), run on all
six sensors at once in numpy. The `ahrs` package implements the same filters, but one sample of one
sensor at a time in Python (about 200 us a step here) and in NED conventions; the testbed needs all
sensors at ten times real time or faster, with magnetic disturbances that the filter must see.

Figures behind the `xsens` profile: FACTS.md section 5 (MTi/MTx class: gyro 0.05 deg/s/sqrt(Hz),
accelerometer 0.004 m/s^2/sqrt(Hz), gyro bias instability 10 deg/h, heading ~1 deg per minute on
gyros alone, misalignment 5-15 deg before calibration).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial.transform import Rotation

from sim.errors import ConfigError
from sim.frames import (GRAVITY_VECTOR_MPS2, MAGNETIC_FIELD_UT, cross3, quat, quat_conjugate, quat_multiply,
                        quat_rotate, yaw_quat)

DEG = np.pi / 180.0


@dataclass(frozen=True)
class MagneticZone:
    """A local distortion of the Earth's field near ferromagnetic structure: inside `radius_m` of
    `center_m` (fading out over the same distance again) a horizontal field of `strength_ut`
    pointing at `direction_deg` (from +X) is added."""

    center_m: tuple[float, float, float]
    radius_m: float = 1.0
    strength_ut: float = 12.0
    direction_deg: float = 90.0

    def field_ut(self, positions_m: np.ndarray) -> np.ndarray:
        d = np.linalg.norm(np.asarray(positions_m) - np.asarray(self.center_m), axis=-1)
        weight = np.clip(2.0 - d / self.radius_m, 0.0, 1.0)
        weight = weight * weight * (3 - 2 * weight)  # smooth fade
        a = self.direction_deg * DEG
        return weight[..., None] * self.strength_ut * np.array([np.cos(a), np.sin(a), 0.0])


@dataclass(frozen=True)
class ImuProfile:
    """Error figures of one sensor model. Densities are per sqrt(Hz); biases are 1-sigma."""

    name: str
    gyro_noise_dps_rthz: float = 0.0
    accel_noise_mps2_rthz: float = 0.0
    mag_noise_ut_rthz: float = 0.0
    gyro_bias_dps: float = 0.0  # turn-on bias
    gyro_bias_instability_dph: float = 0.0  # Gauss-Markov sigma, deg/h
    gyro_bias_tau_s: float = 100.0
    gyro_bias_walk_dps_rts: float = 0.0  # rate random walk, deg/s/sqrt(s)
    accel_bias_mps2: float = 0.0
    accel_bias_walk_mps2_rts: float = 0.0
    scale_factor: float = 0.0  # 1-sigma relative error per axis
    cross_axis: float = 0.0  # 1-sigma of the off-diagonal terms
    gyro_range_dps: float = 2000.0
    accel_range_mps2: float = 160.0
    misalignment_deg: float = 0.0  # 1-sigma per axis, fixed per sensor per subject
    time_offset_s: float = 0.0  # 1-sigma, fixed per sensor
    drop_probability: float = 0.0
    # orientation output
    filter_gain_gravity: float = 0.5  # 1/s, correction towards the accelerometer's gravity
    filter_gain_heading: float = 0.2  # 1/s, correction towards the magnetometer's north
    heading_walk_deg_rts: float = 0.0  # parametric mode
    tilt_noise_deg: float = 0.0  # parametric mode
    calibration_error_deg: float = 0.0  # IMU global frame vs camera frame, 1-sigma per axis

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if name == "name":
                continue
            if not np.isfinite(value) or value < 0:
                raise ConfigError(f"IMU profile '{self.name}': {name}={value} must be a non-negative number")
        if self.drop_probability >= 1:
            raise ConfigError(f"IMU profile '{self.name}': drop_probability must be below 1")

    def with_(self, **changes) -> "ImuProfile":
        return replace(self, **changes)


PROFILES: dict[str, ImuProfile] = {
    "ideal": ImuProfile("ideal"),
    "xsens": ImuProfile(
        "xsens", gyro_noise_dps_rthz=0.05, accel_noise_mps2_rthz=0.004, mag_noise_ut_rthz=0.05,
        gyro_bias_dps=0.02, gyro_bias_instability_dph=10.0, gyro_bias_tau_s=100.0,
        gyro_bias_walk_dps_rts=0.0005, accel_bias_mps2=0.01, accel_bias_walk_mps2_rts=0.0003,
        scale_factor=0.002, cross_axis=0.001, gyro_range_dps=2000.0, accel_range_mps2=160.0,
        misalignment_deg=5.0, time_offset_s=0.002, drop_probability=0.001,
        heading_walk_deg_rts=0.15, tilt_noise_deg=0.5, calibration_error_deg=1.0),
    "consumer": ImuProfile(
        "consumer", gyro_noise_dps_rthz=0.03, accel_noise_mps2_rthz=0.003,
        mag_noise_ut_rthz=0.3, gyro_bias_dps=0.3, gyro_bias_instability_dph=30.0, gyro_bias_tau_s=60.0,
        gyro_bias_walk_dps_rts=0.003, accel_bias_mps2=0.05, accel_bias_walk_mps2_rts=0.002,
        scale_factor=0.01, cross_axis=0.01, gyro_range_dps=2000.0, accel_range_mps2=16 * 9.81,
        misalignment_deg=10.0, time_offset_s=0.01, drop_probability=0.01,
        filter_gain_heading=0.1, heading_walk_deg_rts=0.5, tilt_noise_deg=2.0, calibration_error_deg=3.0),
}


def profile(name_or_profile: str | ImuProfile) -> ImuProfile:
    if isinstance(name_or_profile, ImuProfile):
        return name_or_profile
    if name_or_profile not in PROFILES:
        raise ConfigError(f"unknown IMU profile '{name_or_profile}'; known: {', '.join(PROFILES)}")
    return PROFILES[name_or_profile]


@dataclass
class ImuOutput:
    """Erroneous readings (sensor frame of the strapped, misaligned sensor) and what the sensor
    reports to an estimator (orientation sensor -> IMU global frame, free acceleration in it)."""

    accel_mps2: np.ndarray  # (T, S, 3)
    gyro_radps: np.ndarray
    mag_ut: np.ndarray
    orientation: np.ndarray  # (T, S, 4)
    free_accel_mps2: np.ndarray
    valid: np.ndarray  # (T, S) False where the sample was dropped
    gyro_bias_radps: np.ndarray  # (T, S, 3) the bias actually applied (ground truth for analysis)
    misalignment: np.ndarray  # (S, 4) sensor frame relative to the strap's nominal frame
    global_to_world: np.ndarray  # (4,) IMU global frame (after heading reset) -> world
    calibration_error: np.ndarray  # (4,) error of the IMU-global-to-camera calibration
    extra: dict = field(default_factory=dict)


def _gauss_markov(rng, n, shape, sigma, tau, dt):
    """First-order Gauss-Markov process with stationary sigma and correlation time tau."""
    out = np.zeros((n, *shape))
    if sigma == 0:
        return out
    phi = np.exp(-dt / tau)
    drive = sigma * np.sqrt(1 - phi**2)
    x = rng.normal(0, sigma, shape)
    w = rng.normal(0, 1, (n, *shape)) * drive
    for k in range(n):
        x = phi * x + w[k]
        out[k] = x
    return out


def _random_walk(rng, n, shape, density, dt):
    if density == 0:
        return np.zeros((n, *shape))
    return np.cumsum(rng.normal(0, density * np.sqrt(dt), (n, *shape)), axis=0)


def _error_matrices(rng, S, scale, cross):
    m = np.eye(3)[None] + rng.normal(0, cross, (S, 3, 3)) * (1 - np.eye(3))[None]
    return m * (1 + rng.normal(0, scale, (S, 3)))[:, :, None]


def _shift(x: np.ndarray, offsets_s: np.ndarray, fps: float) -> np.ndarray:
    """Each sensor's stream delayed by its time offset (linear interpolation, edges held)."""
    T = x.shape[0]
    t = np.arange(T)
    out = np.empty_like(x)
    for s, off in enumerate(offsets_s):
        src = np.clip(t - off * fps, 0, T - 1)
        i0 = np.floor(src).astype(int)
        i1 = np.minimum(i0 + 1, T - 1)
        a = (src - i0)[:, None]
        out[:, s] = x[i0, s] * (1 - a) + x[i1, s] * a
    return out


def complementary_filter(gyro: np.ndarray, accel: np.ndarray, mag: np.ndarray | None, fps: float,
                         q0: np.ndarray, k_gravity: float, k_heading: float,
                         valid: np.ndarray | None = None) -> np.ndarray:
    """Orientation (T, S, 4) sensor -> world from gyro (rad/s), accelerometer and magnetometer
    readings, all sensors at once. Gyro integration is corrected towards the measured gravity
    direction (gain k_gravity, 1/s) and, if `mag` is given, the heading towards the horizontal
    magnetic field (gain k_heading, 1/s). Dropped samples (valid False) hold the last estimate."""
    T, S, _ = gyro.shape
    dt = 1.0 / fps
    q = np.array(q0, float)
    out = np.empty((T, S, 4))
    out[0] = q
    up = np.array([0.0, 0.0, 1.0])
    for k in range(1, T):
        omega = gyro[k].copy()
        # gravity: the accelerometer's "up" (specific force) against the estimate's up, in the sensor frame
        f = accel[k]
        fn = np.linalg.norm(f, axis=1, keepdims=True)
        up_meas = f / np.maximum(fn, 1e-9)
        up_pred = quat_rotate(quat_conjugate(q), up)
        trust = np.exp(-np.abs(fn[:, 0] - 9.81) / 2.0)[:, None]  # trust gravity less when accelerating
        omega += k_gravity * trust * cross3(up_meas, up_pred)
        if mag is not None:
            m_world = quat_rotate(q, mag[k])
            m_world[:, 2] = 0.0
            m_world /= np.maximum(np.linalg.norm(m_world, axis=1, keepdims=True), 1e-9)
            # heading error about world up: angle from measured north to the world's north
            err = -m_world[:, 1]  # z of m_world x north
            omega += k_heading * quat_rotate(quat_conjugate(q), up * err[:, None])
        half = 0.5 * dt * omega
        angle = np.linalg.norm(half, axis=1, keepdims=True)
        sinc = np.where(angle > 1e-12, np.sin(angle) / np.maximum(angle, 1e-12), 1.0)
        dq = np.concatenate([np.cos(angle), half * sinc], axis=1)  # exp of the rotation vector
        new = quat_multiply(q, dq)
        new /= np.linalg.norm(new, axis=1, keepdims=True)
        if valid is not None:
            new[~valid[k]] = q[~valid[k]]
        q = new
        out[k] = q
    return out


def apply_imu_errors(ideal_accel: np.ndarray, ideal_gyro: np.ndarray, ideal_quat: np.ndarray,
                     sensor_pos_m: np.ndarray, fps: float, imu: str | ImuProfile = "xsens",
                     mode: str = "filter", seed: int = 0, use_magnetometer: bool = True,
                     magnetic_field_ut: np.ndarray = MAGNETIC_FIELD_UT,
                     zones: tuple[MagneticZone, ...] = (), zone_active: np.ndarray | None = None,
                     gyro_bias_steps: np.ndarray | None = None, dropout: np.ndarray | None = None
                     ) -> ImuOutput:
    """Erroneous IMU streams from ideal ones (all (T, S, ...) in the sensor frame, world quats)."""
    p = profile(imu)
    if mode not in ("filter", "parametric"):
        raise ConfigError(f"IMU orientation mode '{mode}': use 'filter' or 'parametric'")
    rng = np.random.default_rng(seed)
    T, S, _ = ideal_accel.shape
    dt = 1.0 / fps

    # The strapped sensor sits rotated on its segment; its readings are in its own frame.
    mis = quat(Rotation.from_rotvec(rng.normal(0, p.misalignment_deg * DEG, (S, 3))))
    q_true = quat_multiply(ideal_quat, mis[None])
    acc = quat_rotate(quat_conjugate(mis)[None], ideal_accel)
    gyr = quat_rotate(quat_conjugate(mis)[None], ideal_gyro)
    field = np.broadcast_to(magnetic_field_ut, sensor_pos_m.shape).copy()
    for z, zone in enumerate(zones):
        weight = 1.0 if zone_active is None else zone_active[:, z][:, None, None]
        field = field + weight * zone.field_ut(sensor_pos_m)
    mag = quat_rotate(quat_conjugate(q_true), field)

    offsets = rng.normal(0, p.time_offset_s, S)
    acc, gyr, mag = (_shift(x, offsets, fps) for x in (acc, gyr, mag))

    # Biases: turn-on + instability + random walk (+ scheduled steps).
    gyro_bias = (rng.normal(0, p.gyro_bias_dps * DEG, (1, S, 3))
                 + _gauss_markov(rng, T, (S, 3), p.gyro_bias_instability_dph * DEG / 3600, p.gyro_bias_tau_s, dt)
                 + _random_walk(rng, T, (S, 3), p.gyro_bias_walk_dps_rts * DEG, dt))
    if gyro_bias_steps is not None:
        gyro_bias = gyro_bias + gyro_bias_steps
    accel_bias = rng.normal(0, p.accel_bias_mps2, (1, S, 3)) + _random_walk(
        rng, T, (S, 3), p.accel_bias_walk_mps2_rts, dt)
    m_acc = _error_matrices(rng, S, p.scale_factor, p.cross_axis)
    m_gyr = _error_matrices(rng, S, p.scale_factor, p.cross_axis)
    rate = np.sqrt(fps)
    acc = np.einsum("sij,tsj->tsi", m_acc, acc) + accel_bias + rng.normal(0, p.accel_noise_mps2_rthz * rate, acc.shape)
    gyr = np.einsum("sij,tsj->tsi", m_gyr, gyr) + gyro_bias + rng.normal(0, p.gyro_noise_dps_rthz * DEG * rate, gyr.shape)
    mag = mag + rng.normal(0, p.mag_noise_ut_rthz * rate, mag.shape)
    acc = np.clip(acc, -p.accel_range_mps2, p.accel_range_mps2)
    gyr = np.clip(gyr, -p.gyro_range_dps * DEG, p.gyro_range_dps * DEG)

    valid = rng.random((T, S)) >= p.drop_probability
    if dropout is not None:
        valid &= ~dropout
    valid[0] = True

    # Orientation as the sensor reports it, in the world (magnetic north = +X).
    if mode == "filter":
        orientation = complementary_filter(gyr, acc, mag if use_magnetometer else None, fps, q_true[0],
                                           p.filter_gain_gravity, p.filter_gain_heading if use_magnetometer else 0.0,
                                           valid)
    else:
        heading = np.cumsum(rng.normal(0, p.heading_walk_deg_rts * DEG * np.sqrt(dt), (T, S)), axis=0)
        tilt = rng.normal(0, p.tilt_noise_deg * DEG, (T, S, 2))
        err = quat(Rotation.from_rotvec(np.concatenate([tilt, heading[..., None]], axis=-1).reshape(-1, 3)), (T, S))
        orientation = quat_multiply(err, q_true)

    # Heading reset at the start, as real systems do: the IMU global frame is the world turned so
    # that the root (pelvis, last) sensor's estimated heading is zero at the first frame.
    fwd = quat_rotate(orientation[0, -1], np.array([1.0, 0.0, 0.0]))
    yaw0 = np.arctan2(fwd[1], fwd[0])
    global_to_world = yaw_quat(np.array(yaw0))
    orientation = quat_multiply(quat_conjugate(global_to_world)[None, None], orientation)
    free_accel = quat_rotate(orientation, acc) + GRAVITY_VECTOR_MPS2

    # Dropped samples: the stream repeats its last good sample.
    held = np.maximum.accumulate(np.where(valid, np.arange(T)[:, None], 0), axis=0)
    cols = np.arange(S)[None, :]
    accel_out, gyro_out, mag_out = acc[held, cols], gyr[held, cols], mag[held, cols]
    orientation, free_accel = orientation[held, cols], free_accel[held, cols]

    calibration = quat(Rotation.from_rotvec(rng.normal(0, p.calibration_error_deg * DEG, (1, 3))))[0]
    return ImuOutput(accel_out, gyro_out, mag_out, orientation, free_accel, valid, gyro_bias, mis,
                     global_to_world, calibration, extra={"time_offset_s": offsets})


def expected_heading_drift_deg(p: ImuProfile, t_s: float) -> float:
    """RMS heading drift after t_s on gyros alone, from the profile's figures: turn-on bias b*t,
    Gauss-Markov instability (long correlation: about sigma*t), rate random walk
    K*t^1.5/sqrt(3), and angle random walk N*sqrt(t)."""
    b = p.gyro_bias_dps * t_s
    gm = p.gyro_bias_instability_dph / 3600 * t_s
    rrw = p.gyro_bias_walk_dps_rts * t_s**1.5 / np.sqrt(3)
    arw = p.gyro_noise_dps_rthz * np.sqrt(t_s)
    return float(np.sqrt(b**2 + gm**2 + rrw**2 + arw**2))


def heading_error_deg(estimated: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Heading error (deg, wrapped to +-180): the part about world up of the rotation that takes
    the true orientation onto the estimate (..., 4)."""
    err = quat_multiply(estimated, quat_conjugate(true))
    return np.degrees(np.angle(np.exp(1j * 2 * np.arctan2(err[..., 3], err[..., 0]))))
