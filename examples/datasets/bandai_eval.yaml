# An evaluation set of the Bandai Namco clips of ../shared/motions (CC BY-NC 4.0: non-commercial,
# so test split only: never train weights that ship on them). Same cameras, subjects and sensors as
# default.yaml, no scene faults: 40 test sessions of up to 10 s.
version: 1
name: bandai_eval
seed: 7
splits: {train: 0, val: 0, test: 40}
sessions_per_shard: 4
motions:
  session_s: [6, 10]
  fps: 60
  sources:
    - {files: ../../../shared/motions/bandai, rig: bandai, split: test}
subjects:
  height_m: [1.52, 1.93]
  leg_ratio: [0.92, 1.08]
  mass_kg: [50, 100]
cameras:
  yaw_deg: [-180, 180]
  pitch_deg: [-30, 30]
  roll_deg: [-5, 5]
  distance_m: [3, 8]
  aim_height_m: [0.8, 1.1]
  fov_deg: [50, 80]
  fps: 30
scenes:
  occluders: {count: [0, 3], between_probability: 0.5}
sensors:
  imu: {profile: xsens}
  detector: {profile: mediapipe}
