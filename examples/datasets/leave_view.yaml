# Leaving the view at a rate: procedural walks and in-place motions under random cameras, with
# out-of-view episodes at 4 per minute (plus one in half the sessions) of 2-5 s each. Used by
# scripts/measure_dataset_phases.py --leave-view to compare the time out of view asked for with
# the time measured in the recordings.
version: 1
name: leave_view
seed: 8
splits: {train: 20}
sessions_per_shard: 4
motions:
  session_s: [6, 12]
  fps: 60
  sources:
    - procedural:
        families:
          walk: {weight: 2, params: {speed_mps: [1.0, 1.5]}}
          idle: 1
          squat: 1
          wave: 1
        clips_per_session: [1, 2]
cameras:
  yaw_deg: [-180, 180]
  pitch_deg: [-30, 30]
  roll_deg: [-5, 5]
  distance_m: [3, 8]
  focal_px: [380, 620]
  principal_offset_px: [-8, 8]
  distortion: {k1: [-0.05, 0.03]}
  fps: 30
faults:
  leave_view: {rate_per_min: 4, probability: 0.5, duration_s: [2, 5]}
