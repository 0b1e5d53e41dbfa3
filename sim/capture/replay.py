"""Kinematic replay: drive the MuJoCo humanoid through a motion and read its sensors.

Velocities and accelerations come from finite differences of qpos with `mj_differentiatePos`
(half-step velocities, so qacc is the compact second difference), then `mj_inverse` evaluates the
model at (qpos, qvel, qacc) so the accelerometers see the true accelerations; `mj_forward` would
overwrite qacc with free-fall dynamics (FACTS.md section 3).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from functools import lru_cache
from importlib import metadata

import mujoco
import numpy as np

from sim.body import anatomy
from sim.errors import ConfigError
from sim.frames import GRAVITY_VECTOR_MPS2, quat_rotate
from sim.body.humanoid import SENSOR_DIM, Humanoid, build_world, qpos_from_pose
from sim.body.kinematics import attached_points, foot_contacts
from sim.motions.motion import Motion
from sim.recordings.recording import SCHEMA_VERSION, Recording
from sim.body.skeleton import JOINT_INDEX, Skeleton

# Frames replayed either side of a chunk: qacc at the clip's ends copies its neighbour's second
# difference (3 frames), foot speed is a central difference (1 frame); 2 covers both.
CHUNK_MARGIN = 2
# Frames per chunk of a streamed replay: 20 s at 60 Hz, about 100 MB of working arrays.
CHUNK_FRAMES = 1200
_PACKAGES = ("mujoco", "dm-control", "numpy", "scipy", "torch", "pytorch-kinematics")


@lru_cache(maxsize=1)
def _versions() -> tuple[tuple[str, str], ...]:
    out = []
    for name in _PACKAGES:
        try:
            out.append((name, metadata.version(name)))
        except metadata.PackageNotFoundError:
            out.append((name, "absent"))
    return tuple(out)


def package_versions() -> dict[str, str]:
    return dict(_versions())


def finite_differences(model: mujoco.MjModel, qpos: np.ndarray, fps: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """qvel and qacc (T, nv): central velocity from two half-step velocities, and their difference."""
    T = qpos.shape[0]
    dt = 1.0 / fps
    half = np.empty((T - 1, model.nv))
    for k in range(T - 1):
        mujoco.mj_differentiatePos(model, half[k], dt, qpos[k], qpos[k + 1])
    qvel = np.empty((T, model.nv))
    qvel[1:-1] = 0.5 * (half[1:] + half[:-1])
    qvel[0], qvel[-1] = half[0], half[-1]
    qacc = np.empty((T, model.nv))
    qacc[1:-1] = (half[1:] - half[:-1]) / dt
    qacc[0], qacc[-1] = qacc[1] if T > 2 else 0.0, qacc[-2] if T > 2 else 0.0
    return qvel, qacc


# The sensor types whose readings `_sensor_pass` gives exactly as `mj_inverse` does (none of them
# reads contacts, actuators or constraint forces).
_KINEMATIC_SENSORS = frozenset(int(t) for t in (mujoco.mjtSensor.mjSENS_ACCELEROMETER, mujoco.mjtSensor.mjSENS_GYRO,
                                                mujoco.mjtSensor.mjSENS_FRAMEQUAT,
                                                mujoco.mjtSensor.mjSENS_MAGNETOMETER))


# `_sensor_pass` clears MuJoCo's "cacc is up to date" flag; a MuJoCo without it gets `mj_inverse`.
_HAS_RNEPOST_FLAG = hasattr(mujoco.MjData(mujoco.MjModel.from_xml_string("<mujoco/>")), "flg_rnepost")


def _sensors_only(model: mujoco.MjModel) -> bool:
    """Whether every sensor of `model` is one `_sensor_pass` evaluates (exactly)."""
    return _HAS_RNEPOST_FLAG and set(model.sensor_type.tolist()) <= _KINEMATIC_SENSORS


def _sensor_pass(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """What the replay reads of `mj_inverse` (body and site poses, sensors at the given qpos, qvel,
    qacc), without the inverse dynamics and collisions it does not use: positions, then
    velocities, then accelerations (cacc from the given qacc by `mj_rnePostConstraint`, which
    `mj_sensorAcc` runs when `flg_rnepost` is clear). Same numbers as `mj_inverse`, bit for bit
    (tests/test_pipeline_speed_paths.py holds the two together), at about a third of its cost."""
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_sensorPos(model, data)
    mujoco.mj_comVel(model, data)
    mujoco.mj_sensorVel(model, data)
    data.flg_rnepost = 0
    mujoco.mj_sensorAcc(model, data)


class Replayer:
    """Builds the world for one subject once and replays motions through it."""

    def __init__(self, humanoid: Humanoid | None = None, skeleton: Skeleton | None = None):
        self.humanoid = humanoid or build_world(skeleton)
        self.data = mujoco.MjData(self.humanoid.model)
        self._surface_bodies, self._surface_offsets = anatomy.surface_points(self.humanoid.skeleton)

    def replay(self, motion: Motion, imu_rate_hz: float | None = None,
               chunk_frames: int | None = None) -> Recording:
        """The whole motion as one Recording. `chunk_frames`: simulate that many frames at a time
        (the result is identical, byte for byte; see `replay_chunks`)."""
        motion = self.prepare(motion, imu_rate_hz)
        parts = [streams for _, _, streams in self.replay_chunks(motion, chunk_frames)]
        streams = parts[0] if len(parts) == 1 else {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        return Recording(streams=streams, meta=self.meta(motion))

    def prepare(self, motion: Motion, imu_rate_hz: float | None = None) -> Motion:
        """The motion at the IMU rate, checked against this humanoid's body shape."""
        if imu_rate_hz is not None and abs(imu_rate_hz - motion.fps) > 1e-9:
            motion = motion.resample(imu_rate_hz)
        if motion.shape != self.humanoid.skeleton.shape:
            raise ValueError(f"motion '{motion.name}' was made for {motion.shape}, the humanoid is "
                             f"{self.humanoid.skeleton.shape}; build the Replayer with Skeleton(motion.shape)")
        return motion

    def replay_chunks(self, motion: Motion, chunk_frames: int | None = None
                      ) -> Iterator[tuple[int, int, dict[str, np.ndarray]]]:
        """(start, stop, streams of frames start..stop-1) for consecutive chunks of `chunk_frames`
        (None: the whole clip), so that a long session never holds its whole ground truth. Each
        chunk is replayed with a margin of `CHUNK_MARGIN` frames either side, so the finite
        differences (qvel, qacc, foot speed) see the same neighbours as in a whole-clip replay: the
        chunks put together are the whole replay exactly."""
        T = motion.num_frames
        step = T if chunk_frames is None else int(chunk_frames)
        if step < 1:
            raise ConfigError(f"chunk_frames={chunk_frames!r}: give a whole number of frames >= 1")
        for start in range(0, T, step):
            stop = min(start + step, T)
            lo, hi = max(start - CHUNK_MARGIN, 0), min(stop + CHUNK_MARGIN, T)
            streams = self._replay_window(motion, lo, hi)
            inner = slice(start - lo, stop - lo)
            yield start, stop, {k: v[inner] if inner != slice(0, hi - lo) else v for k, v in streams.items()}

    def _replay_window(self, motion: Motion, lo: int, hi: int) -> dict[str, np.ndarray]:
        """Every stream of frames lo..hi-1; exact for all but a window edge that is not the clip's."""
        h, m, d = self.humanoid, self.humanoid.model, self.data
        quats = motion.local_quats[lo:hi]
        qpos = qpos_from_pose(h, motion.root_pos_m[lo:hi], quats[:, 0], quats)
        qvel, qacc = finite_differences(m, qpos, motion.fps)
        T = hi - lo
        sensordata = np.empty((T, m.nsensordata))
        xpos = np.empty((T, m.nbody, 3))
        xquat = np.empty((T, m.nbody, 4))
        site_xpos = np.empty((T, m.nsite, 3))
        evaluate = _sensor_pass if _sensors_only(m) else mujoco.mj_inverse
        # MuJoCo's array views are costly to fetch: fetch each once
        d_qpos, d_qvel, d_qacc = d.qpos, d.qvel, d.qacc
        d_sensordata, d_xpos, d_xquat, d_site_xpos = d.sensordata, d.xpos, d.xquat, d.site_xpos
        for k in range(T):
            d_qpos[:] = qpos[k]
            d_qvel[:] = qvel[k]
            d_qacc[:] = qacc[k]
            evaluate(m, d)
            sensordata[k] = d_sensordata
            xpos[k] = d_xpos
            xquat[k] = d_xquat
            site_xpos[k] = d_site_xpos
        return self._assemble(motion, lo, hi, qpos, qvel, qacc, sensordata, xpos, xquat, site_xpos)

    def _sensor(self, sensordata: np.ndarray, kind: str) -> np.ndarray:
        adr = self.humanoid.sensor_adr[kind][:, None] + np.arange(SENSOR_DIM[kind])[None, :]
        return sensordata[:, adr]

    def _assemble(self, motion, lo, hi, qpos, qvel, qacc, sensordata, xpos, xquat, site_xpos
                  ) -> dict[str, np.ndarray]:
        h = self.humanoid
        skel = h.skeleton
        joint_pos = xpos[:, h.body_ids]
        joint_quat = xquat[:, h.body_ids]
        accel = self._sensor(sensordata, "accelerometer")
        quat_ideal = self._sensor(sensordata, "framequat")
        free_accel = quat_rotate(quat_ideal, accel) + GRAVITY_VECTOR_MPS2
        surface = attached_points(joint_quat, joint_pos, self._surface_bodies, self._surface_offsets,
                                  dtype=np.float32)  # stored as float32: cast block by block
        return {
            "time_s": np.arange(lo, hi) / motion.fps,
            "imu_accel_ideal_mps2": accel,
            "imu_gyro_ideal_radps": self._sensor(sensordata, "gyro"),
            "imu_quat_ideal": quat_ideal,
            "imu_mag_ideal_ut": self._sensor(sensordata, "magnetometer"),
            "imu_orientation": quat_ideal.copy(),
            "imu_free_accel_mps2": free_accel,
            "gt_root_pos_m": joint_pos[:, JOINT_INDEX["pelvis"]].copy(),
            "gt_root_quat": joint_quat[:, JOINT_INDEX["pelvis"]].copy(),
            "gt_joint_local_quat": motion.local_quats[lo:hi].copy(),
            "gt_joint_global_quat": joint_quat,
            "gt_joint_pos_m": joint_pos,
            "gt_foot_contact": foot_contacts(skel, joint_quat, joint_pos, motion.fps),
            "gt_landmark_pos_m": site_xpos[:, h.landmark_site_ids],
            "gt_surface_pos_m": surface,
            "gt_imu_pos_m": site_xpos[:, h.imu_site_ids],
            "gt_qpos": qpos,
            "gt_qvel": qvel,
            "gt_qacc": qacc,
        }

    def meta(self, motion: Motion) -> dict:
        """The metadata of a replay of `motion` (rates, names, motion, body, seeds, versions)."""
        h = self.humanoid
        meta = {
            "schema_version": SCHEMA_VERSION,
            "imu_rate_hz": float(motion.fps),
            "imu_names": list(anatomy.IMU_NAMES),
            "landmark_names": list(anatomy.LANDMARK_NAMES),
            "motion": {"name": motion.name, "fps": float(motion.fps), "frames": motion.num_frames,
                       "source": motion.source},
            "body_shape": vars(h.skeleton.shape).copy(),
            "seeds": {"motion": motion.source.get("seed")},
            "configuration": {"imu_model": "ideal", "gravity_mps2": float(-GRAVITY_VECTOR_MPS2[2]),
                              "magnetic_field_ut": h.model.opt.magnetic.tolist()},
            "package_versions": package_versions(),
        }
        meta.update(ideal_frames_meta(len(anatomy.IMU_NAMES)))
        return meta


