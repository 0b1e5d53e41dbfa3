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
# weights of step 2000/3000, sha256 af28d01e2dc5, 06:40 UTC); the measured value follows each line.
criteria:
  - {metric: mpjpe_mm, phase: visible, pass: 90, acceptable: 145}  # measured 73.5
  - {metric: mpjpe_mm, phase: hidden, pass: 140, acceptable: 225}  # measured 111.7
  - {metric: mpjpe_mm, phase: hidden, pass: 140, acceptable: 225, estimator: no_feedback_p1, required: false}  # measured 111.7
