"""Per-stage cost of dataset synthesis on one thread, in ms per IMU frame (60 Hz), and the frames
per second of everything but the IMU error model (issue 8 asks for >= 2,000 frames/s per worker in
all; the IMU error stage is timed on its own).

    OMP_NUM_THREADS=1 .venv/bin/python scripts/benchmark_pipeline.py [--repeats 3]

Cases: a 60 s procedural walk/jog, a CMU clip (skipped when /work/shared/motions is absent) and a
20 s walk among five occluders. Stages: the motion build (procedural synthesis, or loading the
file), compiling the scene (a cache hit after the first session of a scene and body), the
kinematic replay, the IMU error model, the camera (posing, ray casting, shading, detector) and
the rest (checks, strap placement, metadata, storing the streams). Times are CPU seconds
(`time.process_time`, less disturbed by other processes than wall time), the best of the
repeats; the first session of each case compiles its scene, the later ones hit the cache.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import sim.capture.replay as replay  # noqa: E402
import sim.capture.session as session  # noqa: E402
from sim.capture.session import SensorSetup, simulate  # noqa: E402
from sim.motions.io import load_motion  # noqa: E402
from sim.motions.procedural.library import sequence  # noqa: E402
from sim.world.camera import PinholeCamera  # noqa: E402
from sim.world.scene import Box, MovingPanel, Pillar, Scene, Wall, clear_model_cache  # noqa: E402

CMU_CLIP = Path("/work/shared/motions/cmu_cc/006_10.bvh")


def occluded_scene() -> Scene:
    """Five occluders of every kind around a walk along +X, the camera 5.5 m to its side."""
    camera = PinholeCamera(width=640, height=480, fov_deg=70.0, position_m=(3.0, -5.5, 1.6),
                           look_at_m=(3.0, 0.0, 0.9), name="cam")
    occluders = (Box(center_m=(1.0, -2.0, 0.5), size_m=(0.8, 0.6, 1.0), yaw_deg=20.0, name="crate"),
                 Pillar(center_xy=(4.0, -1.5), radius_m=0.25, name="pillar"),
                 Wall(start_xy=(6.0, -2.5), end_xy=(7.5, -2.0), height_m=1.2, name="wall"),
                 Box(center_m=(-1.0, 2.0, 1.0), size_m=(1.0, 0.5, 2.0), name="shelf"),
                 MovingPanel(size_m=(1.0, 0.05, 1.8), start_m=(0.0, -1.2, 0.9), end_m=(5.0, -1.2, 0.9),
                             t_start_s=3.0, t_end_s=15.0, name="panel"))
    return Scene(occluders=occluders, cameras=(camera,), name="five_occluders")


def cases():
    yield "procedural 60 s walk/jog", lambda: sequence("walk 30 s, jog 10 s, walk 20 s", seed=1, fps=60), \
        SensorSetup(), 2
    if CMU_CLIP.exists():
        yield f"CMU {CMU_CLIP.stem}", lambda: load_motion(str(CMU_CLIP)), SensorSetup(), 3
    yield "20 s walk, 5 occluders", lambda: sequence("walk 20 s", seed=4, fps=60), \
        SensorSetup(scene=occluded_scene(), straps="random"), 5


def _timed(owner, name: str, key: str, spent: dict) -> None:
    original = getattr(owner, name)

    @functools.wraps(original)
    def timed(*args, **kwargs):
        start = time.process_time()
        try:
            return original(*args, **kwargs)
        finally:
            spent[key] = spent.get(key, 0.0) + time.process_time() - start

    setattr(owner, name, timed)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    if os.environ.get("OMP_NUM_THREADS") != "1":
        print("note: set OMP_NUM_THREADS=1 for one-thread figures")
    spent: dict[str, float] = {}
    _timed(session, "build_scene_cached", "scene", spent)
    _timed(replay.Replayer, "_replay_window", "replay", spent)
    _timed(session, "_imu_stage", "imu", spent)
    _timed(session, "_camera", "camera", spent)
    stages = ("motion", "scene", "replay", "camera", "other", "imu")
    print("ms per IMU frame (CPU time, best of %d); frames/s of all but the IMU stage" % args.repeats)
    print(f"{'case':28s} {'frames':>6s} " + " ".join(f"{s:>7s}" for s in stages) + "  non-IMU  frames/s")
    for name, make, setup, seed in cases():
        clear_model_cache()
        best: dict[str, float] = {}
        for _ in range(args.repeats):
            spent.clear()
            start = time.process_time()
            motion = make()
            built = time.process_time()
            simulate(motion, setup, seed=seed)
            done = time.process_time()
            row = dict(spent, motion=built - start)
            row["other"] = done - built - sum(spent.values())
            row["non_imu"] = done - start - row["imu"]
            cold = best.get("scene_cold", row["scene"])
            best = row if not best else {k: min(best[k], v) for k, v in row.items()}
            best["scene_cold"] = cold
        T = motion.num_frames
        print(f"{name:28s} {T:6d} " + " ".join(f"{1e3 * best.get(s, 0.0) / T:7.3f}" for s in stages)
              + f"  {1e3 * best['non_imu'] / T:7.3f}  {T / best['non_imu']:8.0f}"
              + f"   (scene compiled: {1e3 * best['scene_cold']:.0f} ms, {1e3 * best['scene_cold'] / T:.3f} ms/frame)")


if __name__ == "__main__":
    main()
