"""Run a scenario: simulate its session, run each estimator on the causal stream, score, judge.

    result = run_scenario(registry.get("occlusion_walk"), estimators=["imu_segments"], seed=3)
    print(format_table(result))                  # scenarios.report
    result.passed                                # no required criterion failed

The estimators see the recording's causal stream only (`estimator.run.run_estimator`); the scores
read the ground truth afterwards (`scenarios.metrics`, the camera-frame truth made once per
recording). One estimator that cannot be made, raises, or returns malformed output (wrong shapes,
non-finite values, steps off the IMU clock) is a failed run of that estimator, named with what
went wrong and where; the others are still scored, and every criterion on the failed one is "fail".
Everything is drawn from the session seed, so the same scenario and seed give the same numbers.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np

from sim.errors import ConfigError
from scenarios import metrics

if TYPE_CHECKING:  # engineer A's types; imported where used so this module loads on its own
    from estimator.run import EstimateSequence
    from scenarios.spec import Criterion, Scenario
    from sim.recordings.recording import Recording

RECOVERY_METRIC = "recovery_s"  # a criterion on the re-entry recovery time (the worst re-entry)
VERDICTS = ("pass", "acceptable", "fail", "n/a")
QUAT_NORM_TOLERANCE = 1e-3  # |q| - 1 beyond this is malformed output (float32 rounding is ~1e-7)


@dataclass
class EstimatorRun:
    """One estimator's run on the scenario's recording: its estimates and scores, or the error
    that made it a failed run (`estimate`, `scores`, `errors` None then)."""

    name: str
    estimate: "EstimateSequence | None"
    scores: "metrics.Scores | None"
    errors: "metrics.FrameErrors | None"  # per-frame errors, for plots over time
    error: str | None  # "ValueError: ... at step 123 (t=2.050 s)"
    seconds: float  # wall time: making the estimator, running it and scoring it

    @property
    def ok(self) -> bool:
        return self.error is None

    def to_dict(self) -> dict:
        return {"name": self.name, "ok": self.ok, "error": self.error, "seconds": round(self.seconds, 3),
                "scores": None if self.scores is None else self.scores.to_dict()}


@dataclass
class ScenarioResult:
    """What `run_scenario` made: the recording, the runs by estimator name (in run order) and the
    verdict of each criterion (criterion, measured value, verdict)."""

    scenario: "Scenario"
    seed: int
    recording: "Recording"
    runs: dict[str, EstimatorRun]
    verdicts: list[tuple["Criterion", float | None, str]]
    simulate_s: float = 0.0  # wall time of the simulation (each run's own is in its `seconds`)

    @property
    def passed(self) -> bool:
        """No required criterion "fail" and no failed run of an estimator a required criterion names
        ("acceptable" does not fail a run; "n/a": the phase is absent or the estimator not run)."""
        if any(c.required and v == "fail" for c, _, v in self.verdicts):
            return False
        named = {c.estimator for c in self.scenario.criteria if c.required}
        return not any(not r.ok for n, r in self.runs.items() if n in named)

    def metric(self, estimator: str, metric: str, phase: str) -> float | None:
        """The measured value of `metric` in `phase` for `estimator`; None when it was not run, its
        run failed or the phase has no frames with a value. `recovery_s`: the longest re-entry
        recovery time (inf if one never recovered; None without a re-entry)."""
        run = self.runs.get(estimator)
        if run is None or run.scores is None:
            return None
        if metric == RECOVERY_METRIC:
            rec = run.scores.recovery_s
            if not rec:
                return None
            return math.inf if any(r is None for r in rec) else float(max(rec))
        return run.scores.values.get(metric, {}).get(phase)

    @property
    def imu_phase(self) -> np.ndarray:
        """(T,) phase code of each IMU frame (`metrics.imu_phases`; NO_EXPOSURE before the first exposure)."""
        return imu_phase(self.recording)

    def to_dict(self) -> dict:
        """report.json's content (finite numbers only: a value that is not is null, with its text)."""
        rec = self.recording
        phase = self.imu_phase
        masks = metrics.phase_masks(np.asarray(rec["time_s"], float), phase)
        streams = rec.streams
        return {
            "scenario": self.scenario.to_dict(),
            "scenario_file": None if self.scenario.source is None else str(self.scenario.source),
            "seed": int(self.seed),
            "passed": bool(self.passed),
            "recording": {
                "imu_frames": int(rec.num_frames),
                "duration_s": float(rec["time_s"][-1] - rec["time_s"][0]) if rec.num_frames else 0.0,
                "camera_frames": int(len(streams["cam_time_s"])) if "cam_time_s" in streams else 0,
                "phase_frames": {p: int(m.sum()) for p, m in masks.items() if m.any()},
                "simulate_s": round(self.simulate_s, 3),
            },
            "estimators": {name: run.to_dict() for name, run in self.runs.items()},
            "verdicts": [verdict_dict(c, value, v) for c, value, v in self.verdicts],
            "summary": {v: sum(1 for _, _, x in self.verdicts if x == v) for v in VERDICTS},
        }


