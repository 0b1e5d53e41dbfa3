"""The estimator interface: every registered estimator passes check_estimator, the check catches
estimators that break the contract, the registry answers bad names, run_estimator passes camera
frames at the right IMU steps, the 6D convention is Zhou et al.'s, and the imu_segments baseline
does what it says on an ideal session."""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest
import torch

import estimator
from estimator import Diagnostics, Estimate, Estimator, EstimatorCheckError, check_estimator, make, names, register, run_estimator, unregister
from estimator.check import check_sessions
from estimator.registry import tags
from estimator.rotations import matrix_to_quat_wxyz, matrix_to_sixd, quat_wxyz_to_matrix, sixd_to_matrix
from sim.body.anatomy import IMU_NAMES, ROOT_IMU_INDEX, imu_sites
from sim.body.kinematics import forward_kinematics
from sim.body.skeleton import JOINT_INDEX, NUM_JOINTS, Skeleton
from sim.capture.faults import Fault
from sim.capture.session import SensorSetup, simulate
from sim.errors import ConfigError, TestbedError
from sim.frames import matrix_to_quat, quat_conjugate, quat_multiply, quat_rotate, quat_to_matrix
from sim.motions.procedural.library import make_clip
from sim.recordings.recording import Recording
from sim.world.camera import PinholeCamera
from sim.world.scene import Scene

PELVIS_MOUNT = imu_sites(Skeleton())[ROOT_IMU_INDEX].quat
REST = Skeleton().rest_joint_positions()


class RootOnly(Estimator):
    """The smallest estimator that keeps the contract: the pelvis from its IMU in the camera frame,
    every other joint at rest, the pelvis held 3 m in front of the camera (the docs' example)."""

    def reset(self, rig):
        cal = np.eye(3) if rig.imu_global_to_camera is None else rig.imu_global_to_camera
        self.to_cam = matrix_to_quat(cal)
        self.pelvis = np.array([1.0, 0.0, 0.0, 0.0])  # body -> IMU global until a usable sample

    def step(self, imu, frame):
        q = imu.orientation[ROOT_IMU_INDEX]
        usable = imu.valid & np.isfinite(imu.orientation).all(-1) & np.isfinite(imu.free_accel_mps2).all(-1)
        if usable[ROOT_IMU_INDEX]:
            self.pelvis = quat_multiply(q, quat_conjugate(PELVIS_MOUNT))
        root = quat_multiply(self.to_cam, self.pelvis)
        local = np.tile([1.0, 0.0, 0.0, 0.0], (NUM_JOINTS, 1))
        local[0] = root
        pos = np.array([0.0, 0.0, 3.0])
        joints = pos + quat_rotate(root, REST)  # forward kinematics with every other joint at rest
        return Estimate(imu.time_s, local, root.copy(), pos, joints, Diagnostics(imu_held=~usable))


# ---- faulty estimators: each breaks one rule -------------------------------------------------------

class EmitsNaN(RootOnly):
    def step(self, imu, frame):
        e = super().step(imu, frame)
        if not np.isfinite(imu.orientation).all():
            return dataclasses.replace(e, root_pos_cam_m=np.full(3, np.nan))
        return e


class PeeksAtFuture(RootOnly):
    """Finds the list of steps its caller iterates over and reads the next IMU sample."""

    def step(self, imu, frame):
        e = super().step(imu, frame)
        f = sys._getframe(1)
        while f is not None:
            steps = f.f_locals.get("steps")
            if isinstance(steps, list) and steps and isinstance(steps[0], tuple):
                k = next((i for i, s in enumerate(steps) if s[0] is imu), None)
                if k is not None and k + 1 < len(steps):
                    x = float(np.nan_to_num(steps[k + 1][0].free_accel_mps2, posinf=0.0, neginf=0.0).sum()) * 1e-3
                    return dataclasses.replace(e, root_pos_cam_m=e.root_pos_cam_m + x,
                                               joint_pos_cam_m=e.joint_pos_cam_m + x)
                break
            f = f.f_back
        return e


class NonDeterministic(RootOnly):
    def reset(self, rig):
        super().reset(rig)
        self.rng = np.random.default_rng()  # no seed

    def step(self, imu, frame):
        e = super().step(imu, frame)
        return dataclasses.replace(e, diagnostics=dataclasses.replace(e.diagnostics, sigma=float(self.rng.random())))


class WrongShapes(RootOnly):
    def step(self, imu, frame):
        e = super().step(imu, frame)
        return dataclasses.replace(e, local_quat=e.local_quat[1:])


class WorldFrame(RootOnly):
    """Forgets the calibration: its root orientation is in the IMU global frame."""

    def reset(self, rig):
        super().reset(rig)
        self.to_cam = np.array([1.0, 0.0, 0.0, 0.0])


class DoesNotFlagHeld(RootOnly):
    def step(self, imu, frame):
        e = super().step(imu, frame)
        return dataclasses.replace(e, diagnostics=Diagnostics())


