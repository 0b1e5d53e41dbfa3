#!/usr/bin/env python
"""Speed of the sensor models, on one CPU thread.

    python scripts/benchmark_sensors.py [--seconds 30]

Measures: ray-cast visibility, ray-cast brightness and the detector model (camera frames/s, target
>= 2,000); rendered (segmentation) visibility at 320x240 (frames/s, target >= 30), RGB rendering for
comparison, and both through a lens (distortion: a larger pinhole render plus cv2.remap);
the filter-mode IMU error model for 6 sensors at 60 Hz (times real time, target >= 10).
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = "1"
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from sim.world.camera import PinholeCamera  # noqa: E402
from sim.sensors.detector import detect  # noqa: E402
from sim.body.humanoid import qpos_from_pose  # noqa: E402
from sim.sensors.imu_errors import apply_imu_errors  # noqa: E402
from sim.motions.procedural.library import make_clip  # noqa: E402
from sim.capture.replay import replay  # noqa: E402
from sim.world.scene import Box, RayShading, Scene, build_scene  # noqa: E402
from sim.sensors.visibility import RayVisibility, RenderVisibility  # noqa: E402


def _timed(call) -> float:
    start = time.perf_counter()
    call()
    return time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=30.0)
    args = parser.parse_args()
    results = {}
    motion = make_clip("walk", seed=0, duration_s=args.seconds, fps=30.0)
    camera = PinholeCamera(width=320, height=240, fov_deg=70, position_m=(3.0, 4.0, 1.4), look_at_m=(3.0, 0.0, 0.9))
    sm = build_scene(Scene(occluders=(Box(center_m=(3.0, 1.5, 0.5), size_m=(1.0, 0.3, 1.0)),), cameras=(camera,)))
    h = sm.humanoid
    data = mujoco.MjData(sm.model)
    qpos = qpos_from_pose(h, motion.root_pos_m, motion.local_quats[:, 0], motion.local_quats)
    F = motion.num_frames

    ray, shading = RayVisibility(sm, camera), RayShading(sm, camera)
    start = time.perf_counter()
    status = np.empty((F, 33), np.int8)
    px = np.empty((F, 33, 2))
    for k in range(F):
        data.qpos[:] = qpos[k]
        mujoco.mj_kinematics(sm.model, data)
        mujoco.mj_camlight(sm.model, data)
        lm = data.site_xpos[h.landmark_site_ids]
        status[k] = ray.status(data, lm)
        px[k] = camera.project(lm)[0]
        shading.cast(data, px[k])
    bright = shading.shade()
    detect(px, status, np.zeros(F, bool), bright, camera.fps, (camera.width, camera.height),
           "mediapipe", seed=0)
    results["ray_visibility_and_detector_frames_per_s"] = round(F / (time.perf_counter() - start))

    def render_rates(scene_model, cam, n: int) -> tuple[float, float]:
        """Frames/s of segmentation visibility and of RGB rendering over the first n poses."""
        frame_data = mujoco.MjData(scene_model.model)
        ren = RenderVisibility(scene_model, cam)
        scene_model.pose(frame_data, qpos[0], 0.0)
        ren.status(frame_data, frame_data.site_xpos[h.landmark_site_ids])  # warm-up
        rates = []
        for work in (lambda: ren.status(frame_data, frame_data.site_xpos[h.landmark_site_ids]),
                     lambda: ren.rgb(frame_data)):
            start = time.perf_counter()
            for k in range(n):
                scene_model.pose(frame_data, qpos[k], k / motion.fps)
                work()
            rates.append(round(n / (time.perf_counter() - start), 1))
        ren.close()
        return rates[0], rates[1]

    (results["rendered_visibility_320x240_frames_per_s"],
     results["rgb_render_320x240_frames_per_s"]) = render_rates(sm, camera, min(F, 300))
    lens = replace(camera, distortion=(-0.2, 0.05, 0.0, 0.0), name="lens")
    sm_lens = build_scene(Scene(occluders=sm.scene.occluders, cameras=(lens,)))
    (results["rendered_visibility_320x240_with_lens_frames_per_s"],
     results["rgb_render_320x240_with_lens_frames_per_s"]) = render_rates(sm_lens, lens, min(F, 100))

    rec = replay(make_clip("walk", seed=0, duration_s=args.seconds, fps=60.0))
    for mode in ("filter", "parametric"):
        # Best of 3 calls: the first of a process also loads the filter's compiled loop (numba, once).
        best = min(_timed(lambda: apply_imu_errors(rec["imu_accel_ideal_mps2"], rec["imu_gyro_ideal_radps"],
                                                   rec["imu_quat_ideal"], rec["gt_imu_pos_m"], 60.0, "xsens", mode,
                                                   seed=0)) for _ in range(3))
        results[f"imu_{mode}_mode_6_sensors_60hz_x_real_time"] = round(args.seconds / best)
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
