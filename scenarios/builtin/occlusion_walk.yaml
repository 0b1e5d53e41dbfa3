# Walking to and fro behind obstacles: the person starts behind a low crate that hides the legs,
# walks out into plain view, turns, and walks back behind a wall that hides the whole body.
# Camera phases (seed 101): partly_occluded 0-3 s, visible 3-12 s, hidden from about 13.5 s.
name: occlusion_walk
version: 1
description: walks out from behind a low crate that hides the legs, turns, and walks back behind a wall that hides the whole body
tags: [occlusion]
session:
  version: 1
  motion: {procedural: "walk 6 s, walk 5 s (turn_rate_dps=75), walk 6 s, idle 2 s", seed: 3, fps: 60}
  body: {height_m: 1.75, mass_kg: 72}
  scene:
    name: occlusion_walk
    occluders:
      - {type: box, center_m: [2.45, -0.6, 0.4], size_m: [1.7, 0.4, 0.8], name: crate}
      - {type: wall, start_xy: [0.4, 1.6], end_xy: [3.0, 1.6], height_m: 2.2, name: wall}
    cameras:
      - {name: corner, width: 640, height: 480, fov_deg: 70, position_m: [7.0, -2.5, 1.3], look_at_m: [2.0, 1.0, 0.9], fps: 30, latency_s: 0.03}
  imu: xsens
  detector: mediapipe
  straps: random
  seed: 101
estimators: [robustcap, imu_only, vision_only]
# Thresholds: pass ~1.25x, acceptable ~2x of robustcap's figure at seed 101 (scripts/measure_scenarios.py,
# the shipped weights, sha256 b9b86cab4bf0, with the estimator of commit 7fb755f); the measured value follows each line.
criteria:
  - {metric: mpjpe_mm, phase: visible, pass: 55, acceptable: 85}  # measured 43.7
  - {metric: mpjpe_mm, phase: partly_occluded, pass: 50, acceptable: 80}  # measured 41
  - {metric: mpjpe_mm, phase: hidden, pass: 65, acceptable: 105}  # measured 52
  - {metric: te_cm, phase: hidden, pass: 60, acceptable: 95}  # measured 46.8
