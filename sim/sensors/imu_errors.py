"""IMU error models: what a real strapped sensor reports instead of the ideal readings.

Applied to the ideal sensor-frame readings of a Recording: white noise at the configured noise
densities, turn-on bias, bias instability (flicker noise) and rate random walk, scale factor and
cross-axis errors, saturation, sensor-to-segment misalignment, time offset, and dropped samples.
The estimator-facing values are then derived from the erroneous readings the way sensor firmware
does it: an orientation filter (mode `filter`) or a fast drift model (mode `parametric`), and free
acceleration = R_estimated * f_measured + g.

Gyro errors follow the datasheet's Allan deviation (IEEE Std 952-1997, Annex C): angle random walk
N (white rate noise, ADEV = N / sqrt(tau)), bias instability B (flicker noise, a flat ADEV floor at
0.664 B: the datasheet figure is min ADEV / 0.664) and rate random walk K (ADEV = K sqrt(tau / 3)).
Flicker noise is made as a bank of first-order Gauss-Markov processes with correlation times
spread evenly in log time (a standard approximation of a 1/f spectrum), scaled so that the
minimum of the model's total Allan deviation (all three terms) is 0.664 B.

The orientation filter is an error-state Kalman filter per sensor (attitude error and gyro bias;
what does not depend on the state is prepared in numpy for all samples at once, and the steps,
sequential, run compiled by numba). It is propagated with the orientation increment of each output
interval, as Xsens-type sensors integrate their gyros internally at a high rate (strapdown
integration; Xsens DOT samples at 800 Hz and streams at up to 60 Hz, FACTS.md section 5), with the
gyro errors added to it as a mean rate. Tilt is corrected from gravity's direction in the specific
force averaged in the world frame over a few seconds (a limb's own acceleration averages to its
velocity change over the window, small for a body segment, while single samples on a shank are as
large as g), with a measurement noise that grows with the sensor's recent activity (|f| - g);
heading is corrected towards the horizontal magnetic field about the vertical only, so the
magnetometer never touches tilt. The `ahrs` package
implements such filters, but one sample of one sensor at a time in Python and in NED conventions;
the testbed needs all sensors at ten times real time or faster, with magnetic disturbances that the
filter must see.

Figures behind the `xsens` profile: FACTS.md section 5 (MTi/MTx class: gyro 0.05 deg/s/sqrt(Hz),
accelerometer 0.004 m/s^2/sqrt(Hz), gyro bias instability 10 deg/h (MTi-1), heading ~1 deg per minute
on gyros alone, misalignment 5-15 deg before calibration).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
from numba import njit
from scipy.signal import lfilter
from scipy.spatial.transform import Rotation

from sim.body.anatomy import ROOT_IMU_INDEX
from sim.errors import ConfigError
from sim.frames import (GRAVITY_MPS2, GRAVITY_VECTOR_MPS2, MAGNETIC_FIELD_UT, frame_from_axes, matrix_to_quat, quat,
                        quat_conjugate, quat_continuous, quat_multiply, quat_rotate, quat_to_axis_angle, quat_to_matrix,
                        swing_twist, twist_angle, yaw_quat)
from sim.registry import Registry
from sim.world.magnetic import MagneticZone

DEG = np.pi / 180.0
ADEV_FLICKER_FLOOR = 0.664  # ADEV floor of flicker rate noise is 0.664 B (IEEE Std 952-1997, Annex C)
# Correlation times (s) of the Gauss-Markov bank that approximates flicker noise: half-decade steps
# from 0.3 s to 3e5 s cover every averaging time a session or the Allan test looks at.
FLICKER_TAUS_S = np.logspace(-0.5, 5.5, 13)
# Heading reset: the root (pelvis) sensor sits on the sacrum with z out of the skin (sim/body/anatomy.py),
# so its -z points to the subject's front; the IMU global frame's X is that axis's horizontal
# projection at the reset instant.
RESET_FORWARD_AXIS_SENSOR = np.array([0.0, 0.0, -1.0])
# Orientation filter design constants (tuned on procedural walk/jog/jump clips, seeds 0-3,
# scripts/validate_imu.py). The tilt measurement is the world-frame specific force averaged over
# ACCEL_AVERAGE_S (exponential, causal), not normalised sample by sample: over a 60 s walk the mean
# of the per-sample unit vectors leans 3.5 deg on the shanks, and keeping only samples with |f| near g
# (the former gate) leans up to 40 deg on the forearms in a jog, while the mean specific force itself
# is within 0.01 m/s^2 of gravity. Its noise is filter_accel_sigma_mps2 plus ACTIVITY_WEIGHT x the RMS
# of | |f| - g | over the last ACTIVITY_WINDOW_S (the averaged measurement is correlated from sample
# to sample, which this small weight stands for), plus ACTIVITY_CHANGE_WEIGHT x how far the RMS over
# the last ACTIVITY_CHANGE_S is from it: when a motion starts or stops, the body's velocity changes
# (0 to 2.4 m/s in 1.5 s at the start of a jog), which the average cannot tell from a tilt.
ACCEL_AVERAGE_S = 3.0
ACTIVITY_WINDOW_S = 5.0
ACTIVITY_WEIGHT = 0.04
ACTIVITY_CHANGE_S = 1.0
ACTIVITY_CHANGE_WEIGHT = 0.2
HUBER_K = 1.0  # accelerometer innovations beyond this many sigma count with a proportionally larger noise
SETTLE_S = 10.0  # still stand before a recording, s


def _gm_avar(sigma2: np.ndarray, tc_s: np.ndarray, tau_s: np.ndarray) -> np.ndarray:
    """Allan variance of a Gauss-Markov rate process (variance sigma2, correlation time tc_s) at
    averaging times tau_s, from the variance of its integral D(t) = 2 s2 tc^2 (t/tc - 1 + e^(-t/tc)):
    AVAR = (4 D(tau) - D(2 tau)) / (2 tau^2)."""
    def integral_var(t):
        x = t / tc_s
        return 2 * sigma2 * tc_s**2 * (x + np.expm1(-x))
    return (4 * integral_var(tau_s) - integral_var(2 * tau_s)) / (2 * tau_s**2)


def model_adev(arw: float, flicker_sigma: float, rrw: float, tau_s: np.ndarray) -> np.ndarray:
    """Allan deviation of white rate noise `arw` (unit/sqrt(Hz)), the flicker bank with `flicker_sigma`
    per component (unit) and rate random walk `rrw` (unit/sqrt(s)), at averaging times tau_s."""
    tau = np.asarray(tau_s, float)[..., None]
    bank = _gm_avar(flicker_sigma**2, FLICKER_TAUS_S, tau).sum(axis=-1)
    return np.sqrt(arw**2 / tau[..., 0] + bank + rrw**2 * tau[..., 0] / 3)


@lru_cache(maxsize=64)
def _flicker_sigma(arw_dps: float, bi_dph: float, rrw_dps: float, name: str) -> float:
    if bi_dph == 0:
        return 0.0
    taus = np.logspace(0, 6, 600)
    target = (ADEV_FLICKER_FLOOR * bi_dph / 3600) ** 2
    base = model_adev(arw_dps, 0.0, rrw_dps, taus) ** 2
    if base.min() >= target:
        raise ConfigError(
            f"IMU profile '{name}': gyro_noise_dps_rthz={arw_dps} and gyro_bias_walk_dps_rts={rrw_dps} alone give an "
            f"Allan deviation minimum of {np.sqrt(base.min()) * 3600:.1f} deg/h, above 0.664 x "
            f"gyro_bias_instability_dph={bi_dph}; lower the random walks or raise the bias instability")
    unit = model_adev(0.0, 1.0, 0.0, taus) ** 2
    lo, hi = 0.0, target / unit.min()
    for _ in range(60):  # min over tau of (base + s2 * unit) rises with s2: bisection
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if (base + mid * unit).min() < target else (lo, mid)
    return float(np.sqrt(0.5 * (lo + hi)))


def flicker_sigma_dps(p: ImuProfile) -> float:
    """1-sigma (deg/s) of each Gauss-Markov component of the flicker bank, set so that the minimum
    of the profile's total gyro Allan deviation is 0.664 x its bias instability."""
    return _flicker_sigma(p.gyro_noise_dps_rthz, p.gyro_bias_instability_dph, p.gyro_bias_walk_dps_rts, p.name)


