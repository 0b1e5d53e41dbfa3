# Two sensors stop delivering for a while (a radio link lost): the left forearm for 3 s, then the
# right lower leg for 2 s; the stream repeats each sensor's last sample meanwhile.
name: imu_dropout
version: 1
description: the left-forearm IMU drops out for 3 s, then the right-lower-leg IMU for 2 s, while walking
tags: [ci, imu]
session:
  version: 1
  motion: {procedural: "walk 5 s, walk 5 s (turn_rate_dps=40)", seed: 17, fps: 60}
  body: {height_m: 1.78, mass_kg: 78}
  scene:
    name: studio
    cameras:
      - {name: corner, width: 640, height: 480, fov_deg: 75, position_m: [7.0, -3.0, 1.3], look_at_m: [2.5, 0.5, 0.9], fps: 30, latency_s: 0.03}
  imu: xsens
  detector: mediapipe
  faults:
    - {kind: imu_dropout, start_s: 2.0, duration_s: 3.0, params: {sensor: left_forearm}}
    - {kind: imu_dropout, start_s: 6.0, duration_s: 2.0, params: {sensor: right_lower_leg}}
  straps: random
  seed: 808
estimators: [robustcap, imu_only, vision_only]
# Thresholds: pass ~1.25x, acceptable ~2x of robustcap's figure at seed 808 (scripts/measure_scenarios.py,
# the shipped weights, sha256 b9b86cab4bf0, with the estimator of commit 7fb755f); the measured value follows each line.
criteria:
  - {metric: mpjpe_mm, phase: overall, pass: 70, acceptable: 110}  # measured 55.8
  - {metric: te_cm, phase: overall, pass: 37, acceptable: 60}  # measured 29.5
