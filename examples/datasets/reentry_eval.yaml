# An evaluation set for re-entering the view: procedural walks under a static camera placed so that
# the person walks out of its picture for 2-5 s and comes back at another place (faults.leave_view,
# docs/DATASET.md "Leaving the view"), default.yaml's cameras, subjects and sensor profiles, no
# other faults. Test split only: 12 sessions. Read by scripts/evaluate_estimators.py
# (docs/RESULTS.md, "Re-entering the view").
version: 1
name: reentry_eval
seed: 37
splits: {train: 0, val: 0, test: 12}
sessions_per_shard: 4
motions:
  session_s: [6, 8]
  fps: 60
  sources:
    - procedural:
        families: {walk: {weight: 2, params: {speed_mps: [1.0, 1.5]}}, walk_curve: 1}
        clips_per_session: 1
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
sensors:
  imu: {profile: xsens}
  detector: {profile: mediapipe}
faults:
  leave_view: {probability: 1.0, duration_s: [2, 5]}