@dataclass(frozen=True)
class ImuProfile:
    """Error figures of one sensor model. Densities are per sqrt(Hz); biases are 1-sigma."""

    name: str
    gyro_noise_dps_rthz: float = 0.0  # angle random walk N (= deg/sqrt(s))
    accel_noise_mps2_rthz: float = 0.0
    mag_noise_ut_rthz: float = 0.0
    gyro_bias_dps: float = 0.0  # turn-on bias, 1-sigma per axis
    gyro_bias_instability_dph: float = 0.0  # datasheet bias instability B: min ADEV / 0.664
    gyro_bias_walk_dps_rts: float = 0.0  # rate random walk K, deg/s/sqrt(s)
    accel_bias_mps2: float = 0.0
    accel_bias_walk_mps2_rts: float = 0.0
    scale_factor: float = 0.0  # 1-sigma relative error per axis
    cross_axis: float = 0.0  # 1-sigma of the off-diagonal terms
    gyro_range_dps: float = 2000.0
    accel_range_mps2: float = 160.0
    misalignment_deg: float = 0.0  # 1-sigma per axis, fixed per sensor per subject
    time_offset_s: float = 0.0  # 1-sigma, fixed per sensor
    drop_probability: float = 0.0
    # orientation filter (firmware tuning, not sensor errors)
    filter_heading_sigma_deg: float = 7.0  # per-sample heading noise assumed of the magnetometer
    filter_accel_sigma_mps2: float = 0.05  # non-gravity acceleration assumed of a still sensor
    # parametric mode
    heading_walk_deg_rts: float = 0.0
    tilt_noise_deg: float = 0.0
    calibration_error_deg: float = 0.0  # IMU global frame vs camera frame, 1-sigma per axis

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if name == "name":
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"IMU profile '{self.name}': {name}={value!r} must be a number")
            if not np.isfinite(value) or value < 0:
                raise ConfigError(f"IMU profile '{self.name}': {name}={value} must be a non-negative number")
        if self.drop_probability >= 1:
            raise ConfigError(f"IMU profile '{self.name}': drop_probability must be below 1")
        if self.filter_accel_sigma_mps2 <= 0:
            raise ConfigError(f"IMU profile '{self.name}': filter_accel_sigma_mps2 must be positive")
        flicker_sigma_dps(self)  # the Allan figures must be reachable together

    def with_(self, **changes) -> "ImuProfile":
        unknown = sorted(set(changes) - set(vars(self)))
        if unknown:
            raise ConfigError(f"IMU profile '{self.name}': no setting {', '.join(unknown)}; "
                              f"settings: {', '.join(k for k in vars(self) if k != 'name')}")
        return replace(self, **changes)


