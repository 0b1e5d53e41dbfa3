#!/usr/bin/env python
"""Synthesise a dataset from a dataset spec into a folder of shards, on Ray, and print a summary.

    python scripts/make_dataset.py examples/datasets/tiny.yaml --out out/tiny --workers 2
    python scripts/make_dataset.py my_dataset.yaml --out /shared/data/big --address auto   # a Ray cluster

A rerun in the same folder resumes: complete shards are kept, missing or damaged ones are made.
Exit status: 0 every session made; 2 bad input (spec, folder, flags: one line on stderr);
3 some sessions (or shards) failed: they are listed in DIR/manifest.json and in the summary;
130 interrupted (what was finished is kept). See docs/DATASET.md, "Making a dataset".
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

EXIT_OK, EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED = 0, 2, 3, 130


def summary(manifest) -> dict:
    """What the run made: sizes, simulated time, failures, bytes, wall time and throughput."""
    totals, run = manifest.totals, manifest.run
    made_s = max(run.wall_s - run.ray_start_s, 1e-9)
    return {
        "dataset": manifest.data["name"], "out": str(manifest.path.parent), "spec_hash": manifest.data["spec_hash"],
        "complete": totals["complete"],
        "shards": totals["shards"], "shards_planned": totals["shards_planned"],
        "shards_made": len(run.made), "shards_remade": len(run.remade), "shards_skipped": len(run.skipped),
        "sessions": totals["sessions"], "sessions_planned": totals["sessions_planned"],
        "failed_sessions": totals["failed_sessions"],
        "failures": [f"{f['split']}/{f['index']}: {f['error']}" for f in manifest.failed][:20],
        "shard_errors": [f"{e['file']}: {e['error']}" for e in totals["shard_errors"]],
        "frames": totals["frames"], "camera_frames": totals["camera_frames"],
        "simulated_hours": round(totals["duration_s"] / 3600.0, 4),
        "bytes": totals["bytes"], "stale_temp_files_removed": len(run.cleaned),
        "wall_s": round(run.wall_s, 2), "ray_start_s": round(run.ray_start_s, 2),
        "frames_made": run.frames_made,
        "frames_per_s": round(run.frames_made / made_s, 1) if run.frames_made else 0.0,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("spec", help="dataset spec file (.yaml, .yml or .json)")
    parser.add_argument("--out", required=True, help="output folder (shards and manifest.json)")
    parser.add_argument("--workers", type=whole_number(1), default=None,
                        help="worker processes (default: every CPU; with --address: most shards in flight)")
    parser.add_argument("--address", default=None,
                        help="an existing Ray cluster: 'auto', 'host:6379' or 'ray://host:10001' "
                             "(default: a local Ray instance)")
    parser.add_argument("--retries", type=whole_number(0), default=1, help="tries again of a failing session (default 1)")
    parser.add_argument("--retry-failed", action="store_true",
                        help="make again the shards of an earlier run that recorded failed sessions")
    parser.add_argument("--force", action="store_true",
                        help="start over in a folder that holds another spec's dataset (its shards are removed)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        from sim.datasets.build import make_dataset
        from sim.datasets.spec import load_dataset_spec

        spec = load_dataset_spec(args.spec)
        manifest = make_dataset(spec, args.out, workers=args.workers, address=args.address,
                                progress=not args.quiet, retries=args.retries, force=args.force,
                                retry_failed=args.retry_failed, command=[sys.executable, *sys.argv])
    except TestbedError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"interrupted: the shards finished so far are listed in {Path(args.out) / 'manifest.json'}; "
              f"run the same command again to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    report = summary(manifest)
    print(json.dumps(report, indent=2))
    if report["failed_sessions"] or report["shard_errors"]:
        print(f"error: {report['failed_sessions']} session(s) and {len(report['shard_errors'])} shard(s) failed; "
              f"see {manifest.path}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