def verdict_dict(c: "Criterion", value: float | None, verdict: str) -> dict:
    """One verdict as JSON-ready data (`value` null unless finite; `measured` its text)."""
    finite = value is not None and math.isfinite(value)
    return {"label": c.label, "estimator": c.estimator, "metric": c.metric, "phase": c.phase,
            "pass_max": float(c.pass_max), "acceptable_max": float(c.acceptable_max), "required": bool(c.required),
            "value": float(value) if finite else None, "measured": measured_text(value), "verdict": verdict}


def measured_text(value: float | None) -> str:
    """How a measured value is shown: "-" for none, "never" for an unrecovered re-entry."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if math.isinf(value):
        return "never"
    return f"{value:.1f}" if abs(value) >= 10 else f"{value:.2f}"


def imu_phase(recording) -> np.ndarray:
    """(T,) phase code of each IMU frame of `recording` (metrics.imu_phases on its camera labels)."""
    time_s = np.asarray(recording["time_s"], float)
    gt = recording.ground_truth()
    if gt.cam_phase is None or "cam_time_s" not in recording.streams:
        return np.full(len(time_s), metrics.NO_EXPOSURE)
    return metrics.imu_phases(time_s, np.asarray(recording.streams["cam_time_s"], float), gt.cam_phase)


# ----------------------------------------------------------------------------------- running

class _StepFailure(Exception):
    """Raised inside a run to stop it at a malformed step; carries the message to report."""


def _watched(est, bar):
    """`est` wrapped for one run so that run_estimator drives it as any estimator: counts steps (an
    exception names its step and time), checks each step's output type and shapes (malformed
    output is caught at its step), and ticks the progress bar `bar` (or None)."""
    from estimator.interface import Estimate, Estimator

    shapes = Estimate.SHAPES

    class Watched(Estimator):
        def __init__(self) -> None:
            self.name = getattr(est, "name", "") or type(est).__name__
            self.where = "reading the stream"
            self.steps = 0

        def reset(self, rig) -> None:
            self.where = "reset"
            est.reset(rig)
            self.where = "after reset"

        def step(self, imu, frame):
            self.where = f"step {self.steps} (t={imu.time_s:.3f} s)"
            out = est.step(imu, frame)
            if not isinstance(out, Estimate):
                raise _StepFailure(f"returned a {type(out).__name__}, not an estimator.interface.Estimate, "
                                   f"at {self.where}")
            for key, shape in shapes.items():
                got = np.shape(getattr(out, key))
                if got != shape:
                    raise _StepFailure(f"{key} has shape {got}, expected {shape}, at {self.where}")
            self.steps += 1
            if bar is not None:
                bar.update(1)
            return out

    return Watched()


def check_sequence(seq, time_s: np.ndarray) -> str | None:
    """What is wrong with an EstimateSequence on a recording's IMU clock `time_s` (None: nothing):
    the step count, the shapes, non-finite values, quaternions that are not unit (the first bad
    step named), steps off the clock."""
    T = len(time_s)
    if len(seq.time_s) != T:
        return f"{len(seq.time_s)} estimates for {T} IMU frames"
    for key, tail in (("local_quat", (24, 4)), ("root_quat_cam", (4,)), ("root_pos_cam_m", (3,)),
                      ("joint_pos_cam_m", (24, 3))):
        arr = np.asarray(getattr(seq, key))
        if arr.shape != (T,) + tail:
            return f"{key} has shape {arr.shape}, expected {(T,) + tail}"
        bad = ~np.isfinite(arr.reshape(T, -1)).all(axis=1)
        if bad.any():
            k = int(np.argmax(bad))
            return f"non-finite {key} at step {k} (t={time_s[k]:.3f} s; {int(bad.sum())} steps in all)"
    for key in ("local_quat", "root_quat_cam"):  # unit quaternions (w, x, y, z), as the interface says
        norm = np.linalg.norm(np.asarray(getattr(seq, key), float), axis=-1).reshape(T, -1)
        bad = (np.abs(norm - 1.0) > QUAT_NORM_TOLERANCE).any(axis=1)
        if bad.any():
            k = int(np.argmax(bad))
            worst = float(norm[k][np.argmax(np.abs(norm[k] - 1.0))])
            return f"{key} at step {k} (t={time_s[k]:.3f} s) is not a unit quaternion (norm {worst:.4g})"
    off = np.abs(np.asarray(seq.time_s, float) - time_s) > 1e-6
    if off.any():
        k = int(np.argmax(off))
        return f"time_s {float(seq.time_s[k])!r} at step {k} is not the IMU frame's time {time_s[k]:.6f} s"
    return None


def _run_one(name: str, recording, truth: "metrics.CameraTruth", progress: bool) -> EstimatorRun:
    """Make, run and score one estimator; any failure becomes the run's `error`."""
    import estimator as estimators

    start = time.perf_counter()
    T = int(recording.num_frames)
    time_s = np.asarray(recording["time_s"], float)

    def failed(message: str) -> EstimatorRun:
        return EstimatorRun(name, None, None, None, message, time.perf_counter() - start)

    try:
        est = estimators.make(name)
    except Exception as exc:  # noqa: BLE001 - any failure to make it is that estimator's failed run
        return failed(f"{type(exc).__name__}: {exc} (making the estimator)")
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=T, desc=name, unit="step", leave=True, dynamic_ncols=True)
    watched = _watched(est, bar)
    try:
        seq = estimators.run_estimator(watched, recording)
    except _StepFailure as exc:
        return failed(f"MalformedOutput: {exc}")
    except Exception as exc:  # noqa: BLE001 - an estimator that raises is a failed run, not a crash
        where = "stacking the estimates" if watched.steps == T else watched.where
        return failed(f"{type(exc).__name__}: {exc} at {where}")
    finally:
        if bar is not None:
            bar.close()
    seq = _renamed(seq, name)
    problem = check_sequence(seq, time_s)
    if problem is not None:
        return failed(f"MalformedOutput: {problem}")
    try:
        scores = metrics.score(seq, recording, truth=truth)
        errors = metrics.frame_errors(seq, truth)
    except Exception as exc:  # noqa: BLE001 - e.g. a degenerate estimate the metrics cannot take
        return failed(f"{type(exc).__name__}: {exc} (scoring)")
    return EstimatorRun(name, seq, scores, errors, None, time.perf_counter() - start)


