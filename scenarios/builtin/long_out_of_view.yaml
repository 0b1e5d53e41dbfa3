# A minute unseen: the person walks out of the view, turns, waits and walks about out of sight,
# and comes back in about a minute later (drift of the IMU-only state while unseen).
name: long_out_of_view
version: 1
description: walks out of the view, stays out of sight for about a minute, and comes back
tags: [stress, reentry, long]
session:
  version: 1
  motion: {procedural: "walk 6 s, walk 4 s, walk 5 s (turn_rate_dps=75), idle 46 s, walk 4 s, walk 8 s", seed: 13, fps: 60}
  body: {height_m: 1.76, mass_kg: 75}
  scene:
    name: hall
    cameras:
      - {name: hall_cam, width: 640, height: 480, fov_deg: 55, position_m: [1.0, -5.0, 1.4], look_at_m: [1.0, 1.0, 0.9], fps: 30, latency_s: 0.03}
  imu: xsens
  detector: mediapipe
  straps: random
  seed: 606
estimators: [robustcap, imu_only, vision_only, no_feedback_t3]
# Thresholds: pass ~1.25x, acceptable ~2x of robustcap's figure at seed 606 (scripts/measure_scenarios.py,
# weights of step 2000/3000, sha256 af28d01e2dc5, 06:40 UTC); the measured value follows each line.
criteria:
  - {metric: mpjpe_mm, phase: visible, pass: 85, acceptable: 135}  # measured 67
  - {metric: mpjpe_mm, phase: out_of_view, pass: 90, acceptable: 140}  # measured 70.9
  - {metric: te_cm, phase: reentry, pass: 70, acceptable: 110}  # measured 54.5
  - {metric: recovery_s, phase: overall, pass: 4, acceptable: 6.5}  # measured 3.18
  - {metric: te_cm, phase: reentry, pass: 75, acceptable: 120, estimator: no_feedback_t3, required: false}  # measured 60.3
