"""Figures of the `imu_segments` baseline (docs/ESTIMATORS.md): MPJPE, root error (TE) and segment
orientation errors in the camera frame on a simulated walk, for ideal and Xsens-class sensors and
a few interpolation weights, and the time per step.

    .venv/bin/python scripts/validate_imu_segments.py [--motion "walk 6 s"] [--seed 1]
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import numpy as np  # noqa: E402

from estimator import make, run_estimator  # noqa: E402
from sim.body.kinematics import forward_kinematics  # noqa: E402
from sim.body.skeleton import JOINT_INDEX, Skeleton  # noqa: E402
from sim.capture.session import SensorSetup, simulate  # noqa: E402
from sim.errors import TestbedError  # noqa: E402
from sim.frames import matrix_to_quat, quat_to_matrix  # noqa: E402
from sim.motions.procedural.library import sequence  # noqa: E402
from sim.world.camera import PinholeCamera  # noqa: E402
from sim.world.scene import Scene  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--motion", default="walk 6 s")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    camera = PinholeCamera(width=320, height=240, fov_deg=75, position_m=(2.5, 5.5, 1.4), look_at_m=(2.5, 0.0, 0.9),
                           fps=30.0, latency_s=0.05)
    motion = sequence(args.motion, seed=3)
    print(f"motion '{args.motion}', camera 320x240 side-on at 5.5 m, 30 fps, 50 ms latency, IMUs 60 Hz, seed {args.seed}")
    print("profile  weight  MPJPE_mm  TE_median_cm  TE_mean_cm  root_deg  forearm_deg  shank_deg  upper_arm_deg  "
          "thigh_deg  frames_solved  step_ms")
    for imu, detector in (("ideal", "ideal"), ("xsens", "mediapipe")):
        rec = simulate(motion, SensorSetup(scene=Scene(cameras=(camera,)), imu=imu, detector=detector), seed=args.seed)
        gt = rec.ground_truth()
        r_cw, c = gt.camera_rotation_cam_to_world, gt.camera_position_m
        joints = (gt.gt_joint_pos_m - c) @ r_cw  # world -> camera
        glob = matrix_to_quat(r_cw.T @ quat_to_matrix(gt.gt_joint_global_quat))
        for w in (0.5, 0.75, 1.0):
            seq = run_estimator(make("imu_segments", upper_arm_toward_forearm=w, thigh_toward_lower_leg=w), rec)
            rel = seq.joint_pos_cam_m - seq.joint_pos_cam_m[:, :1]
            mpjpe = 1000 * np.linalg.norm(rel - (joints - joints[:, :1]), axis=-1).mean()
            te = 100 * np.linalg.norm(seq.root_pos_cam_m - joints[:, 0], axis=-1)
            est, _ = forward_kinematics(Skeleton(), seq.root_pos_cam_m, seq.local_quat)
            err = np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(est * glob, -1)), 0, 1)))
            med = {n: np.median(err[:, JOINT_INDEX[n]]) for n in ("pelvis", "l_elbow", "l_knee", "l_shoulder", "l_hip")}
            solved = seq.camera_used.sum() / max((seq.frame_index >= 0).sum(), 1)
            print(f"{imu:7s}  {w:6.2f}  {mpjpe:8.0f}  {np.median(te):12.1f}  {te.mean():10.1f}  {med['pelvis']:8.2f}  "
                  f"{med['l_elbow']:11.2f}  {med['l_knee']:9.2f}  {med['l_shoulder']:13.1f}  {med['l_hip']:9.1f}  "
                  f"{solved:13.2f}  {1000 * np.median(seq.step_time_s):7.2f}")


if __name__ == "__main__":
    try:
        main()
    except TestbedError as exc:
        sys.exit(f"error: {exc}")
