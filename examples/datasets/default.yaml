# The estimator's training set: the procedural library with randomised sequences, plus the CMU
# clips of ../shared/motions when that folder is present (optional: skipped when absent; the
# non-commercial Bandai clips are never used for training here, see bandai_eval.yaml), under random
# cameras placed as RobustCap's training places them, random subjects, occluders, light, magnetic
# zones, sensor profiles and fault episodes. About 1 hour of train data (315 sessions of 8-20 s;
# CMU clips are often shorter and are used whole), plus validation and test splits; 4 sessions
# (a few MB) per shard.
version: 1
name: default
seed: 2026
splits: {train: 315, val: 30, test: 30}
sessions_per_shard: 4
motions:
  session_s: [8, 20]
  fps: 60
  split_fractions: {train: 0.8, val: 0.1, test: 0.1}
  sources:
    - procedural:
        families:
          walk: 4
          walk_curve: 2
          walk_backward: 1
          side_step: 1
          jog: 1
          run: 0.5
          idle: 2
          sit_down+sit_still+stand_up: 1.5
          bend_pick_up: 1
          squat: 1
          jump: 0.5
          jump_forward: 0.5
          wave: 1
          reach: 1
        clips_per_session: [1, 4]
      weight: 3
    - {files: ../../../shared/motions/cmu_cc, optional: true, weight: 1}
    - {files: ../../../shared/motions/cmu_std, optional: true, weight: 0.1}
subjects:
  height_m: [1.52, 1.93]
  leg_ratio: [0.92, 1.08]
  arm_ratio: [0.93, 1.07]
  torso_ratio: [0.93, 1.07]
  width_ratio: [0.9, 1.12]
  mass_kg: [50, 100]
cameras:
  yaw_deg: [-180, 180]
  pitch_deg: [-30, 30]
  roll_deg: [-5, 5]
  distance_m: [3, 8]
  aim_height_m: [0.8, 1.1]
  min_height_m: 0.2
  path_clearance_m: 1.0
  resolution: {"640x480": 2, "1280x720": 1}
  fov_deg: [50, 80]
  distortion: {k1: [-0.08, 0.05], k2: [0.0, 0.02]}  # mild; a lens that does not invert is refused
  fps: {30: 3, 60: 1}
  latency_s: [0.0, 0.05]
scenes:
  occluders: {count: [1, 7], between_probability: 0.4}
  lights: {level: [0.5, 1.0]}
  magnetic_zones: {count: [0, 2]}
sensors:
  imu: {profile: {xsens: 3, consumer: 1}, noise_scale: [0.7, 1.5], bias_scale: [0.5, 2.0]}
  imu_mode: filter
  magnetometer_probability: 0.8
  detector: {profile: {mediapipe: 4, poor: 1}, jitter_scale: [0.7, 1.5]}
  random_straps_probability: 0.5
faults:
  camera_off: {rate_per_min: 0.5, duration_s: [0.5, 3.0]}
  frame_drops: {rate_per_min: 0.5, duration_s: [1.0, 5.0], params: {probability: [0.2, 0.6]}}
  detection_loss: {rate_per_min: 1.0, duration_s: [0.3, 2.0]}
  darkness: {rate_per_min: 0.3, duration_s: [1.0, 4.0], params: {level: [0.0, 0.03], fade_s: [0.2, 1.0]}}
  occluder: {rate_per_min: 0.5, duration_s: [1.0, 4.0], params: {slide_s: [0.3, 1.0]}}
  imu_dropout: {rate_per_min: 0.3, duration_s: [0.2, 2.0]}
  bias_step: {rate_per_min: 0.2, duration_s: [2.0, 10.0], params: {gyro_dps: [-0.5, 0.5]}}
  magnetic: {rate_per_min: 0.5, duration_s: [2.0, 8.0]}
  leave_view: {probability: 0.15, duration_s: [2.0, 6.0]}  # walks out of the picture and back
