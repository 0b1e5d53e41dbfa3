"""Feed a recording's causal stream to an estimator and collect its estimates as arrays.

Only `recording.stream()` is read (never the ground truth). Steps are the IMU samples; a camera
frame is passed at the first IMU step whose time is at or after its delivery time (within
`DELIVERY_TOLERANCE_S`, so that an exposure + latency that lands on an IMU tick by arithmetic is
not pushed to the next one), and only the latest frame if several arrived since the previous
step. Frames delivered after the last IMU sample are never passed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from sim.errors import ConfigError
from sim.recordings.stream import CameraFrame, CausalStream, ImuSample

from estimator.interface import Estimate, Estimator

DELIVERY_TOLERANCE_S = 1e-9

Step = tuple[ImuSample, "CameraFrame | None"]


def causal_steps(stream: CausalStream | Iterable[ImuSample | CameraFrame]) -> list[Step]:
    """(IMU sample, latest camera frame delivered since the previous step or None) per IMU
    sample, from a causal stream (or any iterable of its items in delivery order)."""
    imus: list[ImuSample] = []
    frames: list[CameraFrame] = []
    for item in stream:
        (imus if isinstance(item, ImuSample) else frames).append(item)
    if not imus:
        raise ConfigError("causal_steps: the stream holds no IMU sample (an estimator steps on the IMU clock)")
    times = np.array([s.time_s for s in imus])
    at = np.searchsorted(times, np.array([f.delivered_s for f in frames]) - DELIVERY_TOLERANCE_S, side="left")
    passed: list[CameraFrame | None] = [None] * len(imus)
    for f, k in zip(frames, at.tolist()):  # delivery order: a later frame replaces an earlier one
        if k < len(imus):
            passed[k] = f
    return list(zip(imus, passed))


@dataclass(frozen=True)
class EstimateSequence:
    """Estimates stacked over T steps on the IMU clock (shapes with a leading T), with the
    camera frame index passed at each step (-1: none) and the diagnostics as arrays; `extra`
    holds the per-step extras that every step reported, stacked."""

    name: str
    time_s: np.ndarray
    local_quat: np.ndarray
    root_quat_cam: np.ndarray
    root_pos_cam_m: np.ndarray
    joint_pos_cam_m: np.ndarray
    frame_index: np.ndarray
    sigma: np.ndarray
    branch_weight_vision: np.ndarray
    contact_prob: np.ndarray
    feedback_p1: np.ndarray
    feedback_t3: np.ndarray
    imu_held: np.ndarray
    camera_used: np.ndarray
    step_time_s: np.ndarray
    extra: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.time_s)


def stack_estimates(estimates: list[Estimate], frame_index: np.ndarray, name: str = "") -> EstimateSequence:
    """An EstimateSequence from per-step estimates."""
    d = [e.diagnostics for e in estimates]
    common = set(d[0].extra).intersection(*(x.extra for x in d[1:])) if d else set()
    extra = {}
    for k in sorted(common):
        try:
            extra[k] = np.array([x.extra[k] for x in d], dtype=float)
        except (TypeError, ValueError):
            continue  # not numbers: left out of the stacked form
    return EstimateSequence(
        name=name,
        time_s=np.array([e.time_s for e in estimates], float),
        local_quat=np.array([e.local_quat for e in estimates], float),
        root_quat_cam=np.array([e.root_quat_cam for e in estimates], float),
        root_pos_cam_m=np.array([e.root_pos_cam_m for e in estimates], float),
        joint_pos_cam_m=np.array([e.joint_pos_cam_m for e in estimates], float),
        frame_index=np.asarray(frame_index, np.int64),
        sigma=np.array([x.sigma for x in d], float),
        branch_weight_vision=np.array([x.branch_weight_vision for x in d], float),
        contact_prob=np.array([x.contact_prob for x in d], float),
        feedback_p1=np.array([x.feedback_p1 for x in d], bool),
        feedback_t3=np.array([x.feedback_t3 for x in d], bool),
        imu_held=np.array([x.imu_held for x in d], bool),
        camera_used=np.array([x.camera_used for x in d], bool),
        step_time_s=np.array([x.step_time_s for x in d], float),
        extra=extra,
    )


def run_steps(est: Estimator, rig, steps: list[Step]) -> list[Estimate]:
    """reset(rig), then one step per (IMU sample, frame); the raw estimates."""
    est.reset(rig)
    return [est.step(imu, frame) for imu, frame in steps]


def run_estimator(est: Estimator, recording) -> EstimateSequence:
    """Run `est` over `recording.stream()` (or a CausalStream given directly): reset, then one
    step per IMU sample; the estimates stacked."""
    if not isinstance(est, Estimator):
        raise ConfigError(f"run_estimator: give an estimator.interface.Estimator, not {type(est).__name__}")
    stream = recording if isinstance(recording, CausalStream) else recording.stream()
    steps = causal_steps(stream)
    out = run_steps(est, stream.rig, steps)
    index = np.array([-1 if f is None else f.index for _, f in steps])
    return stack_estimates(out, index, getattr(est, "name", "") or type(est).__name__)
