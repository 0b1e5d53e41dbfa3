"""How often the camera sees the subject in sessions drawn from a dataset spec: the fraction of
camera frames in each phase (sim.sensors.labels.PHASES) over N simulated sessions, with and
without the spec's occluders, and the share of sessions with any partly occluded or hidden frame.
With --leave-view: per session, the time out of the picture the spec's faults.leave_view asked
for (sim.datasets.sampling.leave_view_request, capped at MAX_LEAVE_FRACTION of the session) against
the time the recording's camera frames are out_of_view.

    .venv/bin/python scripts/measure_dataset_phases.py examples/datasets/tiny.yaml --sessions 20
    .venv/bin/python scripts/measure_dataset_phases.py examples/datasets/leave_view.yaml --sessions 20 --leave-view
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from sim.capture.session import simulate, simulate_spec  # noqa: E402
from sim.datasets.sampling import MAX_LEAVE_FRACTION, leave_view_request, sample_session  # noqa: E402
from sim.datasets.spec import SPLITS, load_dataset_spec  # noqa: E402
from sim.errors import TestbedError  # noqa: E402
from sim.sensors.labels import PHASES  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("spec")
    parser.add_argument("--sessions", type=int, default=20, help="sessions to simulate (train, then val, test)")
    parser.add_argument("--max-session-s", type=float, default=None, help="cut longer motions (speed)")
    parser.add_argument("--leave-view", action="store_true",
                        help="report the time out of view asked for (faults.leave_view) against the time measured")
    args = parser.parse_args()
    try:
        spec = load_dataset_spec(args.spec)
    except TestbedError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    keys = [(s, i) for s in SPLITS for i in range(spec.sessions(s))][:args.sessions]
    if args.leave_view:
        return leave_view_report(spec, keys, args.spec)
    counts = {"with": np.zeros(len(PHASES)), "without": np.zeros(len(PHASES))}
    touched = 0
    t0 = time.perf_counter()
    for split, index in keys:
        session, _ = sample_session(spec, split, index)
        if args.max_session_s is not None and (session.motion.end_s or 1e9) > args.max_session_s:
            session = dataclasses.replace(session, motion=dataclasses.replace(
                session.motion, end_s=session.motion.start_s + args.max_session_s))
        bare = dataclasses.replace(session, scene=dataclasses.replace(session.scene, occluders=()),
                                   faults=tuple(f for f in session.faults if f.kind != "occluder"))
        for label, s in (("with", session), ("without", bare)):
            phase = np.asarray(simulate(s)["cam_phase"])
            counts[label] += np.bincount(phase, minlength=len(PHASES))
            if label == "with" and np.isin(phase, (1, 2)).any():
                touched += 1
    print(f"{len(keys)} sessions of {args.spec} ({time.perf_counter() - t0:.0f} s)")
    print("phase fractions of camera frames:")
    print(f"  {'':<18}" + "".join(f"{p:>17}" for p in PHASES))
    for label, c in counts.items():
        print(f"  {label + ' occluders':<18}" + "".join(f"{v:>17.3f}" for v in c / max(c.sum(), 1)))
    print(f"sessions with a partly occluded or hidden frame: {touched}/{len(keys)}")
    return 0


def leave_view_report(spec, keys, name: str) -> int:
    """Asked-for vs measured seconds out of view per session, and in total."""
    t0 = time.perf_counter()
    asked_total = measured_total = length_total = 0.0
    errors, baseline = [], []
    print(f"{'session':<12}{'length_s':>10}{'episodes':>10}{'asked_s':>10}{'measured_s':>12}{'exits':>7}")
    for split, index in keys:
        session, motion = sample_session(spec, split, index)
        episodes = leave_view_request(spec, split, index)
        asked = min(sum(episodes), MAX_LEAVE_FRACTION * motion.duration_s) if episodes else 0.0
        rec = simulate_spec(session, motion=motion)
        phase = np.asarray(rec["cam_phase"])
        out = phase == PHASES.index("out_of_view")
        measured = float(np.count_nonzero(out)) / session.scene.cameras[0].fps
        exits = int(np.count_nonzero(np.diff(np.concatenate([[0], out.astype(np.int8)])) == 1))  # runs out of view
        print(f"{split}/{index:<6}{motion.duration_s:>10.1f}{len(episodes):>10}{asked:>10.2f}{measured:>12.2f}"
              f"{exits:>7}")
        asked_total += asked
        measured_total += measured
        length_total += motion.duration_s
        (errors if episodes else baseline).append(measured - asked)
    print(f"{len(keys)} sessions of {name} ({time.perf_counter() - t0:.0f} s), {length_total:.0f} s simulated")
    print(f"out-of-view fraction of the time: asked {asked_total / length_total:.3f}, "
          f"measured {measured_total / length_total:.3f}")
    if errors:
        e = np.abs(errors)
        print(f"sessions with episodes: {len(errors)}; |measured - asked| median {np.median(e):.2f} s, "
              f"max {e.max():.2f} s")
    if baseline:
        print(f"sessions without: {len(baseline)}; out of view anyway: median {np.median(baseline):.2f} s, "
              f"max {max(baseline):.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
