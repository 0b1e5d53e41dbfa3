"""What an estimator is: it consumes the causal stream of a recording and nothing else.

    est.reset(rig)                      # RigInfo: what the rig knows before it starts
    for imu, frame in causal_steps(recording.stream()):
        estimate = est.step(imu, frame)  # one per IMU sample; frame: the latest CameraFrame or None

The inputs are the stream's own types (`sim.recordings.stream`: RigInfo, ImuSample, CameraFrame).
`step` returns the estimate for the instant of that IMU sample (`time_s` = `imu.time_s`).

Frames and conventions (docs/CONVENTIONS.md, docs/ESTIMATORS.md):
- camera frame: OpenCV (x right, y down, z forward), metres; the frame `RigInfo.camera` describes.
  Without a camera (`RigInfo.camera` None, e.g. a replay) the outputs are in the IMU global frame.
- quaternions (w, x, y, z), unit norm; local rotations child -> parent in SMPL joint order
  (`sim.body.skeleton.JOINT_NAMES`), as in `gt_joint_local_quat`; joint 0 carries the root
  orientation, so `local_quat[0]` equals `root_quat_cam` (pelvis body -> camera frame) up to sign.
- `root_pos_cam_m` is the pelvis joint position, so it equals `joint_pos_cam_m[0]`.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass, field

import numpy as np

from sim.body.anatomy import NUM_IMUS
from sim.body.skeleton import NUM_JOINTS
from sim.recordings.stream import CameraFrame, ImuSample, RigInfo

__all__ = ["CameraFrame", "Diagnostics", "Estimate", "Estimator", "ImuSample", "RigInfo"]


@dataclass(frozen=True)
class Diagnostics:
    """How an estimate was made at one step.

    sigma: mean keypoint confidence the estimator used (0..1; 0 without vision); branch_weight_vision:
    weight of the camera-frame branch in the fusion (0..1; RobustCap's blend of P2 over P1);
    contact_prob: (2,) left/right foot contact probability; feedback_p1 / feedback_t3: whether the
    feedback update of the root-frame network / the translation network fired at this step;
    imu_held: (6,) which sensors' samples were unusable at this step (dropped or non-finite) so
    their last usable value was held; camera_used: a camera frame entered this step's estimate;
    step_time_s: wall time of the step; extra: estimator-specific numbers (entries whose names end
    in `time_s` are timings, left out of determinism checks)."""

    sigma: float = 0.0
    branch_weight_vision: float = 0.0
    contact_prob: np.ndarray = field(default_factory=lambda: np.full(2, 0.5))
    feedback_p1: bool = False
    feedback_t3: bool = False
    imu_held: np.ndarray = field(default_factory=lambda: np.zeros(NUM_IMUS, bool))
    camera_used: bool = False
    step_time_s: float = 0.0
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Estimate:
    """The estimate at one IMU instant (float64 arrays; frames in the module docstring):
    local_quat (24, 4), root_quat_cam (4,), root_pos_cam_m (3,), joint_pos_cam_m (24, 3)."""

    time_s: float
    local_quat: np.ndarray
    root_quat_cam: np.ndarray
    root_pos_cam_m: np.ndarray
    joint_pos_cam_m: np.ndarray
    diagnostics: Diagnostics = field(default_factory=Diagnostics)

    SHAPES = {"local_quat": (NUM_JOINTS, 4), "root_quat_cam": (4,), "root_pos_cam_m": (3,),
              "joint_pos_cam_m": (NUM_JOINTS, 3)}


class Estimator(abc.ABC):
    """Base class of every estimator (scikit-learn / Gymnasium style: construct with settings,
    `reset` before each recording, `step` once per IMU sample).

    An estimator sees only what `reset` and `step` are given; it must keep running on anything
    the stream can hold (dropped or non-finite IMU samples, frames with zero confidences or
    keypoints far outside the image, no frames for seconds): hold what it must, flag it in the
    diagnostics, never return NaN. `estimator.check.check_estimator` tests all of this."""

    name: str = ""  # set by `estimator.registry.register`

    @abc.abstractmethod
    def reset(self, rig: RigInfo) -> None:
        """Forget everything and start a new recording with this rig (intrinsics, distortion,
        IMU-global-to-camera calibration, IMU rate)."""

    @abc.abstractmethod
    def step(self, imu: ImuSample, frame: CameraFrame | None) -> Estimate:
        """The estimate at `imu.time_s`, given this IMU sample and the camera frame delivered since
        the previous step (the latest one if several were; None if none was)."""
