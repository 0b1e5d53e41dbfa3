#!/usr/bin/env python
"""Print the figures that show the sensor models do what they claim (the tests assert limits on
the same quantities): render/ray visibility agreement on an occlusion scene, IMU noise density
measured from a static recording, heading drift on gyros alone, heading error in a magnetic
disturbance zone.

    python scripts/validate_sensors.py
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
from scipy.signal import welch  # noqa: E402

from sim.camera import PinholeCamera  # noqa: E402
from sim.frames import quat_conjugate, quat_multiply  # noqa: E402
from sim.imu_errors import (PROFILES, MagneticZone, apply_imu_errors, expected_heading_drift_deg,  # noqa: E402
                            heading_error_deg)
from sim.procedural.library import make_clip  # noqa: E402
from sim.replay import replay  # noqa: E402
from sim.scene import Box, Pillar, Scene, build_scene  # noqa: E402
from sim.visibility import both_methods  # noqa: E402


def agreement() -> dict:
    walk = make_clip("walk", seed=1, duration_s=6.0, speed_mps=1.2)
    camera = PinholeCamera(width=320, height=240, fov_deg=55, position_m=(2.5, 4.0, 1.4), look_at_m=(2.5, 0.0, 0.9))
    sm = build_scene(Scene(occluders=(Box(center_m=(2.5, 1.5, 0.5), size_m=(0.9, 0.3, 1.0)),
                                      Pillar(center_xy=(1.2, 1.0), radius_m=0.15)), cameras=(camera,)))
    a, b = both_methods(sm, camera, walk, every=2)
    return {"landmark_frames": int(a.size), "agreement": round(float((a == b).mean()), 4),
            "fraction_seen_occluded_out_of_view": [round(float((b == s).mean()), 3) for s in (0, 1, 2)]}


def static(fps=100.0, seconds=60.0):
    first = make_clip("idle", seed=0, fps=fps, duration_s=1.0)
    T = int(seconds * fps) + 1
    return replay(first.with_(local_quats=np.repeat(first.local_quats[:1], T, axis=0),
                              root_pos_m=np.repeat(first.root_pos_m[:1], T, axis=0)))


def _errors(rec, fps, **kw):
    return apply_imu_errors(rec["imu_accel_ideal_mps2"], rec["imu_gyro_ideal_radps"], rec["imu_quat_ideal"],
                            rec["gt_imu_pos_m"], fps, **kw)


def _truth(rec, out):
    return quat_multiply(quat_conjugate(out.global_to_world)[None, None],
                         quat_multiply(rec["imu_quat_ideal"], out.misalignment[None]))


def noise_density(rec, fps=100.0) -> dict:
    out = {}
    for name in ("xsens", "consumer"):
        o = _errors(rec, fps, imu=name, seed=3)
        p = PROFILES[name]
        for label, signal, configured, unit in (
                ("gyro", np.degrees(o.gyro_radps), p.gyro_noise_dps_rthz, "deg/s/sqrt(Hz)"),
                ("accel", o.accel_mps2, p.accel_noise_mps2_rthz, "m/s^2/sqrt(Hz)")):
            f, pxx = welch(signal - signal.mean(axis=0), fs=fps, nperseg=1024, axis=0)
            band = (f > 5) & (f < 40)
            measured = np.sqrt(pxx[band].mean(axis=0) / 2)
            out[f"{name}_{label}"] = {"configured": configured, "measured_min": round(float(measured.min()), 5),
                                      "measured_max": round(float(measured.max()), 5), "unit": unit}
    return out


def drift(rec, fps=100.0) -> dict:
    finals = []
    for seed in range(8):
        o = _errors(rec, fps, imu="xsens", seed=seed, use_magnetometer=False)
        err = heading_error_deg(o.orientation, _truth(rec, o))
        finals.append(err[-1] - err[0])
    return {"rms_heading_drift_after_60s_deg": round(float(np.sqrt(np.mean(np.square(finals)))), 3),
            "profile_expectation_deg": round(expected_heading_drift_deg(PROFILES["xsens"], 60.0), 3)}


def disturbance() -> dict:
    rec = replay(make_clip("walk", seed=0, duration_s=12.0, speed_mps=1.2, fps=60.0))
    zone = MagneticZone(center_m=(float(rec["gt_root_pos_m"][-1, 0]) - 1.5, 0.0, 0.5), radius_m=1.2, strength_ut=20.0)
    o = _errors(rec, 60.0, imu="xsens", seed=1, zones=(zone,))
    err = np.abs(heading_error_deg(o.orientation, _truth(rec, o)))[:, 5]
    d = np.linalg.norm(rec["gt_imu_pos_m"][:, 5] - np.array(zone.center_m), axis=1)
    return {"max_heading_error_inside_zone_deg": round(float(err[d < zone.radius_m].max()), 2),
            "max_heading_error_far_from_zone_deg": round(float(err[d > 2.5 * zone.radius_m].max()), 2)}


def main() -> int:
    rec = static()
    print(json.dumps({"render_ray_agreement": agreement(), "noise_density": noise_density(rec),
                      "heading_drift_without_magnetometer": drift(rec),
                      "magnetic_disturbance": disturbance()}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
