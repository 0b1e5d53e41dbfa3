#!/usr/bin/env python
"""Run a scenario: simulate its session, run the estimators on the signals, print the table and
write the report (report.json, junit.xml, errors.png; video.mp4 with --video).

    python scripts/run_scenario.py occlusion_walk
    python scripts/run_scenario.py occlusion_walk --estimator imu_segments --estimator robustcap --seed 3
    python scripts/run_scenario.py my_scenario.yaml --out out/mine --video
    python scripts/run_scenario.py --list

NAME is a built-in scenario (scenarios/builtin/NAME.yaml) or a path to a scenario file. The report
goes to out/scenarios/NAME unless --out says otherwise; that folder is checked before anything is
simulated. A real_* scenario whose clips (its `requires`) are missing is not run: bad input.
Exit status: 0 every required criterion passed (acceptable counts as passing); 1 one failed (or a
run of an estimator a required criterion names failed); 2 bad input (one line on stderr: unknown
scenario or estimator names with the closest ones, bad files, an unwritable --out, missing clips);
3 crashed (a bug: the traceback is printed); 130 interrupted (nothing half-written). An estimator
that raises is not a crash: it is a failed run of that estimator, in the table and the report.
See docs/SCENARIOS.md, "Running a scenario"."""

from __future__ import annotations

import argparse
import difflib
import os
import sys
import time
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from sim.cli_args import OneLineParser, whole_number  # noqa: E402
from sim.errors import ConfigError, TestbedError  # noqa: E402

EXIT_PASSED, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_CRASHED, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
DEFAULT_OUT = Path("out/scenarios")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = OneLineParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("name", nargs="?", help="built-in scenario name or a scenario file (.yaml/.yml/.json)")
    p.add_argument("--estimator", action="extend", nargs="+", default=None, metavar="E",
                   help="estimator(s) to run instead of the scenario's own (repeat or list several)")
    p.add_argument("--seed", type=whole_number(0), default=None, help="session seed (default: the scenario's)")
    p.add_argument("--out", type=Path, default=None, help="report folder (default out/scenarios/NAME)")
    p.add_argument("--video", action="store_true", help="also write video.mp4 (camera view, skeletons, side view)")
    p.add_argument("--list", action="store_true", help="print the built-in scenarios, a line each, and exit")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    args = p.parse_args(argv)
    if not args.list and args.name is None:
        p.error("give a scenario NAME (or --list to see them)")
    return args


def check_estimators(names: list[str]) -> None:
    """Every name is a registered estimator; else one ConfigError with the closest names."""
    import estimator

    known = list(estimator.names())
    for name in names:
        if name not in known:
            close = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
            hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
            raise ConfigError(f"--estimator {name}: unknown estimator{hint} (known: {', '.join(known)})")
    if len(set(names)) != len(names):
        raise ConfigError(f"--estimator {' '.join(names)}: a name is given twice")


def main(argv: list[str] | None = None) -> int:
    start = time.perf_counter()
    args = parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        from scenarios import registry

        if args.list:
            for name in registry.names():
                print(registry.describe(name))
            return EXIT_PASSED
        scenario = registry.get(args.name)
        if args.estimator:
            check_estimators(args.estimator)
        if not scenario.available():
            raise ConfigError(f"scenario '{scenario.name}' needs {', '.join(scenario.missing())}: missing "
                              f"(the real mocap clips of ../shared/motions are optional; this scenario cannot run "
                              f"without them)")
        if args.seed is not None:
            scenario = scenario.with_seed(args.seed)  # a bad seed is refused before the work
        from scenarios.runner import check_out_dir, format_table, run_scenario, write_report

        out = check_out_dir(args.out if args.out is not None else DEFAULT_OUT / scenario.name)
        if not args.quiet:
            print(f"simulating '{scenario.name}' (seed {scenario.session.seed}) ...", file=sys.stderr, flush=True)
        result = run_scenario(scenario, args.estimator, progress=not args.quiet)
        print(format_table(result), flush=True)
        t0 = time.perf_counter()
        files = write_report(result, out, video=args.video, progress=not args.quiet)
        report_s = time.perf_counter() - t0
    except TestbedError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted: no report written (an earlier one in the folder is as it was)", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception:  # a bug, not a verdict: exit 3 so CI does not read it as a failed criterion
        traceback.print_exc()
        print("error: the run crashed (traceback above); no report written", file=sys.stderr)
        return EXIT_CRASHED
    print("report: " + ", ".join(str(p) for p in files.values()))
    runs = ", ".join(f"{n} {r.seconds:.1f} s" for n, r in result.runs.items())
    print(f"wall time: simulation {result.simulate_s:.1f} s; {runs}; report {report_s:.1f} s; "
          f"total {time.perf_counter() - start:.1f} s", file=sys.stderr)
    return EXIT_PASSED if result.passed else EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
