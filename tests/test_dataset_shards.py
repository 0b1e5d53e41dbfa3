"""Dataset shards (sim.datasets.shards): round trip against the recordings, plain np.load, byte
determinism, atomic writes, and one named DatasetError for every kind of damaged file."""

from __future__ import annotations

import json
import re
import shutil
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from sim.capture.faults import Fault
from sim.capture.session import default_scene, simulate
from sim.capture.spec import MotionSpec, SessionSpec
from sim.datasets.shards import (ENTRY_ORDER, SHARD_ARRAYS, SHARD_FORMAT_VERSION, file_sha256, read_shard,
                                 session_arrays, session_info, shard_name, write_shard)
from sim.errors import DatasetError

REPO = Path(__file__).resolve().parents[1]


def faulty_spec(seed: int) -> SessionSpec:
    """A 3 s walk seen by a 25 fps camera with 45 ms latency, dropping frames and off for 0.5 s."""
    motion = MotionSpec(procedural="walk 3 s", seed=seed)
    scene = default_scene(motion.build(SessionSpec(motion=motion).body))
    camera = replace(scene.cameras[0], fps=25.0, latency_s=0.045)
    faults = (Fault("frame_drops", start_s=0.0, params={"probability": 0.3}),
              Fault("camera_off", start_s=1.0, duration_s=0.5))
    return SessionSpec(motion=motion, scene=replace(scene, cameras=(camera,)), faults=faults, seed=seed)


@pytest.fixture(scope="module")
def sessions():
    """Three short sessions (specs, recordings): two default-scene clips and a faulty camera."""
    specs = [SessionSpec(motion=MotionSpec(procedural="walk 3 s", seed=1), seed=1),
             SessionSpec(motion=MotionSpec(procedural="jog 3 s", seed=2), seed=2),
             faulty_spec(3)]
    return [(spec, simulate(spec)) for spec in specs]


@pytest.fixture(scope="module")
def pairs(sessions):
    return [(session_info(spec.to_dict(), rec, "train", k, f"procedural:test:{k}"), session_arrays(rec))
            for k, (spec, rec) in enumerate(sessions)]


@pytest.fixture(scope="module")
def shard_path(pairs, tmp_path_factory):
    path = tmp_path_factory.mktemp("shards") / shard_name("train", 0)
    write_shard(path, pairs)
    return path


def test_round_trip_equals_the_recordings(sessions, shard_path):
    shard = read_shard(shard_path, verify_sha256=file_sha256(shard_path))
    assert len(shard) == 3
    for k, (spec, rec) in enumerate(sessions):
        a, info = shard.arrays(k), shard.sessions[k]
        obs, gt = rec.observations(), rec.ground_truth()
        np.testing.assert_array_equal(a["time_s"], obs.imu.time_s)  # times stay float64
        np.testing.assert_array_equal(a["cam_delivered_s"], obs.camera.delivered_s)
        np.testing.assert_array_equal(a["imu_orientation"], obs.imu.orientation.astype(np.float32))
        np.testing.assert_array_equal(a["gt_joint_pos_m"], gt.gt_joint_pos_m.astype(np.float32))
        np.testing.assert_array_equal(a["cam_keypoints_px"], obs.camera.keypoints_px.astype(np.float32))
        np.testing.assert_array_equal(a["imu_valid"], obs.imu.valid)
        np.testing.assert_array_equal(a["cam_phase"], gt.cam_phase)
        np.testing.assert_array_equal(a["fault_any"], gt.fault_active.any(axis=1))
        assert all(a[n].dtype == np.dtype(s.dtype) for n, s in SHARD_ARRAYS.items())
        assert info["frames"] == rec.num_frames and info["camera_frames"] == len(obs.camera.exposure_s)
        assert SessionSpec.from_dict(info["spec"]) == SessionSpec.from_dict(spec.to_dict())
        np.testing.assert_allclose(info["meta"]["K"], obs.camera.intrinsics.K)
        np.testing.assert_allclose(info["meta"]["camera_rotation_cam_to_world"], gt.camera_rotation_cam_to_world)
    assert sessions[2][1].streams["cam_frame_valid"].mean() < 0.8  # the faulty camera lost frames
    assert shard.sessions[2]["meta"]["latency_s"] == 0.045 and shard.sessions[2]["meta"]["fps"] == 25.0


def test_memory_mapped_read_matches(shard_path):
    full, mapped = read_shard(shard_path), read_shard(shard_path, mmap=True)
    assert isinstance(mapped.data["gt_joint_pos_m"], np.memmap)
    for name in SHARD_ARRAYS:
        np.testing.assert_array_equal(full.data[name], mapped.data[name])


def test_plain_numpy_and_json_open_it(shard_path, pairs):
    with np.load(shard_path, allow_pickle=False) as z:
        assert set(z.files) == set(ENTRY_ORDER)
        infos = json.loads(z["sessions.json"].tobytes().decode("utf-8"))
        off = z["imu_frame_offsets"]
        assert int(z["shard_format_version"]) == SHARD_FORMAT_VERSION
        np.testing.assert_array_equal(z["gt_root_pos_m"][off[1]:off[2]], pairs[1][1]["gt_root_pos_m"])
    assert [i["clip_id"] for i in infos] == [p[0]["clip_id"] for p in pairs]
    assert all(zi.compress_type == zipfile.ZIP_STORED for zi in zipfile.ZipFile(shard_path).infolist())


