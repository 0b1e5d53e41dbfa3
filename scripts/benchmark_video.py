#!/usr/bin/env python
"""Cost of the review video (scenarios.video.write_video) and the error plot, on one CPU thread.

    python scripts/benchmark_video.py [--seconds 10] [--width 640 --height 480]

A walk of `--seconds` past a sliding panel, seen by a 30 fps camera, with the imu_segments
estimate. Prints: the re-render alone (ms per frame), write_video with and without the side view
(ms per frame, wall and CPU; drawing + encoding + read-back is the difference from the render),
and plot_errors (s).
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = "1"
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import estimator  # noqa: E402
from estimator.run import run_estimator  # noqa: E402
from scenarios import metrics  # noqa: E402
from scenarios.plots import plot_errors  # noqa: E402
from scenarios.video import CameraView, write_video  # noqa: E402
from sim.capture.session import simulate_spec  # noqa: E402
from sim.capture.spec import SessionSpec  # noqa: E402
from sim.cli_args import whole_number  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=whole_number(2), default=10, help="session length (s, >= 2)")
    ap.add_argument("--width", type=whole_number(16), default=640)
    ap.add_argument("--height", type=whole_number(16), default=480)
    args = ap.parse_args()
    end_x = 1.2 * args.seconds - 2.0
    spec = SessionSpec.from_dict({
        "version": 1, "motion": {"procedural": f"walk {args.seconds} s (speed_mps=1.2)", "seed": 3, "fps": 60},
        "scene": {"name": "door", "occluders": [
            {"type": "moving_panel", "size_m": [0.8, 0.05, 2.0], "start_m": [-2.0, 2.0, 1.0],
             "end_m": [end_x, 2.0, 1.0], "t_start_s": 1.0, "t_end_s": args.seconds - 1.0, "name": "door"}],
            "cameras": [{"name": "side", "width": args.width, "height": args.height, "fov_deg": 70,
                         "position_m": [end_x / 2, 6.0, 1.3], "look_at_m": [end_x / 2, 0.0, 0.9], "fps": 30}]},
        "seed": 1})
    t = time.perf_counter()
    rec = simulate_spec(spec)
    print(f"simulate: {time.perf_counter() - t:.2f} s")
    est = run_estimator(estimator.make("imu_segments"), rec)
    F = len(rec["cam_time_s"])
    with CameraView(rec) as view:
        t = time.perf_counter()
        for i in range(F):
            view.render(i)
        print(f"{F} frames {args.width}x{args.height}; render only: {(time.perf_counter() - t) / F * 1000:.1f} ms/frame")
    with tempfile.TemporaryDirectory() as folder:
        video = Path(folder) / "video.mp4"
        for side in (True, False):
            t, cpu = time.perf_counter(), time.process_time()
            write_video(rec, {"imu_segments": est}, video, side_view=side)
            wall, cpu = time.perf_counter() - t, time.process_time() - cpu
            print(f"write_video side_view={side}: {wall:.2f} s, {wall / F * 1000:.1f} ms/frame wall, "
                  f"{cpu / F * 1000:.1f} ms/frame CPU, {video.stat().st_size / 1e6:.1f} MB")
        truth = metrics.camera_truth(rec)
        phase = metrics.imu_phases(truth.time_s, truth.cam_time_s, truth.cam_phase)
        t = time.perf_counter()
        plot_errors(truth.time_s, phase, {"imu_segments": metrics.frame_errors(est, truth)}, Path(folder) / "e.png")
        print(f"plot_errors: {time.perf_counter() - t:.2f} s")


if __name__ == "__main__":
    main()
