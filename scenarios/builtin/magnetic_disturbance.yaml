# Walking past a strong local disturbance of the magnetic field (a steel cabinet): the IMUs'
# heading is pulled as they pass it, while the camera keeps seeing the person.
name: magnetic_disturbance
version: 1
description: walks past a steel cabinet that pulls the IMUs' magnetic heading
tags: [imu]
session:
  version: 1
  motion: {procedural: "walk 7 s, walk 5 s (turn_rate_dps=-40)", seed: 15, fps: 60}
  body: {height_m: 1.65, mass_kg: 60}
  scene:
    name: office
    magnetic_zones:
      - {center_m: [2.5, 0.4, 1.0], radius_m: 1.0, strength_ut: 40.0, direction_deg: 90.0}
    cameras:
      - {name: corner, width: 640, height: 480, fov_deg: 75, position_m: [7.5, -3.0, 1.3], look_at_m: [3.0, 0.5, 0.9], fps: 30, latency_s: 0.03}
  imu: xsens
  detector: mediapipe
  straps: random
  seed: 707
estimators: [robustcap, imu_only, vision_only]
# Thresholds: pass ~1.25x, acceptable ~2x of robustcap's figure at seed 707 (scripts/measure_scenarios.py,
# the shipped weights, sha256 b9b86cab4bf0, with the estimator of commit 7fb755f); the measured value follows each line.
criteria:
  - {metric: mpjpe_mm, phase: overall, pass: 70, acceptable: 110}  # measured 54.4
  - {metric: te_cm, phase: overall, pass: 35, acceptable: 55}  # measured 28.3
  - {metric: mpjpe_mm, phase: overall, pass: 80, acceptable: 130, estimator: imu_only, required: false}  # measured 63.9
