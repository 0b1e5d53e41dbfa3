# The stress test of the feedback on re-entry: the person walks out of a static camera's view on
# the right, turns round unseen, and walks back into it on a path 2 m further from the camera.
name: out_of_view_reentry
version: 1
description: leaves the view on the right, turns unseen, and re-enters on a farther path (feedback on re-entry)
tags: [stress, reentry]
session:
  version: 1
  motion: {procedural: "walk 8 s, walk 5 s (turn_rate_dps=75), walk 8 s", seed: 5, fps: 60}
  body: {height_m: 1.70, mass_kg: 68}
  scene:
    name: corridor_end
    cameras:
      - {name: wall_cam, width: 640, height: 480, fov_deg: 55, position_m: [1.0, -5.0, 1.4], look_at_m: [1.0, 1.0, 0.9], fps: 30, latency_s: 0.03}
  imu: xsens
  detector: mediapipe
  straps: random
  seed: 202
estimators: [robustcap, imu_only, vision_only, no_feedback_t3]
# Thresholds: pass ~1.25x, acceptable ~2x of robustcap's figure at seed 202 (scripts/measure_scenarios.py,
# the shipped weights, sha256 b9b86cab4bf0, with the estimator of commit 7fb755f); the measured value follows each line.
criteria:
  - {metric: mpjpe_mm, phase: visible, pass: 85, acceptable: 135}  # measured 66.7
  - {metric: te_cm, phase: reentry, pass: 60, acceptable: 95}  # measured 48.7
  - {metric: mpjpe_mm, phase: reentry, pass: 75, acceptable: 120}  # measured 61
  - {metric: recovery_s, phase: overall, pass: 0.75, acceptable: 1.25}  # measured 0.6
  - {metric: te_cm, phase: reentry, pass: 60, acceptable: 95, estimator: no_feedback_t3, required: false}  # measured 48.4