def _renamed(seq, name: str):
    """The sequence under the registered name (the wrapper's class name must not leak into scores)."""
    import dataclasses

    return seq if seq.name == name else dataclasses.replace(seq, name=name)


def judge(result: ScenarioResult) -> list[tuple["Criterion", float | None, str]]:
    """Each criterion of the result's scenario as (criterion, value, verdict): "fail" on an
    estimator whose run failed, "n/a" on one that was not run or where the phase is absent, else
    `Criterion.judge` of the measured value."""
    out = []
    for c in result.scenario.criteria:
        run = result.runs.get(c.estimator)
        if run is None:
            out.append((c, None, "n/a"))
        elif not run.ok:
            out.append((c, None, "fail"))
        else:
            value = result.metric(c.estimator, c.metric, c.phase)
            out.append((c, value, c.judge(value)))
    return out


def run_scenario(scenario: "Scenario", estimators: Sequence[str] | None = None, seed: int | None = None,
                 progress: bool = False) -> ScenarioResult:
    """Simulate `scenario`'s session (with `seed` as the session seed, else the scenario's), run
    `estimators` (default: the scenario's) on its causal stream in order (torch on one thread, so
    the numbers are the same on any machine and in the suite's workers), score and judge."""
    from sim.capture.session import simulate_spec

    if isinstance(estimators, str):
        raise ConfigError(f"run_scenario: estimators={estimators!r}: give a list of names")
    names = list(scenario.estimators if estimators is None else estimators)
    if len(set(names)) != len(names):
        raise ConfigError(f"run_scenario: estimators {names}: a name is given twice")
    if seed is not None:
        scenario = scenario.with_seed(seed)
    t0 = time.perf_counter()
    recording = simulate_spec(scenario.session)
    simulate_s = time.perf_counter() - t0
    truth = metrics.camera_truth(recording)
    import torch

    threads = torch.get_num_threads()
    try:  # one intra-op thread: the numbers do not depend on the machine's cores (as in the suite's workers)
        torch.set_num_threads(1)
        runs = {name: _run_one(name, recording, truth, progress) for name in names}
    finally:
        torch.set_num_threads(threads)
    result = ScenarioResult(scenario, int(scenario.session.seed), recording, runs, [], simulate_s)
    result.verdicts = judge(result)
    return result


# The report side (scenarios.report) is part of this API: `from scenarios.runner import write_report`.
from scenarios.report import check_out_dir, format_table, write_report  # noqa: E402,F401