class ReadsGroundTruth(RootOnly):
    recording: Recording | None = None

    def step(self, imu, frame):
        e = super().step(imu, frame)
        if ReadsGroundTruth.recording is not None:
            pos = ReadsGroundTruth.recording["gt_root_pos_m"][imu.index]
            e = dataclasses.replace(e, root_pos_cam_m=pos, joint_pos_cam_m=e.joint_pos_cam_m - e.root_pos_cam_m + pos)
        return e


class ForgetsReset(RootOnly):
    """Counts steps across recordings: its output depends on what it saw before reset."""

    def __init__(self):
        self.count = 0

    def step(self, imu, frame):
        self.count += 1
        e = super().step(imu, frame)
        return dataclasses.replace(e, diagnostics=dataclasses.replace(e.diagnostics, extra={"count": self.count}))


class ReturnsPlainDict(RootOnly):
    def step(self, imu, frame):
        return dataclasses.asdict(super().step(imu, frame))


class ReturnsItsState(RootOnly):
    """Returns a view of its own position buffer and moves it in place afterwards."""

    def reset(self, rig):
        super().reset(rig)
        self.pos = np.array([0.0, 0.0, 3.0])

    def step(self, imu, frame):
        e = super().step(imu, frame)
        self.pos += 1e-3
        return dataclasses.replace(e, root_pos_cam_m=self.pos, joint_pos_cam_m=e.joint_pos_cam_m - e.root_pos_cam_m + self.pos)


@pytest.fixture(scope="module")
def recording():
    """2 s of walking, ideal IMUs and detector, camera at 30 fps with 50 ms latency and frame drops."""
    walk = make_clip("walk", seed=4, duration_s=2.0, speed_mps=1.0)
    camera = PinholeCamera(width=320, height=240, fov_deg=75, position_m=(1.2, 4.5, 1.4), look_at_m=(1.2, 0.0, 0.9),
                           fps=30.0, latency_s=0.05)
    setup = SensorSetup(scene=Scene(cameras=(camera,)), imu="ideal", detector="ideal",
                        faults=(Fault("frame_drops", start_s=0.0, params={"probability": 0.3}),))
    return simulate(walk, setup, seed=5)


def _weights_missing(name: str) -> bool:
    """A RobustCap-family estimator whose trained weights are not shipped yet (issue 9); here it is
    checked once they ship (tests/test_robustcap_online.py checks `robustcap` on quick weights)."""
    if "robustcap" not in tags(name):
        return False
    from estimator.robustcap import ESTIMATORS
    from estimator.robustcap.online import weights_path

    return not weights_path(ESTIMATORS[name][1]).is_file()


@pytest.mark.parametrize("name", names())
def test_every_registered_estimator_passes_the_check(name):
    if _weights_missing(name):
        pytest.skip(f"'{name}': trained weights not shipped yet (issue 9); "
                    "tests/test_robustcap_online.py checks robustcap on quick weights")
    check_estimator(name)


def test_the_smallest_contract_keeping_estimator_passes():
    check_estimator(RootOnly)


@pytest.mark.parametrize("cls,match", [
    (EmitsNaN, "root_pos_cam_m holds NaN or inf"),
    (PeeksAtFuture, "causality: changing the inputs after step"),
    (NonDeterministic, "determinism: two fresh instances differ at step 0: diagnostics.sigma"),
    (WrongShapes, "expected float64 (24, 4)"),
    (WorldFrame, "deg (median) from the truth's in the camera frame"),
    (DoesNotFlagHeld, "had a dropped or non-finite sample but imu_held does not flag them"),
    (ReadsGroundTruth, "Recording.__getitem__ was called while the estimator ran"),
    (ForgetsReset, "reset: an instance reset after another recording differs"),
    (ReturnsItsState, "changed after it was returned"),
    (ReturnsPlainDict, "step returned dict, not an Estimate"),
])
def test_check_catches_estimators_that_break_the_contract(cls, match, recording):
    ReadsGroundTruth.recording = recording
    try:
        with pytest.raises(EstimatorCheckError) as info:
            check_estimator(cls)
    finally:
        ReadsGroundTruth.recording = None
    assert any(match in f for f in info.value.failures), str(info.value)
    assert isinstance(info.value, TestbedError)


def test_registry_names_and_errors():
    assert "imu_segments" in names() and "imu_segments" in names("baseline")
    with pytest.raises(ConfigError, match="did you mean 'imu_segments'"):
        make("imu_segment")
    with pytest.raises(ConfigError, match="already registered"):
        register("imu_segments", RootOnly)
    with pytest.raises(ConfigError, match="lower-case identifier"):
        register("Root Only", RootOnly)

    @register("test_root_only_factory", tags=("test",))
    def factory(depth_m: float = 3.0):
        return RootOnly()

    try:
        est = make("test_root_only_factory", depth_m=2.0)
        assert isinstance(est, RootOnly) and est.name == "test_root_only_factory"
        assert names("test") == ("test_root_only_factory",)
        register("test_not_an_estimator", lambda: object())
        with pytest.raises(ConfigError, match="not an estimator.interface.Estimator"):
            make("test_not_an_estimator")
    finally:
        unregister("test_root_only_factory")
        unregister("test_not_an_estimator")
    assert "test_root_only_factory" not in names()
    with pytest.raises(ConfigError, match="imu_segments: upper_arm_toward_forearm"):
        make("imu_segments", upper_arm_toward_forearm=2.0)
    with pytest.raises(ConfigError, match="estimator 'imu_segments': .*'arm_weight'.*its settings: upper_arm_toward_forearm"):
        make("imu_segments", arm_weight=1.0)


