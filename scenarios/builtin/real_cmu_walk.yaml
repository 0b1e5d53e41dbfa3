# A real motion-capture clip: CMU subject 131, trial 01 (start, walk, stop; 8.3 s), from
# ../shared/motions (CMU terms: free for any use). Skipped where that folder is absent. The motion
# file is relative to this file; `requires` to the repository root. The scene is the clip's
# default side-on view.
name: real_cmu_walk
version: 1
description: a real CMU mocap clip (subject 131, start, walk, stop) seen side-on
tags: [real, ci]
requires: [../shared/motions/cmu_std/131_01.bvh]
session:
  version: 1
  motion: {file: ../../../shared/motions/cmu_std/131_01.bvh, fps: 60}
  imu: xsens
  detector: mediapipe
  straps: random
  seed: 1111
estimators: [robustcap, imu_only, vision_only]
# Thresholds: pass ~1.25x, acceptable ~2x of robustcap's figure at seed 1111 (scripts/measure_scenarios.py,
# the shipped weights, sha256 b9b86cab4bf0, with the estimator of commit 7fb755f); the measured value follows each line.
criteria:
  - {metric: mpjpe_mm, phase: overall, pass: 75, acceptable: 120}  # measured 60.9
  - {metric: te_cm, phase: overall, pass: 26, acceptable: 40}  # measured 20.9
