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
# the shipped weights, sha256 b9b86cab4bf0, with the estimator of commit 7fb755f); the measured value follows each line.
criteria:
  - {metric: mpjpe_mm, phase: visible, pass: 65, acceptable: 100}  # measured 51.2
  - {metric: mpjpe_mm, phase: out_of_view, pass: 75, acceptable: 120}  # measured 59.8
  - {metric: te_cm, phase: reentry, pass: 70, acceptable: 110}  # measured 55.1
  - {metric: recovery_s, phase: overall, pass: 3, acceptable: 5}  # measured 2.5
  - {metric: te_cm, phase: reentry, pass: 70, acceptable: 110, estimator: no_feedback_t3, required: false}  # measured 55.5