PROFILES: Registry[ImuProfile] = Registry("IMU profile", ImuProfile, {
    # Ideal sensors at rest read gravity exactly, so their filter assumes almost no non-gravity
    # acceleration there: the stand before the recording then pins the tilt, and the averaged
    # specific force in motion (a start's velocity change) cannot pull it (0.01 deg median with 0.05).
    "ideal": ImuProfile("ideal", filter_accel_sigma_mps2=0.005),
    # Gyro: ARW 0.05 deg/s/sqrt(Hz) (MTx class) and B 10 deg/h (MTi-1), FACTS.md section 5. The
    # rate random walk is a design choice (no datasheet figure in FACTS.md): small enough that the
    # ADEV floor set by B is reached (near tau = 2,000 s), large enough that the K sqrt(tau/3) rise
    # shows within a few hundred hours.
    "xsens": ImuProfile(
        "xsens", gyro_noise_dps_rthz=0.05, accel_noise_mps2_rthz=0.004, mag_noise_ut_rthz=0.05,
        gyro_bias_dps=0.02, gyro_bias_instability_dph=10.0, gyro_bias_walk_dps_rts=3e-5,
        accel_bias_mps2=0.01, accel_bias_walk_mps2_rts=0.0003,
        scale_factor=0.002, cross_axis=0.001, gyro_range_dps=2000.0, accel_range_mps2=160.0,
        misalignment_deg=5.0, time_offset_s=0.002, drop_probability=0.001,
        heading_walk_deg_rts=0.15, tilt_noise_deg=0.5, calibration_error_deg=1.0),
    # Consumer MEMS: figures are design choices of that class (lower noise density, higher bias
    # instability and random walk than the MTx), chosen so the three Allan terms are consistent.
    "consumer": ImuProfile(
        "consumer", gyro_noise_dps_rthz=0.03, accel_noise_mps2_rthz=0.003,
        mag_noise_ut_rthz=0.3, gyro_bias_dps=0.3, gyro_bias_instability_dph=30.0,
        gyro_bias_walk_dps_rts=3e-4, accel_bias_mps2=0.05, accel_bias_walk_mps2_rts=0.002,
        scale_factor=0.01, cross_axis=0.01, gyro_range_dps=2000.0, accel_range_mps2=16 * GRAVITY_MPS2,
        misalignment_deg=10.0, time_offset_s=0.01, drop_probability=0.01,
        heading_walk_deg_rts=0.5, tilt_noise_deg=2.0, calibration_error_deg=3.0),
})

def profile(name_or_profile: str | ImuProfile) -> ImuProfile:
    """An IMU profile given as itself or by stock name (ConfigError for anything else)."""
    return PROFILES.resolve(name_or_profile)


@dataclass
class ImuOutput:
    """Erroneous readings (sensor frame of the strapped, misaligned sensor) and what the sensor
    reports to an estimator (orientation sensor -> IMU global frame, free acceleration in it), with
    the drawn errors that are ground truth for analysis."""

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
    time_offset_s: np.ndarray  # (S,) each sensor's stream lags the truth by this much (s)
    extra: dict = field(default_factory=dict)


def _gauss_markov(rng: np.random.Generator, n: int, shape: tuple, sigma: float, tau_s: float, dt: float
                  ) -> np.ndarray:
    """First-order Gauss-Markov process, stationary from the start (AR(1) by lfilter)."""
    if sigma == 0:
        return np.zeros((n, *shape))
    phi = np.exp(-dt / tau_s)
    start = rng.normal(0, sigma, (1, *shape))
    drive = rng.normal(0, sigma * np.sqrt(1 - phi**2), (n, *shape))
    return lfilter([1.0], [1.0, -phi], drive, axis=0, zi=phi * start)[0]


def _random_walk(rng, n, shape, density, dt):
    if density == 0:
        return np.zeros((n, *shape))
    return np.cumsum(rng.normal(0, density * np.sqrt(dt), (n, *shape)), axis=0)


