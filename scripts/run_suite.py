#!/usr/bin/env python
"""The regression suite: run the scenarios tagged `ci` (or --tag, or --names) with their pinned
seeds, compare every score with scenarios/baselines/NAME.json inside the tolerance bands, and list
what moved (metric, estimator, phase, baseline -> now, delta, band).

    python scripts/run_suite.py                      # the ci subset, one Ray task per scenario
    python scripts/run_suite.py --names occlusion_walk,dark_room --workers 2
    python scripts/run_suite.py --update-baselines   # rewrite the baselines, printing the diff
    python scripts/run_suite.py --tag stress --address auto      # on a Ray cluster

Exit status: 0 everything inside its band (real_* scenarios without their clips are skipped with
a note); 1 something moved, a run failed or a baseline is missing; 2 bad input (an unknown name
or tag, a bad flag, an unreadable baseline); 130 interrupted. See docs/SWEEPS.md.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim.cli_args import whole_number  # noqa: E402
from sim.errors import TestbedError  # noqa: E402

EXIT_OK, EXIT_DRIFT, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tag", default="ci", help="run the built-in scenarios with this tag (default: ci)")
    parser.add_argument("--names", default=None,
                        help="comma-separated scenario names or scenario files instead of a tag")
    parser.add_argument("--workers", type=whole_number(1), default=None,
                        help="scenarios run at once (default: every core; 1: in this process, no Ray)")
    parser.add_argument("--update-baselines", action="store_true",
                        help="write the baselines from this run (atomically) and print what changed")
    parser.add_argument("--address", default=None,
                        help="an existing Ray cluster: 'auto', 'host:6379' or 'ray://host:10001' "
                             "(default: a local Ray instance)")
    parser.add_argument("--exact", action="store_true",
                        help="compare with zero bands: list every change (measures run-to-run variation)")
    parser.add_argument("--baselines", default=None, help="the baselines folder (default: scenarios/baselines)")
    parser.add_argument("--json", default=None, help="also write the outcome as JSON to this file")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        from scenarios.suite import BASELINES_DIR, EXACT, run_suite
        from sim.atomic import write_text_atomic

        names = None
        if args.names is not None:
            names = [n.strip() for n in args.names.split(",")]
            if not all(names):
                raise TestbedError(f"--names {args.names!r}: an empty name; give comma-separated names")
        if args.address is not None and not args.address.strip():
            raise TestbedError("--address: give a Ray address ('auto', 'host:6379', 'ray://host:10001')")
        result = run_suite(tag=args.tag, names=names, workers=args.workers,
                           baselines_dir=Path(args.baselines) if args.baselines else BASELINES_DIR,
                           update_baselines=args.update_baselines, address=args.address,
                           bands=EXACT if args.exact else None, progress=not args.quiet)
        if args.json:
            write_text_atomic(args.json, json.dumps(result.to_dict(), indent=1, allow_nan=False) + "\n")
        print(result.report())
    except TestbedError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted: no baseline was changed by an unfinished run", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK if result.passed else EXIT_DRIFT


if __name__ == "__main__":
    sys.exit(main())