def test_two_writes_give_identical_bytes(pairs, shard_path, tmp_path):
    again = tmp_path / "again.npz"
    sha = write_shard(again, pairs)
    assert sha == file_sha256(again) == file_sha256(shard_path)
    assert again.read_bytes() == shard_path.read_bytes()
    assert write_shard(tmp_path / "two.npz", pairs[:2]) != sha


def _damaged(src: Path, dst: Path, how) -> Path:
    data = bytearray(src.read_bytes())
    dst.write_bytes(how(data))
    return dst


def test_damaged_files_are_named_errors(shard_path, tmp_path):
    sha = file_sha256(shard_path)
    size = shard_path.stat().st_size
    mid = size // 2  # inside the bulk arrays: only the zip CRC (or the sha) can see a flipped byte

    def flip(d):
        d[mid] ^= 0x40
        return bytes(d)

    cases = {"truncated": lambda d: bytes(d[: int(size * 0.6)]),
             "partial": lambda d: bytes(d[:100]),
             "flipped": flip,
             "empty": lambda d: b""}
    for name, how in cases.items():
        path = _damaged(shard_path, tmp_path / f"{name}.npz", how)
        with pytest.raises(DatasetError, match=re.escape(str(path))):
            read_shard(path)
    flipped = tmp_path / "flipped.npz"
    with pytest.raises(DatasetError, match="sha256"):
        read_shard(flipped, verify_sha256=sha)
    with pytest.raises(DatasetError, match="does not match"):
        read_shard(shard_path, verify_sha256="0" * 64)
    with pytest.raises(DatasetError, match="no such shard file"):
        read_shard(tmp_path / "absent.npz")


def _rezip(src: Path, dst: Path, edit) -> Path:
    """A copy of shard `src` with its entries passed through `edit(name, array) -> array | None`."""
    with np.load(src) as z:
        arrays = {n: z[n] for n in z.files}
    with zipfile.ZipFile(dst, "w") as zf:
        for name, a in arrays.items():
            a = edit(name, a)
            if a is not None:
                with zf.open(name + ".npy", "w") as f:
                    np.lib.format.write_array(f, a)
    return dst


def test_inconsistent_contents_are_named_errors(shard_path, tmp_path):
    cases = {
        "missing entries gt_root_quat": lambda n, a: None if n == "gt_root_quat" else a,
        "dtype float64": lambda n, a: a.astype(np.float64) if n == "imu_orientation" else a,
        "expected \\(543, 24, 3\\)": lambda n, a: a[:-1] if n == "gt_joint_pos_m" else a,
        "inconsistent": lambda n, a: a + np.array([0, 1, 1, 1]) if n == "imu_frame_offsets" else a,
        "frames per session": lambda n, a: np.array([0, 100, 300, a[-1]]) if n == "imu_frame_offsets" else a,
        "not UTF-8 JSON": lambda n, a: a[:-3] if n == "sessions.json" else a,
    }
    frames = int(np.load(shard_path)["time_s"].shape[0])
    assert frames == 543  # three 3 s clips at 60 Hz (the pattern above)
    for k, (problem, edit) in enumerate(cases.items()):
        path = _rezip(shard_path, tmp_path / f"bad{k}.npz", edit)
        with pytest.raises(DatasetError, match=re.escape(str(path)) + ".*" + problem):
            read_shard(path)


def test_a_failed_write_leaves_nothing_half_written(pairs, shard_path, tmp_path):
    info, arrays = pairs[0]
    bad = dict(arrays, gt_joint_pos_m=arrays["gt_joint_pos_m"][:, :23])
    target = tmp_path / "train-00001.npz"
    with pytest.raises(DatasetError, match=r"session 1: array 'gt_joint_pos_m' has shape"):
        write_shard(target, [pairs[1], (info, bad)])
    assert list(tmp_path.iterdir()) == []
    shutil.copy(shard_path, target)  # an existing shard survives a failed rewrite
    with pytest.raises(DatasetError, match="NaN"):
        write_shard(target, [(info, dict(arrays, gt_root_pos_m=np.full_like(arrays["gt_root_pos_m"], np.nan)))])
    with pytest.raises(DatasetError, match="missing arrays cam_phase"):
        write_shard(target, [(info, {n: a for n, a in arrays.items() if n != "cam_phase"})])
    assert target.read_bytes() == shard_path.read_bytes() and len(list(tmp_path.iterdir())) == 1


def test_the_docs_list_every_entry():
    text = (REPO / "docs" / "DATASET.md").read_text(encoding="utf-8")
    section = text.split("## Shard format", 1)[1].split("\n## ", 1)[0]
    for name in ENTRY_ORDER:
        assert f"`{name}`" in section, name
