# A real motion-capture clip: Bandai Namco Research Motion Dataset 1, a 16 s hesitant
# ("not-confident") walk, from ../shared/motions (CC BY-NC 4.0: evaluation only, never training
# shipped weights; cite Kobayashi et al. 2023). Skipped where that folder is absent.
name: real_bandai_walk
version: 1
description: a real Bandai Namco mocap clip (a 16 s hesitant walk) seen side-on
tags: [real]
requires: [../shared/motions/bandai/dataset-1_walk_not-confident_001.bvh]
session:
  version: 1
  motion: {file: ../../../shared/motions/bandai/dataset-1_walk_not-confident_001.bvh, rig: bandai, fps: 60}
  imu: xsens
  detector: mediapipe
  straps: random
  seed: 1212
estimators: [robustcap, imu_only, vision_only]
# Thresholds: pass ~1.25x, acceptable ~2x of robustcap's figure at seed 1212 (scripts/measure_scenarios.py,
# the shipped weights, sha256 b9b86cab4bf0, with the estimator of commit 7fb755f); the measured value follows each line.
criteria:
  - {metric: mpjpe_mm, phase: overall, pass: 120, acceptable: 195}  # measured 97.6
  - {metric: te_cm, phase: overall, pass: 25, acceptable: 39}  # measured 19.7
