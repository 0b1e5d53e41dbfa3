"""Simulate built-in scenarios and print what their criteria are set from: the camera phase
timeline of each recording (do the intended phases occur?) and, with --estimators, the value of
every metric@phase the scenario's criteria name, per estimator (the thresholds in
scenarios/builtin/*.yaml are set at about 1.25x / 2x of robustcap's figures printed here).

    .venv/bin/python scripts/measure_scenarios.py --phases-only            # timelines, no estimators
    .venv/bin/python scripts/measure_scenarios.py occlusion_walk --estimators robustcap
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from scenarios import registry  # noqa: E402
from scenarios.spec import RECOVERY_METRIC  # noqa: E402
from sim.errors import TestbedError  # noqa: E402
from sim.sensors.labels import PHASES  # noqa: E402


def timeline(recording) -> str:
    """Runs of the camera phase label: "0.0-3.2 visible, 3.2-5.0 partly_occluded, ..."."""
    t = np.asarray(recording.streams["cam_time_s"], float)
    p = np.asarray(recording.streams["cam_phase"], int)
    if len(t) == 0:
        return "no camera frames"
    cuts = np.flatnonzero(np.diff(p)) + 1
    starts = np.concatenate([[0], cuts])
    ends = np.concatenate([cuts, [len(p)]])
    runs = [f"{t[a]:.1f}-{t[b - 1]:.1f} {PHASES[p[a]]}" for a, b in zip(starts, ends) if b - a >= 3]
    return ", ".join(runs)


def criterion_value(scores, metric: str, phase: str) -> float | None:
    """What a criterion is judged on: the metric's mean over the phase, or for recovery_s the
    longest re-entry recovery (inf when a re-entry was never recovered from)."""
    if metric == RECOVERY_METRIC:
        if not scores.recovery_s:
            return None
        return max(math.inf if r is None else r for r in scores.recovery_s)
    return scores.values.get(metric, {}).get(phase)


def weights_note() -> str:
    """Which trained weights the figures come from (they are rewritten while training runs)."""
    import json

    from estimator.robustcap.online import weights_path

    path = weights_path("robustcap").with_suffix(".json")
    if not path.exists():
        return f"robustcap weights: none ({path} absent)"
    meta = json.loads(path.read_text())
    w = meta.get("weights", {})
    return (f"robustcap weights {path.parent}: steps {meta.get('steps_done')}/{meta.get('steps_planned')}, "
            f"complete {meta.get('complete')}, sha256 {str(w.get('sha256', '?'))[:12]}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("names", nargs="*", help="scenarios (default: every built-in one that is available)")
    ap.add_argument("--estimators", nargs="*", default=None,
                    help="estimators to run (default: the scenario's own); none with --phases-only")
    ap.add_argument("--phases-only", action="store_true", help="only simulate and print the phase timelines")
    ap.add_argument("--seed", type=int, default=None, help="another session seed than the scenario's")
    args = ap.parse_args(argv)
    if not args.phases_only:
        print(weights_note())
    try:
        names = args.names or registry.names()
        for name in names:
            s = registry.get(name)
            if not s.available():
                print(f"{name}: skipped (missing {', '.join(s.missing())})")
                continue
            if args.seed is not None:
                s = s.with_seed(args.seed)
            run(s, args)
    except TestbedError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def run(s, args) -> None:
    from estimator import make, run_estimator
    from scenarios.metrics import camera_truth, score
    from sim.capture.session import simulate_spec

    t0 = time.perf_counter()
    rec = simulate_spec(s.session)
    sim_s = time.perf_counter() - t0
    dur = float(rec.streams["time_s"][-1])
    frac = {PHASES[i]: float(np.mean(np.asarray(rec.streams["cam_phase"]) == i)) for i in range(len(PHASES))}
    print(f"== {s.name} ({dur:.1f} s simulated in {sim_s:.1f} s, seed {s.session.seed})")
    print("   phases: " + ", ".join(f"{k} {v:.0%}" for k, v in frac.items() if v > 0))
    print("   timeline: " + timeline(rec))
    if args.phases_only:
        return
    truth = camera_truth(rec)
    for name in args.estimators if args.estimators is not None else s.estimators:
        t0 = time.perf_counter()
        est = run_estimator(make(name), rec)
        sc = score(est, rec, truth=truth)
        run_s = time.perf_counter() - t0
        wanted = [(c.metric, c.phase) for c in s.criteria if c.estimator == name] or \
                 [(c.metric, c.phase) for c in s.criteria]
        cells = []
        for metric, phase in dict.fromkeys(wanted):
            v = criterion_value(sc, metric, phase)
            cells.append(f"{metric}@{phase}=" + ("n/a" if v is None else f"{v:.1f}"))
        rec_txt = ", ".join("never" if r is None else f"{r:.2f}" for r in sc.recovery_s) or "-"
        print(f"   {name:<16} ({run_s:.0f} s) " + "  ".join(cells) + f"  recovery_s=[{rec_txt}]")
        for c in s.criteria_for(name):
            v = criterion_value(sc, c.metric, c.phase)
            print(f"      {c.label}: {'n/a' if v is None else format(v, '.1f')} -> {c.judge(v)}")


if __name__ == "__main__":
    sys.exit(main())