def test_run_estimator_passes_each_frame_at_its_delivery_step(recording):
    seq = run_estimator(make("imu_segments"), recording)
    obs = recording.observations()
    t = obs.imu.time_s
    np.testing.assert_array_equal(seq.time_s, t)
    cam = obs.camera
    expected = np.full(len(t), -1)
    for f in np.flatnonzero(cam.frame_valid):  # the first IMU step at or after delivery; the latest wins
        later = np.flatnonzero(t >= cam.delivered_s[f] - 1e-9)
        if len(later):
            expected[later[0]] = f
    np.testing.assert_array_equal(seq.frame_index, expected)
    passed = seq.frame_index >= 0
    assert 0.25 < passed.mean() < 0.45  # a 30 Hz camera on 60 Hz IMUs, 30 % of frames dropped
    assert not cam.frame_valid.all() and (~cam.frame_valid[seq.frame_index[passed]]).sum() == 0
    # latency: no frame is passed before it was delivered, nor before exposure + 50 ms
    assert (cam.delivered_s[seq.frame_index[passed]] <= t[passed] + 1e-9).all()
    assert (cam.exposure_s[seq.frame_index[passed]] <= t[passed] - 0.05 + 1e-9).all()
    assert seq.local_quat.shape == (len(t), NUM_JOINTS, 4) and seq.imu_held.shape == (len(t), 6)


def test_imu_segments_on_an_ideal_session(recording):
    """Exact segments from their sensors; translation from the keypoints within centimetres."""
    seq = run_estimator(make("imu_segments"), recording)
    gt = recording.ground_truth()
    r_cw = gt.camera_rotation_cam_to_world
    true_global = matrix_to_quat(r_cw.T @ quat_to_matrix(gt.gt_joint_global_quat))
    est_global, _ = forward_kinematics(Skeleton(), seq.root_pos_cam_m, seq.local_quat)
    err = np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(est_global * true_global, -1)), 0, 1)))
    for joint in ("pelvis", "head", "l_elbow", "r_elbow", "l_knee", "r_knee"):
        assert np.median(err[:, JOINT_INDEX[joint]]) < 0.01, joint  # ideal sensors, nominal straps: 0
    assert 10 < np.median(err[:, JOINT_INDEX["l_shoulder"]]) < 60  # interpolated: not exact
    true_root = (gt.gt_root_pos_m - gt.camera_position_m) @ r_cw
    te = np.linalg.norm(seq.root_pos_cam_m - true_root, axis=-1)
    solved = seq.camera_used
    assert solved.mean() > 0.3  # most delivered frames solve the translation
    assert np.median(te[solved]) < 0.15  # measured 5-7 cm on ideal sessions (mean-shape body)
    assert (seq.branch_weight_vision[solved] == 1).all() and (seq.sigma[solved] > 0.5).all()


def test_check_sessions_are_real_and_camera_slower_than_imus():
    ideal, xsens = check_sessions()
    for s in (ideal, xsens):
        assert s.rig.imu_rate_hz == 60 and s.rig.camera.fps == 30 and s.rig.camera.latency_s == 0.05
        with_frame = sum(f is not None for _, f in s.steps)
        assert 0.4 < with_frame / len(s.steps) <= 0.5
    assert not np.array_equal(ideal.steps[10][0].orientation, xsens.steps[10][0].orientation)


def test_sixd_is_zhou_columns_and_quaternions_are_wxyz():
    rng = np.random.default_rng(0)
    from scipy.spatial.transform import Rotation

    r = torch.tensor(Rotation.random(8, random_state=1).as_matrix())
    d6 = matrix_to_sixd(r)
    torch.testing.assert_close(d6[:, :3], r[:, :, 0])
    torch.testing.assert_close(d6[:, 3:], r[:, :, 1])
    torch.testing.assert_close(sixd_to_matrix(d6), r)
    torch.testing.assert_close(sixd_to_matrix(d6 * torch.tensor(rng.uniform(0.5, 2.0, (8, 1)))), r)
    q = matrix_to_quat_wxyz(r)
    np.testing.assert_allclose(q.numpy(), matrix_to_quat(r.numpy()), atol=1e-12)
    torch.testing.assert_close(quat_wxyz_to_matrix(q), r)
    assert estimator.Estimator is Estimator and IMU_NAMES[ROOT_IMU_INDEX] == "pelvis"