def _gyro_errors(rng: np.random.Generator, n: int, S: int, p: ImuProfile, dt: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Gyro bias (turn-on + flicker bank + rate random walk) and white noise, (n, S, 3) rad/s."""
    bias = rng.normal(0, p.gyro_bias_dps * DEG, (1, S, 3)) + _random_walk(rng, n, (S, 3), p.gyro_bias_walk_dps_rts * DEG, dt)
    sigma = flicker_sigma_dps(p) * DEG
    for tc in FLICKER_TAUS_S:
        bias = bias + _gauss_markov(rng, n, (S, 3), sigma, tc, dt)
    noise = rng.normal(0, p.gyro_noise_dps_rthz * DEG / np.sqrt(dt), (n, S, 3))
    return bias, noise


def static_gyro_error_radps(imu: str | ImuProfile, fps: float, seconds: float, n_sensors: int = 1,
                            seed: int = 0) -> np.ndarray:
    """(T, S, 3) gyro error of sensors at rest (bias processes plus white noise), generated without a
    replay so that hours of it are cheap: the series an Allan deviation test looks at."""
    p = profile(imu)
    if not (fps > 0 and seconds > 0 and n_sensors >= 1):
        raise ConfigError(f"static_gyro_error_radps: fps={fps}, seconds={seconds}, n_sensors={n_sensors} must be positive")
    bias, noise = _gyro_errors(np.random.default_rng(seed), int(round(seconds * fps)), n_sensors, p, 1.0 / fps)
    return bias + noise


def allan_deviation(rate: np.ndarray, fps: float, taus_s: np.ndarray) -> np.ndarray:
    """Overlapping Allan deviation (IEEE Std 952-1997) of (N, ...) rate samples at averaging times
    taus_s (rounded to whole samples), shape (len(taus_s), ...), in the rate's unit."""
    rate = np.asarray(rate, float)
    theta = np.concatenate([np.zeros((1, *rate.shape[1:])), np.cumsum(rate, axis=0) / fps])
    out = []
    for tau in np.asarray(taus_s, float):
        m = max(int(round(tau * fps)), 1)
        if 2 * m >= len(theta):
            raise ConfigError(f"allan_deviation: tau={tau} s needs more than {len(rate)} samples at {fps} Hz")
        d = theta[2 * m:] - 2 * theta[m:-m] + theta[:-2 * m]
        out.append(np.sqrt(np.mean(d * d, axis=0) / (2 * (m / fps) ** 2)))
    return np.array(out)


def allan_figures(taus_s: np.ndarray, adev: np.ndarray) -> dict[str, float]:
    """The datasheet figures read off an Allan deviation curve (IEEE Std 952 relations): angle
    random walk = ADEV at tau = 1 s (unit/sqrt(Hz)), bias instability = min ADEV / 0.664, rate
    random walk K from a weighted least-squares fit of AVAR = N^2/tau + C + K^2 tau/3."""
    taus = np.asarray(taus_s, float)
    adev = np.asarray(adev, float)
    basis = np.stack([1 / taus, np.ones_like(taus), taus / 3], axis=1) / adev[:, None] ** 2
    coef = np.linalg.lstsq(basis, np.ones_like(taus), rcond=None)[0]
    return {"arw": float(np.exp(np.interp(0.0, np.log(taus), np.log(adev)))),
            "bias_instability": float(adev.min() / ADEV_FLICKER_FLOOR),
            "tau_at_min_s": float(taus[int(np.argmin(adev))]),
            "rrw": float(np.sqrt(max(coef[2], 0.0)))}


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


def initial_orientation(accel_mps2: np.ndarray, mag_ut: np.ndarray, north_rad: float = 0.0) -> np.ndarray:
    """(S, 4) sensor -> world orientation of still sensors from one accelerometer sample (up) and one
    magnetometer sample (north at north_rad from +X), by the triad construction."""
    m = frame_from_axes(accel_mps2, mag_ut)  # columns: up, north, west, in the sensor frame
    sensor_to_magnetic = matrix_to_quat(np.swapaxes(m[..., [1, 2, 0]], -1, -2))
    return quat_multiply(yaw_quat(np.full(len(m), north_rad)), sensor_to_magnetic)


@njit(cache=True)
def _rotvec_matrix_into(v0: float, v1: float, v2: float, out: np.ndarray) -> None:
    """out (3, 3) = the rotation by rotation vector v (the half-angle quaternion's homogeneous
    quadratic form, as scipy's from_rotvec(...).as_matrix(); a zero vector gives identity)."""
    angle = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    w = np.cos(0.5 * angle)
    scale = np.sin(0.5 * angle) / max(angle, 1e-300)
    x, y, z = scale * v0, scale * v1, scale * v2
    out[0, 0] = w * w + x * x - y * y - z * z
    out[0, 1] = 2.0 * (x * y - w * z)
    out[0, 2] = 2.0 * (x * z + w * y)
    out[1, 0] = 2.0 * (x * y + w * z)
    out[1, 1] = w * w - x * x + y * y - z * z
    out[1, 2] = 2.0 * (y * z - w * x)
    out[2, 0] = 2.0 * (x * z - w * y)
    out[2, 1] = 2.0 * (y * z + w * x)
    out[2, 2] = w * w - x * x - y * y + z * z


@njit(cache=True)
def _filter_kernel(rate_dt: np.ndarray, accel_in: np.ndarray, mag: np.ndarray, use_mag: bool, f_world0: np.ndarray,
                   attitude0: np.ndarray, P0: np.ndarray, q_angle: np.ndarray, q_bias: float, r_up: np.ndarray,
                   r_heading: float, keep: float, dt: float, north_rad: float, out: np.ndarray) -> None:
    """The error-state filter's sequential part, one sensor at a time (sensors are independent):
    writes the attitude matrices (T, S, 3, 3) into out. Inputs as prepared by orientation_filter:
    rate_dt the measured increments, accel_in the specific force already weighted by (1 - keep),
    q_angle / q_bias the process noise, r_up the tilt measurement's variance per sample."""
    T, S = accel_in.shape[0], accel_in.shape[1]
    R = np.empty((3, 3))  # attitude, sensor -> world
    A = np.empty((3, 3))  # attitude after the step's turn
    turn = np.empty((3, 3))
    corr = np.empty((3, 3))
    P = np.empty((6, 6))
    FP = np.empty((6, 6))
    F = np.zeros((6, 6))
    K = np.zeros((3, 3))
    PHt = np.empty((6, 3))
    C = np.empty((3, 3))
    Ci = np.empty((3, 3))
    gain = np.empty((6, 3))
    fw = np.empty(3)
    u = np.empty(3)
    um = np.empty(3)
    innov = np.empty(3)
    dx = np.empty(6)
    ph = np.empty(6)
    g = np.empty(6)
    bias = np.empty(3)
    for i in range(3):
        F[i, 3 + i] = -dt
        F[3 + i, 3 + i] = 1.0
    for s in range(S):
        R[:, :] = attitude0[s]
        P[:, :] = P0[s]
        fw[:] = f_world0[s]
        bias[:] = 0.0
        out[0, s] = R
        for k in range(1, T):
            _rotvec_matrix_into(rate_dt[k, s, 0] - dt * bias[0], rate_dt[k, s, 1] - dt * bias[1],
                                rate_dt[k, s, 2] - dt * bias[2], turn)
            for i in range(3):
                for j in range(3):
                    A[i, j] = R[i, 0] * turn[0, j] + R[i, 1] * turn[1, j] + R[i, 2] * turn[2, j]
                    F[i, j] = turn[j, i]  # the error turns back by the step
            # P = F P F^T + Q
            for i in range(6):
                for j in range(6):
                    acc = 0.0
                    for l in range(6):
                        acc += F[i, l] * P[l, j]
                    FP[i, j] = acc
            for i in range(6):
                for j in range(6):
                    acc = 0.0
                    for l in range(6):
                        acc += FP[i, l] * F[j, l]
                    P[i, j] = acc
            for i in range(3):
                P[i, i] += q_angle[k, s]
                P[3 + i, 3 + i] += q_bias
            # gravity: the averaged specific force's direction against predicted "up", sensor frame
            for i in range(3):
                fw[i] = keep * fw[i] + (A[i, 0] * accel_in[k, s, 0] + A[i, 1] * accel_in[k, s, 1]
                                        + A[i, 2] * accel_in[k, s, 2])
            norm = max(np.sqrt(fw[0] * fw[0] + fw[1] * fw[1] + fw[2] * fw[2]), 1e-9)
            for i in range(3):
                u[i] = A[2, i]
                um[i] = (A[0, i] * fw[0] + A[1, i] * fw[1] + A[2, i] * fw[2]) / norm
                innov[i] = um[i] - u[i]
            K[0, 1], K[0, 2], K[1, 2] = -u[2], u[1], -u[0]
            K[1, 0], K[2, 0], K[2, 1] = u[2], -u[1], u[0]
            for i in range(6):
                for j in range(3):
                    PHt[i, j] = P[i, 0] * K[j, 0] + P[i, 1] * K[j, 1] + P[i, 2] * K[j, 2]
            for i in range(3):
                for j in range(3):
                    C[i, j] = K[i, 0] * PHt[0, j] + K[i, 1] * PHt[1, j] + K[i, 2] * PHt[2, j]
            # Huber weighting: an innovation beyond HUBER_K sigma (the limb's own acceleration, not
            # gravity) counts with a proportionally larger noise, so it cannot pull far.
            spread = np.sqrt(0.5 * (C[0, 0] + C[1, 1] + C[2, 2]) + r_up[k, s])
            size = np.sqrt(innov[0] * innov[0] + innov[1] * innov[1] + innov[2] * innov[2])
            r_eff = r_up[k, s] * max(1.0, size / (HUBER_K * spread))
            for i in range(3):
                C[i, i] += r_eff
            Ci[0, 0] = C[1, 1] * C[2, 2] - C[1, 2] * C[2, 1]
            Ci[0, 1] = C[0, 2] * C[2, 1] - C[0, 1] * C[2, 2]
            Ci[0, 2] = C[0, 1] * C[1, 2] - C[0, 2] * C[1, 1]
            Ci[1, 0] = C[1, 2] * C[2, 0] - C[1, 0] * C[2, 2]
            Ci[1, 1] = C[0, 0] * C[2, 2] - C[0, 2] * C[2, 0]
            Ci[1, 2] = C[0, 2] * C[1, 0] - C[0, 0] * C[1, 2]
            Ci[2, 0] = C[1, 0] * C[2, 1] - C[1, 1] * C[2, 0]
            Ci[2, 1] = C[0, 1] * C[2, 0] - C[0, 0] * C[2, 1]
            Ci[2, 2] = C[0, 0] * C[1, 1] - C[0, 1] * C[1, 0]
            det = C[0, 0] * Ci[0, 0] + C[0, 1] * Ci[1, 0] + C[0, 2] * Ci[2, 0]
            for i in range(6):
                for j in range(3):
                    gain[i, j] = (PHt[i, 0] * Ci[0, j] + PHt[i, 1] * Ci[1, j] + PHt[i, 2] * Ci[2, j]) / det
                dx[i] = gain[i, 0] * innov[0] + gain[i, 1] * innov[1] + gain[i, 2] * innov[2]
            for i in range(6):
                for j in range(6):
                    P[i, j] -= gain[i, 0] * PHt[j, 0] + gain[i, 1] * PHt[j, 1] + gain[i, 2] * PHt[j, 2]
            if use_mag:
                # heading: the horizontal field's direction against north, a scalar on the error
                # about world up (H = [up_sensor, 0]), taken after the gravity update (to first
                # order: its innovation less H dx); the attitude correction is kept to that axis
                # (Joseph form, valid for any gain, expanded with P symmetric) so the magnetometer
                # never moves tilt.
                mw0 = A[0, 0] * mag[k, s, 0] + A[0, 1] * mag[k, s, 1] + A[0, 2] * mag[k, s, 2]
                mw1 = A[1, 0] * mag[k, s, 0] + A[1, 1] * mag[k, s, 1] + A[1, 2] * mag[k, s, 2]
                off = north_rad - np.arctan2(mw1, mw0)
                innov_h = np.arctan2(np.sin(off), np.cos(off)) - (u[0] * dx[0] + u[1] * dx[1] + u[2] * dx[2])
                for i in range(6):
                    ph[i] = P[i, 0] * u[0] + P[i, 1] * u[1] + P[i, 2] * u[2]
                denom = u[0] * ph[0] + u[1] * ph[1] + u[2] * ph[2] + r_heading
                for i in range(6):
                    g[i] = ph[i] / denom
                along = g[0] * u[0] + g[1] * u[1] + g[2] * u[2]
                for i in range(3):
                    g[i] = u[i] * along
                for i in range(6):
                    for j in range(6):
                        P[i, j] += denom * g[i] * g[j] - g[i] * ph[j] - ph[i] * g[j]
                    dx[i] += g[i] * innov_h
            for i in range(3):
                bias[i] += dx[3 + i]
            for i in range(6):
                for j in range(i + 1, 6):
                    P[i, j] = P[j, i] = 0.5 * (P[i, j] + P[j, i])
            _rotvec_matrix_into(dx[0], dx[1], dx[2], corr)
            for i in range(3):
                for j in range(3):
                    R[i, j] = A[i, 0] * corr[0, j] + A[i, 1] * corr[1, j] + A[i, 2] * corr[2, j]
            out[k, s] = R


def orientation_filter(rate_radps: np.ndarray, accel_mps2: np.ndarray, mag_ut: np.ndarray | None, fps: float,
                       q0: np.ndarray, imu: str | ImuProfile, north_rad: float = 0.0) -> np.ndarray:
    """Orientation (T, S, 4) sensor -> world of all sensors at once, by an error-state Kalman filter.

    rate_radps: the mean angular rate over each output interval (k-1, k] as measured (the sensor's
    own strapdown increment divided by dt), accel_mps2 the specific force, mag_ut the magnetometer
    (None: no heading correction), all in the sensor frame; q0 the starting orientation. State per
    sensor: attitude error (3, sensor frame) and gyro bias (3); process noise from the profile's
    angle random walk, scale/cross-axis error times rate, and bias walks. The accelerometer update
    compares predicted "up" with the direction of the specific force averaged in the world frame
    over ACCEL_AVERAGE_S, with a noise that grows with the sensor's recent activity (see
    ACTIVITY_WEIGHT), Huber-weighted. The magnetometer update is a scalar on the heading (north at
    north_rad from +X) with filter_heading_sigma_deg of noise, its correction kept to world vertical."""
    p = profile(imu)
    T, S, _ = rate_radps.shape
    dt = 1.0 / fps
    eye3 = np.eye(3)
    # Everything that does not depend on the state, for all samples at once.
    w_norm = np.linalg.norm(rate_radps, axis=-1)
    # The sensor's recent activity: RMS of |f| off g over the last ACTIVITY_WINDOW_S and its change
    # (causal exponential windows).
    excess2 = (np.linalg.norm(accel_mps2, axis=-1) - GRAVITY_MPS2) ** 2

    def recent_rms(window_s):
        fade = np.exp(-dt / window_s)
        return np.sqrt(lfilter([1 - fade], [1, -fade], excess2, axis=0, zi=excess2[:1] * fade)[0])

    activity = recent_rms(ACTIVITY_WINDOW_S)
    change = np.abs(recent_rms(ACTIVITY_CHANGE_S) - activity)
    dynamic = p.filter_accel_sigma_mps2 + ACTIVITY_WEIGHT * activity + ACTIVITY_CHANGE_WEIGHT * change
    r_up = (p.accel_noise_mps2_rthz**2 * fps + p.accel_bias_mps2**2 + dynamic**2) / GRAVITY_MPS2**2
    keep = np.exp(-dt / ACCEL_AVERAGE_S)  # the world-frame average's memory per sample
    arw = p.gyro_noise_dps_rthz * DEG
    q_angle = arw**2 * dt + ((p.scale_factor + p.cross_axis) * w_norm * dt) ** 2 + 1e-14  # (T, S)
    q_bias = ((p.gyro_bias_walk_dps_rts * DEG) ** 2
              + (ADEV_FLICKER_FLOOR * p.gyro_bias_instability_dph * DEG / 3600) ** 2 / 100.0) * dt + 1e-20
    bias_var0 = (p.gyro_bias_dps * DEG) ** 2 + len(FLICKER_TAUS_S) * (flicker_sigma_dps(p) * DEG) ** 2 + 1e-16

    if mag_ut is not None:
        horizontal_ut = np.linalg.norm(quat_rotate(q0, mag_ut[0])[:, :2], axis=-1).mean()
        r_heading = (p.mag_noise_ut_rthz * np.sqrt(fps) / max(horizontal_ut, 1e-6)) ** 2 + (p.filter_heading_sigma_deg * DEG) ** 2
    q = np.array(q0, float)
    P = np.zeros((S, 6, 6))
    # The start is one still sample's triad: its tilt and heading errors.
    tilt0 = (p.accel_noise_mps2_rthz * np.sqrt(fps) + p.accel_bias_mps2) / GRAVITY_MPS2
    heading0 = np.sqrt(r_heading) if mag_ut is not None else 0.0
    P[:, :3, :3] = eye3 * (tilt0**2 + heading0**2 + arw**2 + 1e-14)
    P[:, 3:, 3:] = eye3 * bias_var0
    # The sequential part runs compiled (_filter_kernel), one sensor after another: the attitude as a
    # rotation matrix, quaternions once at the end. Every step turns by less than half a turn, so the
    # quaternions are taken on q0's side all along (as composing the steps' quaternions would give).
    attitude = quat_to_matrix(q)
    out_matrix = np.empty((T, S, 3, 3))
    def c_array(x):
        return np.ascontiguousarray(x, dtype=np.float64)

    f_world0 = np.einsum("sij,sj->si", attitude, accel_mps2[0])  # start of the running world-frame average
    _filter_kernel(c_array(rate_radps * dt), c_array((1 - keep) * accel_mps2),
                   np.zeros((1, S, 3)) if mag_ut is None else c_array(mag_ut), mag_ut is not None, f_world0,
                   attitude, P, c_array(q_angle), float(q_bias), c_array(r_up),
                   float(r_heading) if mag_ut is not None else 0.0, float(keep), float(dt), float(north_rad), out_matrix)
    out = matrix_to_quat(out_matrix)
    out[0] = q
    return quat_continuous(out)


def apply_imu_errors(ideal_accel: np.ndarray, ideal_gyro: np.ndarray, ideal_quat: np.ndarray,
                     sensor_pos_m: np.ndarray, fps: float, imu: str | ImuProfile = "xsens",
                     mode: str = "filter", seed: int = 0, use_magnetometer: bool = True,
                     magnetic_field_ut: np.ndarray = MAGNETIC_FIELD_UT,
                     zones: tuple[MagneticZone, ...] = (), zone_active: np.ndarray | None = None,
                     gyro_bias_steps: np.ndarray | None = None, dropout: np.ndarray | None = None,
                     settle_s: float = SETTLE_S) -> ImuOutput:
    """Erroneous IMU streams from ideal ones (all (T, S, ...) in the sensor frame, world quats).

    Before the recording starts the subject stands still in its first pose for `settle_s` (the
    calibration stand of real protocols): the filter starts there from the first accelerometer and
    magnetometer sample (no knowledge of the truth) and converges, gyro bias included."""
    p = profile(imu)
    if mode not in ("filter", "parametric"):
        raise ConfigError(f"IMU orientation mode '{mode}': use 'filter' or 'parametric'")
    if not (np.isfinite(settle_s) and settle_s >= 0):
        raise ConfigError(f"settle_s={settle_s}: must be a non-negative number of seconds")
    rng = np.random.default_rng(seed)
    T, S, _ = ideal_accel.shape
    dt = 1.0 / fps
    n_pre = int(round(settle_s * fps)) if mode == "filter" else 0

    # The strapped sensor sits rotated on its segment; its readings are in its own frame.
    mis = quat(Rotation.from_rotvec(rng.normal(0, p.misalignment_deg * DEG, (S, 3))))
    q_true = quat_multiply(ideal_quat, mis[None])
    acc = quat_rotate(quat_conjugate(mis)[None], ideal_accel)
    gyr = quat_rotate(quat_conjugate(mis)[None], ideal_gyro)
    # The sensor integrates its gyro internally at a high rate and hands its filter each output
    # interval's increment (strapdown integration); the ideal increment is the true one.
    mean_rate = gyr.copy()
    mean_rate[1:] = quat_to_axis_angle(quat_multiply(quat_conjugate(q_true[:-1]), q_true[1:])) / dt
    field_ut = np.broadcast_to(magnetic_field_ut, sensor_pos_m.shape).copy()
    for z, zone in enumerate(zones):
        weight = 1.0 if zone_active is None else zone_active[:, z][:, None, None]
        field_ut = field_ut + weight * zone.field_ut(sensor_pos_m)
    mag = quat_rotate(quat_conjugate(q_true), field_ut)

    offsets = rng.normal(0, p.time_offset_s, S)
    acc, gyr, mag, mean_rate = (_shift(x, offsets, fps) for x in (acc, gyr, mag, mean_rate))

    # Biases: turn-on + flicker + random walk (+ scheduled steps); the same errors reach the
    # reported rate and the internal increment.
    # The still stand before the recording (n_pre samples in the first pose) is prepended here and
    # cut off after the filter; the bias processes run through both.
    if n_pre:
        acc, gyr, mag, mean_rate = (np.concatenate([np.repeat(x[:1], n_pre, axis=0), x]) for x in (acc, gyr, mag, mean_rate))
        gyr[:n_pre] = 0.0
        mean_rate[:n_pre + 1] = 0.0  # still until the first frame, which is the still pose
        acc[:n_pre] = quat_rotate(quat_conjugate(q_true[0]), -GRAVITY_VECTOR_MPS2)
    n_all = T + n_pre
    gyro_bias, gyro_noise = _gyro_errors(rng, n_all, S, p, dt)
    if gyro_bias_steps is not None:
        gyro_bias[n_pre:] += gyro_bias_steps
    accel_bias = rng.normal(0, p.accel_bias_mps2, (1, S, 3)) + _random_walk(
        rng, n_all, (S, 3), p.accel_bias_walk_mps2_rts, dt)
    m_acc = _error_matrices(rng, S, p.scale_factor, p.cross_axis)
    m_gyr = _error_matrices(rng, S, p.scale_factor, p.cross_axis)
    acc = np.einsum("sij,tsj->tsi", m_acc, acc) + accel_bias + rng.normal(0, p.accel_noise_mps2_rthz * np.sqrt(fps), acc.shape)
    gyr = np.einsum("sij,tsj->tsi", m_gyr, gyr) + gyro_bias + gyro_noise
    mean_rate = np.einsum("sij,tsj->tsi", m_gyr, mean_rate) + gyro_bias + gyro_noise
    mag = mag + rng.normal(0, p.mag_noise_ut_rthz * np.sqrt(fps), mag.shape)
    acc = np.clip(acc, -p.accel_range_mps2, p.accel_range_mps2)
    gyr = np.clip(gyr, -p.gyro_range_dps * DEG, p.gyro_range_dps * DEG)
    mean_rate = np.clip(mean_rate, -p.gyro_range_dps * DEG, p.gyro_range_dps * DEG)

    valid = rng.random((T, S)) >= p.drop_probability
    if dropout is not None:
        valid &= ~dropout
    valid[0] = True

    # Orientation as the sensor computes it, in the world (magnetic north = the field's horizontal
    # direction). Dropped samples are lost in transmission: the sensor's filter keeps running.
    if mode == "filter":
        north = float(np.arctan2(magnetic_field_ut[1], magnetic_field_ut[0]))
        # without a magnetometer the headings start aligned, as a heading reset of all sensors leaves them
        q0 = initial_orientation(acc[0], mag[0], north) if use_magnetometer else initial_orientation(
            acc[0], quat_rotate(quat_conjugate(q_true[0]), MAGNETIC_FIELD_UT), 0.0)
        orientation = orientation_filter(mean_rate, acc, mag if use_magnetometer else None, fps, q0, p, north)[n_pre:]
    else:
        heading = np.cumsum(rng.normal(0, p.heading_walk_deg_rts * DEG * np.sqrt(dt), (T, S)), axis=0)
        tilt = rng.normal(0, p.tilt_noise_deg * DEG, (T, S, 2))
        err = quat(Rotation.from_rotvec(np.concatenate([tilt, heading[..., None]], axis=-1).reshape(-1, 3)), (T, S))
        orientation = quat_multiply(err, q_true)

    # Heading reset at the start, as real systems do: the IMU global frame's X is the horizontal
    # projection of the subject's facing as the root (pelvis) sensor reports it at the first frame.
    fwd = quat_rotate(orientation[0, ROOT_IMU_INDEX], RESET_FORWARD_AXIS_SENSOR)
    global_to_world = yaw_quat(np.array(np.arctan2(fwd[1], fwd[0])))
    orientation = quat_multiply(quat_conjugate(global_to_world)[None, None], orientation)
    acc, gyr, mag, gyro_bias = acc[n_pre:], gyr[n_pre:], mag[n_pre:], gyro_bias[n_pre:]
    free_accel = quat_rotate(orientation, acc) + GRAVITY_VECTOR_MPS2

    # Dropped samples: the stream repeats its last good sample.
    held = np.maximum.accumulate(np.where(valid, np.arange(T)[:, None], 0), axis=0)
    cols = np.arange(S)[None, :]
    accel_out, gyro_out, mag_out = acc[held, cols], gyr[held, cols], mag[held, cols]
    orientation, free_accel = orientation[held, cols], free_accel[held, cols]

    calibration = quat(Rotation.from_rotvec(rng.normal(0, p.calibration_error_deg * DEG, (1, 3))))[0]
    return ImuOutput(accel_out, gyro_out, mag_out, orientation, free_accel, valid, gyro_bias, mis,
                     global_to_world, calibration, offsets)


def expected_heading_drift_deg(p: ImuProfile, t_s: float) -> float:
    """RMS heading drift after t_s on gyros alone, from the profile's figures: the variance of the
    integrated gyro error about one axis, turn-on bias (b t)^2, angle random walk N^2 t, each
    flicker component 2 s^2 tc^2 (t/tc - 1 + e^(-t/tc)), and rate random walk K^2 t^3 / 3."""
    sigma2 = flicker_sigma_dps(p) ** 2
    x = t_s / FLICKER_TAUS_S
    flicker = float(np.sum(2 * sigma2 * FLICKER_TAUS_S**2 * (x + np.expm1(-x))))
    var = ((p.gyro_bias_dps * t_s) ** 2 + p.gyro_noise_dps_rthz**2 * t_s + flicker
           + p.gyro_bias_walk_dps_rts**2 * t_s**3 / 3)
    return float(np.sqrt(var))


def reported_truth_quat(ideal_quat: np.ndarray, global_to_world: np.ndarray, misalignment: np.ndarray) -> np.ndarray:
    """(T, S, 4) what a reported orientation estimates: the strapped (misaligned) sensor's true
    orientation in the IMU global frame, conj(global_to_world) * ideal * misalignment
    (docs/CONVENTIONS.md). `ideal_quat` (T, S, 4) site -> world, `misalignment` (S, 4)."""
    return quat_multiply(quat_conjugate(np.asarray(global_to_world, float))[None, None],
                         quat_multiply(ideal_quat, np.asarray(misalignment, float)[None]))


def orientation_error_deg(estimated: np.ndarray, true: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(total, tilt, heading) angles in degrees of the error rotation estimated * conj(true),
    taken in the global frame: heading is its twist about vertical, tilt the swing that remains."""
    err = quat_multiply(estimated, quat_conjugate(true))
    swing, heading = swing_twist(err)  # err = swing * twist; either order gives the same swing angle
    tilt = 2 * np.arccos(np.clip(np.abs(swing[..., 0]), 0, 1))
    total = 2 * np.arccos(np.clip(np.abs(err[..., 0]), 0, 1))
    return np.degrees(total), np.degrees(tilt), np.degrees(np.abs(heading))


def heading_error_deg(estimated: np.ndarray, true: np.ndarray) -> np.ndarray:
    """Heading error (deg, wrapped to +-180): the part about world up of the rotation that takes
    the true orientation onto the estimate (..., 4)."""
    return np.degrees(twist_angle(quat_multiply(estimated, quat_conjugate(true))))
