# Fast motion: jogging round a circle, three jumps, a broad jump and jogging back the other way.
name: fast_motion
version: 1
description: jogs round a circle, jumps three times and a broad jump, and jogs the other way
tags: [motion]
session:
  version: 1
  motion: {procedural: "jog 6 s (turn_rate_dps=60), jump, jump, jump, jump_forward, jog 5 s (turn_rate_dps=-60)", seed: 21, fps: 60}
  body: {height_m: 1.74, mass_kg: 70}
  scene:
    name: gym
    cameras:
      - {name: wide, width: 640, height: 480, fov_deg: 80, position_m: [0.0, -7.0, 1.5], look_at_m: [0.0, 1.0, 0.9], fps: 30, latency_s: 0.03}
  imu: xsens
  detector: mediapipe
  straps: random
  seed: 1010
estimators: [robustcap, imu_only, vision_only]
# Thresholds: pass ~1.25x, acceptable ~2x of robustcap's figure at seed 1010 (scripts/measure_scenarios.py,
# the shipped weights, sha256 b9b86cab4bf0, with the estimator of commit 7fb755f); the measured value follows each line.
criteria:
  - {metric: mpjpe_mm, phase: overall, pass: 40, acceptable: 65}  # measured 32.7
  - {metric: te_cm, phase: overall, pass: 38, acceptable: 60}  # measured 30.5
  - {metric: jitter_mps3, phase: overall, pass: 65000, acceptable: 103000, required: false}  # measured 51696.1
