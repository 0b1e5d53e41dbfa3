# Bends forward and stays bent while a sliding screen hides them (the bend of a 24 s pick-up is
# held from about 9 to 15 s); the screen covers about 12.5-19 s.
name: bend_unseen
version: 1
description: bends forward and stays bent while a sliding screen hides them
tags: [unseen]
session:
  version: 1
  motion: {procedural: "walk 3 s, bend 24 s, idle 2 s", seed: 9, fps: 60}
  body: {height_m: 1.80, mass_kg: 82}
  scene:
    name: workshop
    occluders:
      - {type: moving_panel, size_m: [2.6, 0.05, 2.4], start_m: [-3.5, -1.5, 1.2], end_m: [1.2, -1.5, 1.2], t_start_s: 1000, t_end_s: 1000, name: screen}
    cameras:
      - {name: bench_cam, width: 640, height: 480, fov_deg: 70, position_m: [3.5, -4.5, 1.2], look_at_m: [1.2, 0.0, 0.8], fps: 30, latency_s: 0.03}
  imu: xsens
  detector: mediapipe
  faults:
    - {kind: occluder, start_s: 12.0, duration_s: 7.5, params: {panel: 0, slide_s: 0.5}}
  straps: random
  seed: 404
estimators: [robustcap, imu_only, vision_only, no_feedback_p1]
# Thresholds: pass ~1.25x, acceptable ~2x of robustcap's figure at seed 404 (scripts/measure_scenarios.py,
# the shipped weights, sha256 b9b86cab4bf0, with the estimator of commit 7fb755f); the measured value follows each line.
criteria:
  - {metric: mpjpe_mm, phase: visible, pass: 80, acceptable: 130}  # measured 63.8
  - {metric: mpjpe_mm, phase: hidden, pass: 135, acceptable: 220}  # measured 109.9
  - {metric: mpjpe_mm, phase: hidden, pass: 135, acceptable: 220, estimator: no_feedback_p1, required: false}  # measured 109.6
