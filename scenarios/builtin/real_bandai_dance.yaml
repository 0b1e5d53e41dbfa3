# A real motion-capture clip: Bandai Namco Research Motion Dataset 1, the first 20 s of the short
# dance, from ../shared/motions (CC BY-NC 4.0: evaluation only; cite Kobayashi et al. 2023).
# Skipped where that folder is absent.
name: real_bandai_dance
version: 1
description: a real Bandai Namco mocap clip (20 s of dance) seen side-on
tags: [real, motion]
requires: [../shared/motions/bandai/dataset-1_dance-short_normal_001.bvh]
session:
  version: 1
  motion: {file: ../../../shared/motions/bandai/dataset-1_dance-short_normal_001.bvh, rig: bandai, fps: 60, end_s: 20.0}
  imu: xsens
  detector: mediapipe
  straps: random
  seed: 1313
estimators: [robustcap, imu_only, vision_only]
# Thresholds: pass ~1.25x, acceptable ~2x of robustcap's figure at seed 1313 (scripts/measure_scenarios.py,
# the shipped weights, sha256 b9b86cab4bf0, with the estimator of commit 7fb755f); the measured value follows each line.
criteria:
  - {metric: mpjpe_mm, phase: overall, pass: 130, acceptable: 205}  # measured 102.4
  - {metric: te_cm, phase: overall, pass: 45, acceptable: 75}  # measured 37