def ideal_frames_meta(num_imus: int) -> dict:
    """The IMU global frame and calibration of an ideal replay, under the keys a session uses, so
    that every recording's `imu_orientation` means sensor -> IMU global frame: here the global frame
    is the world (no heading reset), the sensors sit exactly on their sites with no time offset,
    and the calibration is exact. There is no camera, so no IMU-global-to-camera rotation (None)."""
    return {"imu_global_to_world": [1.0, 0.0, 0.0, 0.0],
            "imu_misalignment": [[1.0, 0.0, 0.0, 0.0]] * num_imus,
            "imu_time_offset_s": [0.0] * num_imus,
            "calibration_imu_global_to_camera": None,
            "calibration_error_quat": [1.0, 0.0, 0.0, 0.0]}


def replay(motion: Motion, imu_rate_hz: float | None = None, out_path: str | os.PathLike | None = None
           ) -> Recording:
    """Replay one motion on a humanoid of the motion's own body shape. With `out_path` (.npz) the
    replay is streamed to that file `CHUNK_FRAMES` at a time, so memory does not grow with the
    clip's length, and the Recording returned maps the file (`sim.recordings.writer`)."""
    replayer = Replayer(skeleton=Skeleton(motion.shape))
    if out_path is None:
        return replayer.replay(motion, imu_rate_hz)
    from sim.recordings.writer import NpzWriter

    motion = replayer.prepare(motion, imu_rate_hz)
    with NpzWriter(out_path) as sink:
        for _, _, chunk in replayer.replay_chunks(motion, CHUNK_FRAMES):
            for name, values in chunk.items():
                sink.put(name, values)
        return sink.finish(replayer.meta(motion))
