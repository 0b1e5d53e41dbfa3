# A tiny dataset for tests and quick runs: 2 train, 1 val and 1 test sessions of 3-4 s procedural
# motions, random cameras around the subject, one or two occluders, short fault episodes.
version: 1
name: tiny
seed: 0
splits: {train: 2, val: 1, test: 1}
sessions_per_shard: 2
motions:
  session_s: [3, 4]
  fps: 60
  sources:
    - procedural:
        families: {walk: 2, idle: 1, squat: 1, wave: 1}
        clips_per_session: 1
subjects:
  height_m: [1.55, 1.90]
  leg_ratio: [0.95, 1.05]
  mass_kg: [55, 95]
cameras:
  yaw_deg: [-180, 180]
  pitch_deg: [-30, 30]
  roll_deg: [-5, 5]
  distance_m: [3, 6]
  fov_deg: [55, 75]
  fps: 30
scenes:
  occluders: {count: [1, 2], between_probability: 0.7}
  lights: {level: [0.7, 1.0]}
sensors:
  imu: {profile: xsens, noise_scale: [0.8, 1.25]}
  detector: {profile: mediapipe}
faults:
  detection_loss: {rate_per_min: 6, duration_s: [0.3, 1.0]}
