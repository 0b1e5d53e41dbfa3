#!/usr/bin/env python
"""Speed of every RobustCap variant on one CPU thread, and a 30-minute stream through `robustcap`.

    python scripts/benchmark_estimators.py                 # both parts
    python scripts/benchmark_estimators.py --part speed    # steps/s per variant, quick and default sizes
    python scripts/benchmark_estimators.py --part long --minutes 30 --config quick

Speed: a 10 s procedural walk (xsens IMUs at 60 Hz, the MediaPipe-like detector, the default side-on
camera at 30 fps) through each registered variant, the wall time of every `step` (the first second
left out as warm-up): median and p90 in ms, steps/s = 1 / median. `quick`: the --quick networks
(estimator.robustcap.quick); `default`: RobustCapConfig.default() sizes with the shipped weights if
present, else randomly initialised ones (the same arithmetic, so the same time).

Long stream: a 60 s simulated curved walk (real observations: the same sensors and detector) played
back-to-back for --minutes (times shifted; at each loop the person jumps back to the start, a harder
case than a real stream), through `robustcap`. Checked every simulated minute: non-finite outputs,
outputs held (extra['held_output']), the largest |h| and |c| of every LSTM state, the largest root
distance from the camera, the resident set (RSS, /proc/self/statm). Prints JSON lines.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def _session(seconds: float, seed: int = 3):
    from estimator.run import causal_steps
    from sim.capture.session import simulate
    from sim.capture.spec import MotionSpec, SessionSpec

    rec = simulate(SessionSpec(motion=MotionSpec(procedural=f"walk_curve {seconds:g} s", seed=seed), imu="xsens",
                               seed=seed))
    stream = rec.stream()
    return stream.rig, list(causal_steps(stream))


def _networks(config: str, variant: str):
    import torch

    from estimator.robustcap.config import RobustCapConfig
    from estimator.robustcap.networks import RobustCapNetworks
    from estimator.robustcap.online import load_networks, weights_path
    from estimator.robustcap.quick import quick_networks

    if config == "quick":
        return quick_networks(variant), "quick-trained"
    if weights_path(variant).exists():
        return load_networks(None, variant), f"shipped {weights_path(variant).name}"
    torch.manual_seed(0)
    return RobustCapNetworks(RobustCapConfig.default().with_variant(variant)).eval(), "random init"


def speed(configs: list[str]) -> list[dict]:
    import numpy as np

    from estimator import make
    from estimator.robustcap import ESTIMATORS

    rig, steps = _session(10.0)
    warm = int(rig.imu_rate_hz)
    rows = []
    for config in configs:
        for name, (_, variant, _) in ESTIMATORS.items():
            nets, source = _networks(config, variant)
            est = make(name, weights=nets)
            est.reset(rig)
            times = []
            for imu, frame in steps:
                t0 = time.perf_counter()
                est.step(imu, frame)
                times.append(time.perf_counter() - t0)
            ms = 1e3 * np.array(times[warm:])
            row = {"variant": name, "config": config, "weights": source, "steps": len(ms),
                   "median_ms": round(float(np.median(ms)), 2), "p90_ms": round(float(np.percentile(ms, 90)), 2),
                   "steps_per_s_median": round(1e3 / float(np.median(ms)), 1),
                   "steps_per_s_p90": round(1e3 / float(np.percentile(ms, 90)), 1)}
            rows.append(row)
            print(json.dumps(row), flush=True)
    return rows


def long_stream(minutes: float, config: str) -> dict:
    import numpy as np
    import torch

    from estimator import make

    rig, steps = _session(60.0, seed=5)
    nets, source = _networks(config, "robustcap")
    est = make("robustcap", weights=nets)
    est.reset(rig)
    period = steps[-1][0].time_s - steps[0][0].time_s + 1.0 / rig.imu_rate_hz
    total = int(round(minutes * 60.0 * rig.imu_rate_hz))
    per_minute = int(round(60.0 * rig.imu_rate_hz))
    stats = {"nonfinite": 0, "held": 0, "feedback_p1": 0, "feedback_t3": 0, "max_abs_h": 0.0, "max_abs_c": 0.0,
             "max_root_m": 0.0, "step_ms": []}
    minutes_out = []
    t_start = time.perf_counter()
    rss0 = _rss_mb()
    for k in range(total):
        loop, i = divmod(k, len(steps))
        imu, frame = steps[i]
        shift = loop * period
        imu = dataclasses.replace(imu, index=k, time_s=imu.time_s + shift, delivered_s=imu.delivered_s + shift)
        if frame is not None:
            frame = dataclasses.replace(frame, exposure_s=frame.exposure_s + shift, delivered_s=frame.delivered_s + shift)
        t0 = time.perf_counter()
        e = est.step(imu, frame)
        stats["step_ms"].append(1e3 * (time.perf_counter() - t0))
        arrays = (e.local_quat, e.root_pos_cam_m, e.joint_pos_cam_m)
        stats["nonfinite"] += int(not all(np.isfinite(a).all() for a in arrays))
        stats["held"] += int(bool(e.diagnostics.extra.get("held_output")))
        stats["feedback_p1"] += int(e.diagnostics.feedback_p1)
        stats["feedback_t3"] += int(e.diagnostics.feedback_t3)
        stats["max_root_m"] = max(stats["max_root_m"], float(np.linalg.norm(e.root_pos_cam_m)))
        if (k + 1) % per_minute == 0 or k + 1 == total:
            with torch.no_grad():
                h = max(float(s[0].abs().max()) for s in est.states.values())
                c_net = {n: round(float(s[1].abs().max()), 2) for n, s in est.states.items()}
                c = max(c_net.values())
            row = {"minute": round((k + 1) / per_minute, 2), "rss_mb": round(_rss_mb(), 1),
                   "nonfinite_outputs": stats["nonfinite"], "held_outputs": stats["held"],
                   "feedback_p1": stats["feedback_p1"], "feedback_t3_steps": stats["feedback_t3"],
                   "max_abs_h": round(h, 3), "max_abs_c": round(c, 3), "max_abs_c_by_net": c_net, "max_root_dist_m": round(stats["max_root_m"], 2),
                   "median_step_ms": round(float(np.median(stats["step_ms"])), 2),
                   "wall_s": round(time.perf_counter() - t_start, 1)}
            minutes_out.append(row)
            print(json.dumps(row), flush=True)
            stats.update(nonfinite=0, held=0, feedback_p1=0, feedback_t3=0, max_root_m=0.0, step_ms=[])
    rss = [r["rss_mb"] for r in minutes_out]
    summary = {"summary": "long_stream", "minutes": minutes, "config": config, "weights": source,
               "loop_s": round(period, 2), "steps": total, "rss_start_mb": round(rss0, 1),
               "rss_first_minute_mb": rss[0], "rss_last_minute_mb": rss[-1],
               "rss_growth_after_first_minute_mb": round(rss[-1] - rss[0], 1),
               "nonfinite_outputs": sum(r["nonfinite_outputs"] for r in minutes_out),
               "held_outputs": sum(r["held_outputs"] for r in minutes_out),
               "max_abs_c": max(r["max_abs_c"] for r in minutes_out),
               "max_abs_c_first_minute": minutes_out[0]["max_abs_c"]}
    print(json.dumps(summary), flush=True)
    return summary


def main(argv: list[str] | None = None) -> int:
    import torch

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--part", choices=("speed", "long", "both"), default="both")
    p.add_argument("--configs", nargs="+", choices=("quick", "default"), default=["quick", "default"],
                   help="network sizes for the speed part")
    p.add_argument("--minutes", type=float, default=30.0, help="length of the long stream (simulated minutes)")
    p.add_argument("--config", choices=("quick", "default"), default="quick", help="networks of the long stream")
    args = p.parse_args(argv)
    if args.minutes <= 0:
        p.error(f"--minutes {args.minutes}: must be > 0")
    torch.set_num_threads(1)
    if args.part in ("speed", "both"):
        speed(args.configs)
    if args.part in ("long", "both"):
        long_stream(args.minutes, args.config)
    return 0


if __name__ == "__main__":
    sys.exit(main())
