#!/usr/bin/env python
"""A robustness sweep: run a scenario over a grid of one or two parameters, a few seeds per point,
on Ray, and write sweep.json, sweep.csv and a PNG per metric against the parameter (per estimator,
the spread over seeds shaded).

    python scripts/run_sweep.py long_out_of_view --param gyro_bias_dps=0,0.2,1 --seeds 2
    python scripts/run_sweep.py occlusion_walk --param imu.calibration_error_deg=0,2,5 \\
        --param detector.jitter_frac=0.01,0.04 --estimator robustcap --estimator imu_only --out out/sw
    python scripts/run_sweep.py --aliases                    # the named fault-family parameters

A parameter is a dotted key into the scenario's session spec (Scenario.with_params) or an alias
(--aliases lists them with the keys they set). Every key and value is checked before anything runs.
Exit status: 0 every run made; 1 some runs failed (listed; the rest are written); 2 bad input;
130 interrupted. See docs/SWEEPS.md.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from sim.cli_args import whole_number  # noqa: E402
from sim.errors import ConfigError, TestbedError  # noqa: E402

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def list_aliases() -> str:
    from scenarios.sweep import ALIASES

    width = max(len(a) for a in ALIASES)
    return "\n".join(f"{a.name.ljust(width)}  {a.family} ({a.unit}): {a.doc}" for a in ALIASES.values())


def table_names(text: str, flag: str, known) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in known]
    if bad or not names:
        raise ConfigError(f"{flag} {text!r}: {'unknown ' + ', '.join(bad) if bad else 'empty'}; "
                           f"known: {', '.join(known)}")
    return names


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario", nargs="?", help="a built-in scenario name or a scenario file")
    parser.add_argument("--param", action="append", default=[], metavar="KEY=V1,V2,...",
                        help="a parameter and its values (once or twice)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="a fixed setting applied before the grid (repeat), e.g. motion.end_s=8")
    parser.add_argument("--seeds", type=whole_number(1), default=1,
                        help="seeds per grid point: the scenario's seed + 0, 1, ... (default 1)")
    parser.add_argument("--estimator", action="append", default=None,
                        help="an estimator to run (repeat; default: the scenario's)")
    parser.add_argument("--out", default=None, help="output folder (default: out/sweeps/SCENARIO)")
    parser.add_argument("--workers", type=whole_number(1), default=None,
                        help="runs at once (default: every core; 1: in this process, no Ray)")
    parser.add_argument("--address", default=None,
                        help="an existing Ray cluster: 'auto', 'host:6379' or 'ray://host:10001'")
    parser.add_argument("--metrics", default="mpjpe_mm,te_cm",
                        help="the printed table's metrics, comma-separated (default mpjpe_mm,te_cm; files hold all)")
    parser.add_argument("--phases", default=None,
                        help="the printed table's phases, comma-separated (default: overall and the criteria's)")
    parser.add_argument("--aliases", action="store_true", help="list the named parameters and exit")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    if args.aliases:
        print(list_aliases())
        return EXIT_OK
    if not args.scenario:
        parser.error("give a scenario (a built-in name or a file)")
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        from scenarios import registry
        from scenarios.metrics import ALL_PHASES, METRICS
        from scenarios.sweep import parse_grid, run_sweep

        grid = parse_grid(args.param)
        metrics = table_names(args.metrics, "--metrics", METRICS)
        phases = table_names(args.phases, "--phases", ALL_PHASES) if args.phases else None
        scenario = registry.get(args.scenario)
        if not scenario.available():
            raise TestbedError(f"scenario '{scenario.name}': its clips are absent ({', '.join(scenario.missing())})")
        out = Path(args.out) if args.out else Path("out") / "sweeps" / scenario.name
        result = run_sweep(scenario, grid, seeds=args.seeds, estimators=args.estimator, workers=args.workers,
                           settings=args.set, address=args.address, out_dir=out, progress=not args.quiet)
        print(result.table(metrics, phases))
        print(f"\n{len(result.rows)} runs in {result.wall_s:.1f} s on {result.workers} worker(s); wrote "
              + ", ".join(str(p) for p in result.paths.values()))
    except TestbedError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted: nothing was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    failed = any(r["error"] for r in result.rows) or any(
        e.get("error") for r in result.rows if r["summary"] for e in r["summary"]["estimators"].values())
    return EXIT_FAILED if failed else EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
