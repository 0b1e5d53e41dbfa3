# An evaluation set for in-view accuracy on walking: procedural walks (straight and curved) whose
# seeds the test split draws apart from every training seed, the default sensor profiles (xsens
# IMUs, the MediaPipe-like detector, nominal noise) and default.yaml's cameras and subjects, with
# few occluders and no faults, so that most frames are in view. Test split only: 16 sessions of
# 8-12 s. Read by scripts/evaluate_estimators.py (docs/RESULTS.md, "Walking, in view").
version: 1
name: walk_eval
seed: 31
splits: {train: 0, val: 0, test: 16}
sessions_per_shard: 4
motions:
  session_s: [8, 12]
  fps: 60
  sources:
    - procedural:
        families: {walk: 2, walk_curve: 1}
        clips_per_session: 1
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
  fov_deg: [50, 80]
  fps: 30
scenes:
  occluders: {count: [0, 2], between_probability: 0.2}
sensors:
  imu: {profile: xsens}
  detector: {profile: mediapipe}
