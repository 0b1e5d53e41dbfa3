# The IMU-to-camera calibration is off by a few degrees: the session spec expresses it as the IMU
# profile's calibration_error_deg (1-sigma per axis of the drawn rotation error; seed 909 draws
# a 3.3 deg rotation, in the recording's meta calibration_error_quat). Sweep it with
# with_params({"imu.calibration_error_deg": ...}).
name: calibration_error
version: 1
description: the IMU-to-camera calibration is wrong by a few degrees while walking in view
tags: [ci, calibration]
session:
  version: 1
  motion: {procedural: "walk 5 s, walk 5 s (turn_rate_dps=-40)", seed: 19, fps: 60}
  body: {height_m: 1.70, mass_kg: 66}
  scene:
    name: studio
    cameras:
      - {name: corner, width: 640, height: 480, fov_deg: 75, position_m: [7.0, -3.0, 1.3], look_at_m: [2.5, 0.5, 0.9], fps: 30, latency_s: 0.03}
  imu:
    name: xsens_miscalibrated
    gyro_noise_dps_rthz: 0.05
    accel_noise_mps2_rthz: 0.004
    mag_noise_ut_rthz: 0.05
    gyro_bias_dps: 0.02
    gyro_bias_instability_dph: 10.0
    gyro_bias_walk_dps_rts: 3.0e-05
    accel_bias_mps2: 0.01
    accel_bias_walk_mps2_rts: 0.0003
    scale_factor: 0.002
    cross_axis: 0.001
    gyro_range_dps: 2000.0
    accel_range_mps2: 160.0
    misalignment_deg: 5.0
    time_offset_s: 0.002
    drop_probability: 0.001
    filter_heading_sigma_deg: 7.0
    filter_accel_sigma_mps2: 0.05
    heading_walk_deg_rts: 0.15
    tilt_noise_deg: 0.5
    calibration_error_deg: 4.0
  detector: mediapipe
  straps: random
  seed: 909
estimators: [robustcap, imu_only, vision_only]
# Thresholds: pass ~1.25x, acceptable ~2x of robustcap's figure at seed 909 (scripts/measure_scenarios.py,
# the shipped weights, sha256 b9b86cab4bf0, with the estimator of commit 7fb755f); the measured value follows each line.
criteria:
  - {metric: mpjpe_mm, phase: overall, pass: 85, acceptable: 140}  # measured 69.6
  - {metric: te_cm, phase: overall, pass: 16, acceptable: 26}  # measured 12.8
