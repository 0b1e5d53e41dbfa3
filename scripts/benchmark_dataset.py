#!/usr/bin/env python
"""Dataset synthesis throughput on Ray: simulated IMU frames per second per worker, with every
sensor (xsens/consumer IMUs in filter mode, the camera with ray-cast visibility, the mediapipe/poor
detector) and the motion build included, for 1 and 2 workers on the same spec, then the time to
make one hour of sessions (216,000 frames at 60 Hz) on 2 workers, with its bytes on disk.

    python scripts/benchmark_dataset.py                       # default.yaml content, 10 min + 1 hour
    python scripts/benchmark_dataset.py --minutes 3 --skip-hour

The specs are examples/datasets/default.yaml (its motions, subjects, cameras, scenes, sensors and
faults) with the train split sized to `--minutes` of sessions (the hour run: `--hour-minutes`). Ray
start-up and the workers' first imports are timed separately and left out of the throughput: one
warm-up dataset runs first on every worker. Targets (issue 8): >= 2,000 frames/s per worker,
2 workers >= 1.7x one, one hour < 180 s. Timings vary with the machine's load (printed).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]
HOUR_FRAMES = 216_000


def sessions_for(base, minutes: float) -> int:
    """Sessions of about `minutes` in all, from the spec's mean session length."""
    from sim.datasets.build import _dist_mean

    return max(1, round(minutes * 60.0 / _dist_mean(base.motions.session_s)))


def sized(base, name: str, sessions: int, per_shard: int, seed: int | None = None):
    """`base` with a train split of `sessions` sessions only, `per_shard` to a shard."""
    from sim.datasets.spec import DatasetSpec

    d = dict(base.to_dict(), name=name, splits={"train": sessions, "val": 0, "test": 0},
             sessions_per_shard=per_shard)
    if seed is not None:
        d["seed"] = seed
    return DatasetSpec.from_dict(d, f"benchmark spec '{name}'")


def run(spec, out: Path, workers: int) -> dict:
    from sim.datasets.build import make_dataset

    shutil.rmtree(out, ignore_errors=True)
    m = make_dataset(spec, out, workers=workers, progress=False)
    wall = m.run.wall_s
    frames = m.totals["frames"]
    return {"workers": workers, "sessions": m.totals["sessions"], "failed_sessions": m.totals["failed_sessions"],
            "frames": frames, "simulated_s": m.totals["duration_s"], "wall_s": round(wall, 2),
            "frames_per_s": round(frames / wall, 1), "frames_per_s_per_worker": round(frames / wall / workers, 1),
            "bytes": m.totals["bytes"],
            # per CPU-second of the workers: what a worker makes when it has a core to itself
            "frames_per_worker_cpu_s": round(frames / m.run.task_cpu_s, 1),
            "core_share_per_worker": round(m.run.task_cpu_s / (wall * workers), 3),
            "shas": [e["sha256"] for e in m.shards]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--spec", default=str(REPO / "examples" / "datasets" / "default.yaml"))
    parser.add_argument("--minutes", type=float, default=10.0, help="simulated minutes of the throughput spec")
    parser.add_argument("--hour-minutes", type=float, default=60.0,
                        help="simulated minutes of the long run (at 60 Hz: 216,000 frames for 60)")
    parser.add_argument("--sessions-per-shard", type=int, default=2,
                        help="shard size of the benchmark specs (small: the two workers stay busy to the end)")
    parser.add_argument("--niceness", type=int, default=15,
                        help="niceness of the Ray workers (Ray's default 15; 0: as the other jobs of a shared machine)")
    parser.add_argument("--skip-hour", action="store_true", help="only the 1 vs 2 worker throughput")
    parser.add_argument("--out", default=None, help="scratch folder (default: a temporary one, removed)")
    args = parser.parse_args(argv)

    import ray

    from sim.datasets.build import WORKER_ENV
    from sim.datasets.spec import load_dataset_spec

    base = load_dataset_spec(args.spec)
    scratch = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="benchmark_dataset_"))
    report: dict = {"spec": args.spec, "cpus": os.cpu_count(), "load_before": [round(x, 2) for x in os.getloadavg()]}
    t0 = time.perf_counter()
    # Ray runs its workers at niceness 15 (so that its own services stay responsive); on a machine
    # shared with other jobs that measures the CPU they leave over. --niceness 0: on equal terms.
    ray.init(num_cpus=2, include_dashboard=False, runtime_env={"env_vars": dict(WORKER_ENV)},
             logging_level="WARNING", _system_config={"worker_niceness": args.niceness})
    report["worker_niceness"] = args.niceness
    report["ray_start_s"] = round(time.perf_counter() - t0, 2)
    try:
        warm = sized(base, "warmup", 2, 1, seed=base.seed + 1)  # one session on each worker
        t0 = time.perf_counter()
        run(warm, scratch / "warmup", 2)
        report["worker_warmup_s"] = round(time.perf_counter() - t0, 2)  # imports + first sessions
        spec = sized(base, "throughput", sessions_for(base, args.minutes), args.sessions_per_shard)
        one = run(spec, scratch / "one", 1)
        two = run(spec, scratch / "two", 2)
        report["one_worker"] = {k: v for k, v in one.items() if k != "shas"}
        report["two_workers"] = {k: v for k, v in two.items() if k != "shas"}
        report["two_vs_one"] = round(two["frames_per_s"] / one["frames_per_s"], 3)
        report["identical_shards_1_vs_2_workers"] = one["shas"] == two["shas"]
        if not args.skip_hour:
            # sized from the frames per session just measured (file clips are often shorter than
            # the session length drawn, so the spec's mean length overestimates them)
            per_session = two["frames"] / two["sessions"]
            from sim.datasets.build import _dist_mean

            target_frames = args.hour_minutes * 60.0 * _dist_mean(base.motions.fps)
            hour_sessions = max(1, math.ceil(target_frames / per_session))
            hour = run(sized(base, "hour", hour_sessions, args.sessions_per_shard), scratch / "hour", 2)
            report["hour_on_two_workers"] = {k: v for k, v in hour.items() if k != "shas"}
            scale = HOUR_FRAMES / hour["frames"]  # ~1 with --hour-minutes 60
            report["hour_on_two_workers"]["s_per_216000_frames"] = round(hour["wall_s"] * scale, 1)
            report["hour_on_two_workers"]["bytes_per_216000_frames"] = int(hour["bytes"] * scale)
    finally:
        ray.shutdown()
        if not args.out:
            shutil.rmtree(scratch, ignore_errors=True)
    report["load_after"] = [round(x, 2) for x in os.getloadavg()]
    report["targets"] = {"frames_per_s_per_worker >= 2000": report["one_worker"]["frames_per_s_per_worker"] >= 2000,
                         "two_vs_one >= 1.7": report["two_vs_one"] >= 1.7}
    if "hour_on_two_workers" in report:
        report["targets"]["hour < 180 s"] = report["hour_on_two_workers"]["s_per_216000_frames"] < 180
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
