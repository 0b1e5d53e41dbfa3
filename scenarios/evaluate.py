"""Scores of estimators pooled over many simulated sessions, for the comparisons of docs/RESULTS.md.

A single session has few frames of each phase (a second unseen, two seconds after a re-entry), so
the comparisons pool frames over sessions: per estimator, metric and phase the sum of the per-frame
errors and their count (`Pool`), added session by session and divided at the end (a frame-weighted
mean, as `scenarios.metrics.score` takes within one session). Sessions come from a dataset spec's
split (`sim.datasets.sampling.sample_session`: the test splits draw motion seeds and files apart
from training) or from a session spec with several seeds; one Ray task per session
(`scenarios.suite.parallel_map`), every estimator run on the same recording through its causal
stream (`estimator.run_estimator`), scored with `scenarios.metrics` against the truth it never saw.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from sim.errors import ConfigError, TestbedError

POOLED_METRICS = ("mpjpe_mm", "pa_mpjpe_mm", "te_cm", "jitter_mps3")


@dataclass
class Pool:
    """Sums and counts of per-frame errors: estimator -> metric -> phase -> value; `sessions`
    scored, `steps` run per estimator and their wall `seconds`."""

    sums: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    sessions: int = 0
    steps: dict = field(default_factory=dict)
    seconds: dict = field(default_factory=dict)
    reentries: int = 0

    def add(self, other: "Pool") -> "Pool":
        for est, metrics in other.sums.items():
            for metric, phases in metrics.items():
                for phase, value in phases.items():
                    s = self.sums.setdefault(est, {}).setdefault(metric, {})
                    c = self.counts.setdefault(est, {}).setdefault(metric, {})
                    s[phase] = s.get(phase, 0.0) + value
                    c[phase] = c.get(phase, 0) + other.counts[est][metric][phase]
        for est in other.steps:
            self.steps[est] = self.steps.get(est, 0) + other.steps[est]
            self.seconds[est] = self.seconds.get(est, 0.0) + other.seconds[est]
        self.sessions += other.sessions
        self.reentries += other.reentries
        return self

    def mean(self, estimator: str, metric: str, phase: str) -> float | None:
        """The frame-weighted mean; None where no frame of that phase holds a value."""
        n = self.counts.get(estimator, {}).get(metric, {}).get(phase, 0)
        return self.sums[estimator][metric][phase] / n if n else None

    def frames(self, phase: str, estimator: str | None = None, metric: str = "mpjpe_mm") -> int:
        est = estimator or next(iter(self.counts), None)
        return int(self.counts.get(est, {}).get(metric, {}).get(phase, 0)) if est else 0

    def to_dict(self) -> dict:
        return {"sums": self.sums, "counts": self.counts, "sessions": self.sessions, "steps": self.steps,
                "seconds": self.seconds, "reentries": self.reentries}

    @staticmethod
    def from_dict(data: dict) -> "Pool":
        return Pool(**data)


def score_recording(recording, estimators: Sequence[str], metrics: Sequence[str] = POOLED_METRICS) -> Pool:
    """One session's Pool: every estimator (a registered name, shipped weights) run on `recording`."""
    import estimator as estimators_api
    from scenarios.metrics import camera_truth, frame_errors, imu_phases, phase_masks, reentries

    truth = camera_truth(recording)
    if truth.cam_phase is None:
        raise ConfigError("score_recording: the recording has no camera; pooled scores need camera phases")
    phase = imu_phases(truth.time_s, truth.cam_time_s, truth.cam_phase)
    masks = phase_masks(truth.time_s, phase)
    pool = Pool(sessions=1, reentries=len(reentries(phase)))
    for name in estimators:
        t0 = time.perf_counter()
        est = estimators_api.run_estimator(estimators_api.make(name), recording)
        pool.seconds[name] = time.perf_counter() - t0
        pool.steps[name] = len(est)
        errors = frame_errors(est, truth)
        for metric in metrics:
            v = errors.values[metric]
            ok = np.isfinite(v)
            for p, mask in masks.items():
                sel = mask & ok
                if sel.any():
                    pool.sums.setdefault(name, {}).setdefault(metric, {})[p] = float(v[sel].sum())
                    pool.counts.setdefault(name, {}).setdefault(metric, {})[p] = int(sel.sum())
    return pool


def _dataset_session(spec_path: str, split: str, index: int, estimators: Sequence[str]) -> dict:
    from sim.capture.session import simulate_spec
    from sim.datasets.sampling import sample_session
    from sim.datasets.spec import load_dataset_spec

    session, motion = sample_session(load_dataset_spec(spec_path), split, index)
    return score_recording(simulate_spec(session, motion=motion), estimators).to_dict()


def _spec_session(session_dict: dict, seed: int, estimators: Sequence[str]) -> dict:
    from sim.capture.session import simulate_spec
    from sim.capture.spec import SessionSpec

    return score_recording(simulate_spec(SessionSpec.from_dict(session_dict).with_seed(seed)), estimators).to_dict()


def _run(fn, items: list[tuple], workers: int | None, progress: str | None) -> Pool:
    """Pool of fn(*item) over the items: Ray tasks with `workers` > 1 (scenarios.suite.parallel_map),
    else in this process."""
    from scenarios.suite import parallel_map

    pool = Pool()
    for out in parallel_map(fn, items, workers=workers or 1, progress=progress is not None, desc=progress or ""):
        if "sums" not in out:  # a Ray worker that died: parallel_map's error form
            raise TestbedError(f"evaluation: a worker failed: {out.get('error')}")
        pool.add(Pool.from_dict(out))
    return pool


def evaluate_dataset(spec_path: str | Path, split: str, estimators: Sequence[str], count: int | None = None,
                     workers: int | None = None, progress: str | None = None) -> Pool:
    """Pool over the first `count` sessions (None: all) of a dataset spec's split."""
    from sim.datasets.spec import load_dataset_spec

    spec = load_dataset_spec(spec_path)
    available = int(spec.splits.get(split, 0))
    n = available if count is None else min(int(count), available)
    if n < 1:
        raise ConfigError(f"evaluate_dataset: {spec_path}: split '{split}' has no sessions")
    return _run(_dataset_session, [(str(spec_path), split, i, tuple(estimators)) for i in range(n)], workers, progress)


def evaluate_spec(session, seeds: Sequence[int], estimators: Sequence[str], workers: int | None = None,
                  progress: str | None = None) -> Pool:
    """Pool over one session spec (a SessionSpec) simulated with each of `seeds`."""
    data = session.to_dict()
    return _run(_spec_session, [(data, int(s), tuple(estimators)) for s in seeds], workers, progress)
