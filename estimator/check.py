"""`check_estimator(factory)`: does an estimator keep the contract of `estimator.interface`? In the
spirit of Gymnasium's `check_env` and scikit-learn's `check_estimator`.

It runs fresh instances over two short real sessions (a 3 s procedural walk simulated with
`sim.capture.session.simulate`: ideal IMUs and detector, then Xsens-class IMUs and the MediaPipe-like
detector; camera 320x240 at 30 fps with 50 ms latency; made once per process) and over fuzzed
copies of the second one, and checks:

- shapes, dtypes and frames: float64 arrays of `Estimate.SHAPES`, `time_s` = the IMU sample's
  time, unit quaternions, `local_quat[0]` = `root_quat_cam` (up to sign), `root_pos_cam_m` =
  `joint_pos_cam_m[0]`, bone directions of `joint_pos_cam_m` those of the mean-shape skeleton
  under the returned rotations (median under 10 deg: positions and rotations are one pose),
  diagnostics in range; on the ideal session, the pelvis's up axis within 45 deg (median) of
  the truth's in the camera frame and the pelvis in front of the camera (z > 0) in 90 % of steps;
- finite outputs under fuzz: NaN / inf IMU samples (flagged valid or not), every sensor dropped
  for 1 s, camera frames with all-zero confidences, keypoints 1e6 px outside the image, NaN
  keypoints, no frames for 2 s, camera frames only (no usable IMU sample at all), and a rig
  without a camera (a ConfigError from `reset` is an accepted refusal); `imu_held` must flag every
  sensor whose sample was dropped or not finite, and `camera_used` must be False on a frame whose
  confidences are all zero;
- determinism: two fresh instances give the same outputs bit for bit (timings excepted), and an
  instance reset after another recording gives them too; returned arrays do not change after
  they are returned (no views of the estimator's state);
- causality: outputs up to step k are unchanged when every input after k is changed;
- no ground truth: while estimators run, `Recording`'s accessors (`__getitem__`, `observations`,
  `ground_truth`, `stream`) raise and are reported; estimators receive only stream items.

It returns nothing and raises one `EstimatorCheckError` listing every failed check.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
from typing import Callable

import numpy as np

from sim.body.anatomy import NUM_IMUS
from sim.body.skeleton import MEAN_OFFSETS_M, NUM_JOINTS, PARENTS
from sim.errors import ConfigError, TestbedError
from sim.frames import quat_multiply, quat_rotate, quat_to_matrix
from sim.recordings.stream import CameraFrame, ImuSample, RigInfo

from estimator.interface import Diagnostics, Estimate, Estimator
from estimator.run import Step, causal_steps

WALK_S = 3.0
CHECK_SEED = 20260


class EstimatorCheckError(TestbedError, AssertionError):
    """An estimator broke the contract of `estimator.interface`; the message lists every failed check."""

    def __init__(self, name: str, failures: list[str]):
        self.failures = list(failures)
        super().__init__(f"estimator '{name}' failed {len(failures)} check(s):\n" + "\n".join(f"  - {f}" for f in failures))


@dataclasses.dataclass(frozen=True)
class CheckSession:
    """A short session as the check uses it: the rig, the causal steps, and the truth it compares
    frames against (root orientation in the camera frame)."""

    name: str
    rig: RigInfo
    steps: tuple[Step, ...]
    true_root_quat_cam: np.ndarray


@functools.lru_cache(maxsize=1)
def check_sessions() -> tuple[CheckSession, CheckSession]:
    """(ideal, xsens) sessions of a 3 s walk, simulated once per process."""
    from sim.capture.session import SensorSetup, simulate
    from sim.frames import matrix_to_quat
    from sim.motions.procedural.library import make_clip
    from sim.world.camera import PinholeCamera
    from sim.world.scene import Scene

    walk = make_clip("walk", seed=CHECK_SEED % 1000, duration_s=WALK_S, speed_mps=1.0)
    camera = PinholeCamera(width=320, height=240, fov_deg=75, position_m=(1.7, 4.5, 1.4), look_at_m=(1.7, 0.0, 0.9),
                           fps=30.0, latency_s=0.05)
    out = []
    for name, imu, detector, seed in (("ideal", "ideal", "ideal", 1), ("xsens", "xsens", "mediapipe", 2)):
        rec = simulate(walk, SensorSetup(scene=Scene(cameras=(camera,)), imu=imu, detector=detector), seed=seed)
        stream = rec.stream()
        gt = rec.ground_truth()
        truth = matrix_to_quat(gt.camera_rotation_cam_to_world.T @ quat_to_matrix(gt.gt_root_quat))
        out.append(CheckSession(name, stream.rig, tuple(causal_steps(stream)), truth))
    return tuple(out)


# ---- guards ----------------------------------------------------------------------------------------

@contextlib.contextmanager
def _no_recording_access(violations: list[str]):
    """While estimators run, reading any Recording raises (and is reported)."""
    from sim.recordings.recording import Recording

    names = ("__getitem__", "observations", "ground_truth", "stream")
    saved = {n: Recording.__dict__[n] for n in names}

    def guard(n):
        def blocked(self, *a, **k):
            violations.append(f"Recording.{n} was called while the estimator ran (it may use only the stream items)")
            raise EstimatorCheckError("?", [violations[-1]])
        return blocked

    try:
        for n in names:
            setattr(Recording, n, guard(n))
        yield
    finally:
        for n, f in saved.items():
            setattr(Recording, n, f)


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float if np.asarray(a).dtype != bool else bool, copy=True)
    a.flags.writeable = False
    return a


# ---- fuzzed streams --------------------------------------------------------------------------------

def _imu(s: ImuSample, **kw) -> ImuSample:
    return dataclasses.replace(s, **{k: _frozen(v) if isinstance(v, np.ndarray) else v for k, v in kw.items()})


def _frame(f: CameraFrame, **kw) -> CameraFrame:
    return dataclasses.replace(f, **{k: _frozen(v) if isinstance(v, np.ndarray) else v for k, v in kw.items()})


def _fuzz_cases(steps: tuple[Step, ...], rig: RigInfo, rng: np.random.Generator) -> dict[str, tuple[RigInfo, list[Step]]]:
    T = len(steps)
    dt = 1.0 / rig.imu_rate_hz
    cases: dict[str, tuple[RigInfo, list[Step]]] = {}

    out = []
    for imu, frame in steps:
        if rng.random() < 0.15:
            s = rng.integers(NUM_IMUS)
            q, a, v = np.array(imu.orientation), np.array(imu.free_accel_mps2), np.array(imu.valid)
            q[s] = np.nan
            a[s] = np.inf if rng.random() < 0.5 else -np.inf
            v[s] = bool(rng.random() < 0.5)  # non-finite whether flagged valid or not
            imu = _imu(imu, orientation=q, free_accel_mps2=a, gyro_radps=np.where(np.arange(NUM_IMUS)[:, None] == s,
                                                                                     np.nan, imu.gyro_radps), valid=v)
        out.append((imu, frame))
    cases["nan_inf_imu"] = (rig, out)

    lo, hi = T // 3, T // 3 + int(round(1.0 / dt))
    out = []
    for k, (imu, frame) in enumerate(steps):
        if lo <= k < hi:
            last = steps[lo - 1][0]
            imu = _imu(imu, orientation=last.orientation, free_accel_mps2=last.free_accel_mps2, accel_mps2=last.accel_mps2,
                       gyro_radps=last.gyro_radps, mag_ut=last.mag_ut, valid=np.zeros(NUM_IMUS, bool))
        out.append((imu, frame))
    cases["all_sensors_dropped_1s"] = (rig, out)

    cases["zero_confidences"] = (rig, [(imu, None if f is None else _frame(f, confidence=np.zeros_like(f.confidence),
                                                                           detected=False))
                                       for imu, f in steps])
    cases["keypoints_1e6_px_outside"] = (rig, [(imu, None if f is None else _frame(
        f, keypoints_px=np.asarray(f.keypoints_px) + 1e6, confidence=np.ones_like(f.confidence)))
        for imu, f in steps])
    cases["nan_keypoints"] = (rig, [(imu, None if f is None or k % 2 else _frame(
        f, keypoints_px=np.full_like(f.keypoints_px, np.nan), confidence=np.full_like(f.confidence, np.nan)))
        for k, (imu, f) in enumerate(steps)])
    lo, hi = T // 4, T // 4 + int(round(2.0 / dt))
    cases["no_frames_2s"] = (rig, [(imu, None if lo <= k < hi else f) for k, (imu, f) in enumerate(steps)])
    nan6 = np.full((NUM_IMUS, 3), np.nan)
    cases["camera_only"] = (rig, [(_imu(imu, orientation=np.full((NUM_IMUS, 4), np.nan), free_accel_mps2=nan6,
                                        accel_mps2=nan6, gyro_radps=nan6, mag_ut=nan6, valid=np.zeros(NUM_IMUS, bool)), f)
                                  for imu, f in steps])
    cases["rig_without_camera"] = (dataclasses.replace(rig, camera=None, imu_global_to_camera=None),
                                   [(imu, None) for imu, _ in steps])
    return cases


def _future_changed(steps: tuple[Step, ...], cut: int, rng: np.random.Generator) -> list[Step]:
    """The same steps up to `cut`, every input after it changed (orientations turned, accelerations
    and rates perturbed, keypoints moved)."""
    turn = quat_to_matrix(np.array([0.9, 0.3, -0.2, 0.25]) / np.linalg.norm([0.9, 0.3, -0.2, 0.25]))
    from sim.frames import matrix_to_quat

    q_turn = matrix_to_quat(turn)
    out = list(steps[:cut])
    for imu, f in steps[cut:]:
        imu = _imu(imu, orientation=quat_multiply(q_turn, imu.orientation),
                   free_accel_mps2=np.asarray(imu.free_accel_mps2) + rng.normal(0, 2.0, (NUM_IMUS, 3)),
                   gyro_radps=np.asarray(imu.gyro_radps) + rng.normal(0, 1.0, (NUM_IMUS, 3)))
        if f is not None:
            f = _frame(f, keypoints_px=np.asarray(f.keypoints_px) + rng.normal(0, 30.0, 2))
        out.append((imu, f))
    return out


# ---- validation of one run -------------------------------------------------------------------------

def _angle_deg(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    d = np.clip(np.abs(np.sum(q1 * q2, axis=-1)), 0.0, 1.0)
    return np.degrees(2.0 * np.arccos(d))


def _up_axis_angle_deg(q_est: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """Angle between the pelvis's up axes (body +z) of two body -> camera rotations. The frame test
    reads the up axis only: a wrong frame (IMU global z-up, world) tilts it by ~90 deg, while the
    facing of a person seen side-on is a depth question that a camera-only estimator may get
    wrong in a legitimate way (vision_only: 97-124 deg median root error, up axis within ~25)."""
    up_est = quat_rotate(np.asarray(q_est, float), np.array([0.0, 0.0, 1.0]))
    up_true = quat_rotate(np.asarray(q_true, float), np.array([0.0, 0.0, 1.0]))
    return np.degrees(np.arccos(np.clip(np.sum(up_est * up_true, axis=-1), -1.0, 1.0)))


def _global_quats(local: np.ndarray) -> np.ndarray:
    g = np.empty_like(local)
    g[:, 0] = local[:, 0]
    for j in range(1, NUM_JOINTS):
        g[:, j] = quat_multiply(g[:, PARENTS[j]], local[:, j])
    return g


def _validate(case: str, steps: list[Step], out: list, problems: list[str]) -> dict | None:
    """Append the contract's violations in one run to `problems`; the stacked arrays if the
    estimates had the right types and shapes (for the later checks), else None."""
    first: dict[str, tuple[int, str]] = {}
    count: dict[str, int] = {}

    def bad(kind: str, k: int, detail: str) -> None:
        count[kind] = count.get(kind, 0) + 1
        first.setdefault(kind, (k, detail))

    fields = dict(Estimate.SHAPES)
    for k, ((imu, frame), e) in enumerate(zip(steps, out)):
        if not isinstance(e, Estimate):
            bad("type", k, f"step returned {type(e).__name__}, not an Estimate")
            continue
        if not isinstance(e.time_s, (float, np.floating)) or e.time_s != imu.time_s:
            bad("time_s", k, f"time_s={e.time_s!r}, the IMU sample's time is {imu.time_s!r}")
        for name, shape in fields.items():
            a = getattr(e, name)
            if not isinstance(a, np.ndarray) or a.shape != shape or a.dtype != np.float64:
                bad(f"shape:{name}", k, f"{name} is {type(a).__name__} {getattr(a, 'shape', '')} "
                                        f"{getattr(a, 'dtype', '')}, expected float64 {shape}")
            elif not np.isfinite(a).all():
                bad(f"finite:{name}", k, f"{name} holds NaN or inf")
        d = e.diagnostics
        if not isinstance(d, Diagnostics):
            bad("diagnostics", k, f"diagnostics is {type(d).__name__}, not a Diagnostics")
            continue
        for name in ("sigma", "branch_weight_vision"):
            v = getattr(d, name)
            if not (isinstance(v, (float, int, np.floating, np.integer)) and 0.0 <= v <= 1.0):
                bad(f"diag:{name}", k, f"diagnostics.{name}={v!r} is not a number in [0, 1]")
        cp = np.asarray(d.contact_prob)
        if cp.shape != (2,) or not (np.isfinite(cp).all() and (cp >= 0).all() and (cp <= 1).all()):
            bad("diag:contact_prob", k, f"diagnostics.contact_prob={d.contact_prob!r}: expected 2 values in [0, 1]")
        held = np.asarray(d.imu_held)
        if held.shape != (NUM_IMUS,) or held.dtype != bool:
            bad("diag:imu_held", k, f"diagnostics.imu_held={d.imu_held!r}: expected {NUM_IMUS} bools")
        else:
            with np.errstate(invalid="ignore"):
                unusable = ~np.asarray(imu.valid, bool) | ~np.isfinite(imu.orientation).all(-1) \
                    | ~np.isfinite(imu.free_accel_mps2).all(-1)
            if (unusable & ~held).any():
                bad("diag:imu_held_flags", k, f"sensors {np.flatnonzero(unusable & ~held).tolist()} had a dropped or "
                                              "non-finite sample but imu_held does not flag them")
        for name in ("feedback_p1", "feedback_t3", "camera_used"):
            if not isinstance(getattr(d, name), (bool, np.bool_)):
                bad(f"diag:{name}", k, f"diagnostics.{name}={getattr(d, name)!r} is not a bool")
        if not (isinstance(d.step_time_s, (float, int, np.floating)) and np.isfinite(d.step_time_s) and d.step_time_s >= 0):
            bad("diag:step_time_s", k, f"diagnostics.step_time_s={d.step_time_s!r}")
        if not isinstance(d.extra, dict):
            bad("diag:extra", k, f"diagnostics.extra is {type(d.extra).__name__}, not a dict")
        if frame is not None and d.camera_used:
            conf = np.nan_to_num(np.asarray(frame.confidence, float), nan=0.0)
            if not (conf > 0).any():
                bad("diag:camera_used", k, "camera_used is True on a frame whose confidences are all zero")
    stacked = None
    if not any(kind.startswith(("type", "shape:", "finite:", "diagnostics")) for kind in first):
        stacked = {name: np.stack([getattr(e, name) for e in out]) for name in fields}
        lq, rq = stacked["local_quat"], stacked["root_quat_cam"]
        norm_err = max(np.abs(np.linalg.norm(lq, axis=-1) - 1).max(), np.abs(np.linalg.norm(rq, axis=-1) - 1).max())
        if norm_err > 1e-6:
            bad("unit_quat", int(np.argmax(np.abs(np.linalg.norm(lq, axis=-1) - 1).max(-1))),
                f"quaternions are not unit (largest |norm - 1| {norm_err:.2g})")
        else:
            ang = _angle_deg(lq[:, 0], rq)
            if ang.max() > 1e-3:
                bad("root_quat", int(np.argmax(ang)), f"local_quat[0] differs from root_quat_cam by {ang.max():.3g} deg")
            pos_err = np.linalg.norm(stacked["joint_pos_cam_m"][:, 0] - stacked["root_pos_cam_m"], axis=-1)
            if pos_err.max() > 1e-6:
                bad("root_pos", int(np.argmax(pos_err)), f"joint_pos_cam_m[0] differs from root_pos_cam_m by {pos_err.max():.3g} m")
            g = _global_quats(lq)
            bones = stacked["joint_pos_cam_m"][:, 1:] - stacked["joint_pos_cam_m"][:, list(PARENTS[1:])]
            model = quat_rotate(g[:, list(PARENTS[1:])], MEAN_OFFSETS_M[1:])
            cos = np.sum(bones * model, -1) / np.maximum(np.linalg.norm(bones, axis=-1) * np.linalg.norm(model, axis=-1), 1e-12)
            off = np.degrees(np.arccos(np.clip(cos, -1, 1)))
            if np.median(off) > 10.0:
                bad("pose_consistency", 0, f"bone directions of joint_pos_cam_m are {np.median(off):.1f} deg (median) "
                                           "from the returned rotations applied to the skeleton")
    for kind, (k, detail) in first.items():
        n = count[kind]
        problems.append(f"{case}: {detail} (step {k}{f', and {n - 1} more' if n > 1 else ''})")
    return stacked


# ---- the check ---------------------------------------------------------------------------------------

def _run(est: Estimator, rig: RigInfo, steps: list[Step]) -> list[tuple[object, dict | None]]:
    """reset, then step through `steps`; each estimate with a copy of its arrays taken on return."""
    est.reset(rig)
    out = []
    for imu, frame in steps:
        e = est.step(imu, frame)
        snap = {n: np.array(getattr(e, n), copy=True) for n in Estimate.SHAPES} if isinstance(e, Estimate) else None
        out.append((e, snap))
    return out


def _changed_after_return(out: list[tuple[object, dict | None]]) -> int | None:
    for k, (e, snap) in enumerate(out):
        if snap is not None and any(not np.array_equal(getattr(e, n), v, equal_nan=True) for n, v in snap.items()):
            return k
    return None


def _factory(factory) -> tuple[str, Callable[[], Estimator]]:
    if isinstance(factory, str):
        from estimator.registry import make

        return factory, lambda: make(factory)
    if not callable(factory):
        raise ConfigError(f"check_estimator: give a registered name, an Estimator class or a factory, not {factory!r}")
    return getattr(factory, "__name__", repr(factory)), factory


def _equal(x, y) -> bool:
    """Bit-for-bit equality of two outputs (NaN equal to NaN: non-finite outputs are reported
    once, by the finiteness check)."""
    try:
        x, y = np.asarray(x), np.asarray(y)
        if x.dtype.kind in "fc" and y.dtype.kind in "fc":
            return np.array_equal(x, y, equal_nan=True)
        return np.array_equal(x, y)
    except Exception:  # noqa: BLE001 - values that cannot be compared are not equal
        return False


def _same(a: list, b: list) -> str | None:
    """Where two runs' estimates differ (timings excepted), or None. Estimates of the wrong type
    are left to `_validate`."""
    for k, (x, y) in enumerate(zip(a, b)):
        if not (isinstance(x, Estimate) and isinstance(y, Estimate)):
            continue
        for name in ("time_s", *Estimate.SHAPES):
            if not _equal(getattr(x, name), getattr(y, name)):
                return f"step {k}: {name}"
        dx, dy = x.diagnostics, y.diagnostics
        if not (isinstance(dx, Diagnostics) and isinstance(dy, Diagnostics)):
            continue
        for f in dataclasses.fields(Diagnostics):
            if f.name in ("step_time_s", "extra"):
                continue
            if not _equal(getattr(dx, f.name), getattr(dy, f.name)):
                return f"step {k}: diagnostics.{f.name}"
        if not (isinstance(dx.extra, dict) and isinstance(dy.extra, dict)):
            continue
        ex = {n: v for n, v in dx.extra.items() if not str(n).endswith("time_s")}
        ey = {n: v for n, v in dy.extra.items() if not str(n).endswith("time_s")}
        if ex.keys() != ey.keys() or any(not _equal(ex[n], ey[n]) for n in ex):
            return f"step {k}: diagnostics.extra"
    return None if len(a) == len(b) else "number of estimates"


def check_estimator(factory: str | Callable[[], Estimator]) -> None:
    """Check an estimator (a registered name, an Estimator subclass, or a factory called with no
    arguments) against the contract; raise `EstimatorCheckError` listing every failed check."""
    name, make_one = _factory(factory)
    failures: list[str] = []
    violations: list[str] = []
    ideal, xsens = check_sessions()
    rng = np.random.default_rng(CHECK_SEED)

    def run(case: str, rig: RigInfo, steps, est: Estimator | None = None) -> list | None:
        try:
            est = est if est is not None else make_one()
            if not isinstance(est, Estimator):
                failures.append(f"{case}: the factory returned a {type(est).__name__}, not an Estimator")
                return None
            with _no_recording_access(violations):
                out = _run(est, rig, list(steps))
            if (k := _changed_after_return(out)) is not None:
                failures.append(f"{case}: the arrays of the estimate of step {k} changed after it was returned "
                                "(return copies, not views of the estimator's state)")
            return [e for e, _ in out]
        except EstimatorCheckError:
            return None
        except Exception as exc:  # noqa: BLE001 - every failure is reported, not raised one by one
            if case == "rig_without_camera" and isinstance(exc, ConfigError):
                return []  # refusing a rig without a camera by name is allowed
            failures.append(f"{case}: raised {type(exc).__name__}: {exc}")
            return None

    try:
        reused = make_one()
    except Exception as exc:  # noqa: BLE001
        raise EstimatorCheckError(name, [f"construction: raised {type(exc).__name__}: {exc}"]) from exc
    out_ideal = run("ideal", ideal.rig, ideal.steps, reused)
    if out_ideal is not None:
        stacked = _validate("ideal", list(ideal.steps), out_ideal, failures)
        if stacked is not None:
            err = _up_axis_angle_deg(stacked["root_quat_cam"], ideal.true_root_quat_cam)
            if np.median(err) > 45.0:
                failures.append(f"ideal: the pelvis's up axis is {np.median(err):.0f} deg (median) from the truth's in "
                                "the camera frame (OpenCV: x right, y down, z forward); is it in another frame?")
            ahead = np.mean(stacked["root_pos_cam_m"][:, 2] > 0)
            if ahead < 0.9:
                failures.append(f"ideal: the pelvis is in front of the camera (z > 0) in only {100 * ahead:.0f} % of steps")
    out_x = run("xsens", xsens.rig, xsens.steps)
    if out_x is not None:
        _validate("xsens", list(xsens.steps), out_x, failures)
        again = run("determinism", xsens.rig, xsens.steps)
        if again is not None and (where := _same(out_x, again)):
            failures.append(f"determinism: two fresh instances differ at {where}")
        if out_ideal is not None:
            after = run("reset", xsens.rig, xsens.steps, reused)
            if after is not None and (where := _same(out_x, after)):
                failures.append(f"reset: an instance reset after another recording differs from a fresh one at {where}")
        cut = len(xsens.steps) // 2
        changed = run("causality", xsens.rig, _future_changed(xsens.steps, cut, rng))
        if changed is not None and (where := _same(out_x[:cut], changed[:cut])):
            failures.append(f"causality: changing the inputs after step {cut} changed the output at {where}")
    for case, (rig, steps) in _fuzz_cases(xsens.steps, xsens.rig, rng).items():
        out = run(case, rig, steps)
        if out:
            _validate(case, steps, out, failures)
    failures.extend(sorted(set(violations)))
    if failures:
        raise EstimatorCheckError(name, failures)
