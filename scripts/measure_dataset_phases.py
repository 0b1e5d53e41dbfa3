"""How often the camera sees the subject in sessions drawn from a dataset spec: the fraction of
camera frames in each phase (sim.sensors.labels.PHASES) over N simulated sessions, with and
without the spec's occluders, and the share of sessions with any partly occluded or hidden frame.

    .venv/bin/python scripts/measure_dataset_phases.py examples/datasets/tiny.yaml --sessions 20
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from sim.capture.session import simulate  # noqa: E402
from sim.datasets.sampling import sample_session  # noqa: E402
from sim.datasets.spec import SPLITS, load_dataset_spec  # noqa: E402
from sim.errors import TestbedError  # noqa: E402
from sim.sensors.labels import PHASES  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("spec")
    parser.add_argument("--sessions", type=int, default=20, help="sessions to simulate (train, then val, test)")
    parser.add_argument("--max-session-s", type=float, default=None, help="cut longer motions (speed)")
    args = parser.parse_args()
    try:
        spec = load_dataset_spec(args.spec)
    except TestbedError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    keys = [(s, i) for s in SPLITS for i in range(spec.sessions(s))][:args.sessions]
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


if __name__ == "__main__":
    raise SystemExit(main())
