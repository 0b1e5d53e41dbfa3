# The light fades to almost nothing mid-sequence (over 1.5 s) and comes back: the camera sees
# nothing for a few seconds while the person keeps walking.
name: dark_room
version: 1
description: the light fades out mid-walk for about 4 s and comes back
tags: [ci, light]
session:
  version: 1
  motion: {procedural: "walk 6 s, walk 6 s (turn_rate_dps=-30)", seed: 11, fps: 60}
  body: {height_m: 1.72, mass_kg: 70}
  scene:
    name: dark_room
    lights:
      - {name: ceiling, position_m: [2.0, 0.0, 3.0]}
    cameras:
      - {name: corner, width: 640, height: 480, fov_deg: 75, position_m: [7.5, -3.0, 1.3], look_at_m: [3.0, 0.5, 0.9], fps: 30, latency_s: 0.03}
  imu: xsens
  detector: mediapipe
  faults:
    - {kind: light, start_s: 3.5, duration_s: 6.0, params: {level: 0.02, fade_s: 1.0}}
  straps: random
  seed: 505
estimators: [robustcap, imu_only, vision_only]
# Thresholds: pass ~1.25x, acceptable ~2x of robustcap's figure at seed 505 (scripts/measure_scenarios.py,
# the shipped weights, sha256 b9b86cab4bf0, with the estimator of commit 7fb755f); the measured value follows each line.
criteria:
  - {metric: mpjpe_mm, phase: visible, pass: 50, acceptable: 75}  # measured 38.7
  - {metric: mpjpe_mm, phase: dark, pass: 65, acceptable: 100}  # measured 50.5
  - {metric: te_cm, phase: dark, pass: 29, acceptable: 45}  # measured 23.5
