# Sits down in view; then a sliding screen hides the seated person for 20 s and slides away again
# before they stand up. Sitting and standing still look alike to these 6 IMUs: does the pose stay seated?
name: sit_still_unseen
version: 1
description: sits down in view, then a sliding screen hides them for 20 s while they sit still
tags: [stress, unseen]
session:
  version: 1
  motion: {procedural: "walk 3 s, sit down, sit still 24 s, stand up", seed: 7, fps: 60}
  body: {height_m: 1.68, mass_kg: 64}
  scene:
    name: living_room
    occluders:
      # parked beside the view; the occluder fault slides it in front of the chair and back
      - {type: moving_panel, size_m: [2.6, 0.05, 2.4], start_m: [-3.5, -1.5, 1.2], end_m: [1.2, -1.5, 1.2], t_start_s: 1000, t_end_s: 1000, name: screen}
    cameras:
      - {name: tv, width: 640, height: 480, fov_deg: 70, position_m: [3.5, -4.5, 1.2], look_at_m: [1.2, 0.0, 0.8], fps: 30, latency_s: 0.03}
  imu: xsens
  detector: mediapipe
  faults:
    - {kind: occluder, start_s: 6.5, duration_s: 21.0, params: {panel: 0, slide_s: 0.5}}
  straps: random
  seed: 303
estimators: [robustcap, imu_only, vision_only, no_feedback_p1]
# Thresholds: pass ~1.25x, acceptable ~2x of robustcap's figure at seed 303 (scripts/measure_scenarios.py,
# the shipped weights, sha256 b9b86cab4bf0, with the estimator of commit 7fb755f); the measured value follows each line.
criteria:
  - {metric: mpjpe_mm, phase: visible, pass: 27, acceptable: 45}  # measured 21.9
  - {metric: mpjpe_mm, phase: hidden, pass: 45, acceptable: 75}  # measured 36.5
  - {metric: te_cm, phase: hidden, pass: 24, acceptable: 39}  # measured 19.6
  - {metric: mpjpe_mm, phase: hidden, pass: 45, acceptable: 75, estimator: no_feedback_p1, required: false}  # measured 36.5
