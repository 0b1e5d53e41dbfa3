"""PyTorch readers (sim.datasets.reader): windows aligned on the IMU clock with camera frames attached
where they arrived, never across sessions; shuffled orders from (seed, epoch); DataLoader workers
sharing an epoch's windows exactly once."""

from __future__ import annotations

import json
import shutil
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

from sim.capture.faults import Fault
from sim.capture.session import default_scene, simulate
from sim.capture.spec import MotionSpec, SessionSpec
from sim.datasets.reader import WindowDataset, WindowStream, shard_files
from sim.datasets.shards import session_arrays, session_info, shard_name, write_shard
from sim.errors import ConfigError, DatasetError

WINDOW = 40


def _faulty(seed: int) -> SessionSpec:
    """A 3 s walk, 25 fps camera with 45 ms latency (not a multiple of the IMU period), frame drops."""
    motion = MotionSpec(procedural="walk 3 s", seed=seed)
    scene = default_scene(motion.build(SessionSpec(motion=motion).body))
    camera = replace(scene.cameras[0], fps=25.0, latency_s=0.045)
    return SessionSpec(motion=motion, scene=replace(scene, cameras=(camera,)), seed=seed,
                       faults=(Fault("frame_drops", start_s=0.0, params={"probability": 0.3}),))


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory):
    """A dataset folder: train shards 0 (two sessions) and 1 (one), val shard 0, and a manifest."""
    specs = {("train", 0): SessionSpec(motion=MotionSpec(procedural="walk 3 s", seed=1), seed=1),
             ("train", 1): _faulty(2),
             ("train", 2): SessionSpec(motion=MotionSpec(procedural="jog 2 s", seed=3), seed=3),
             ("val", 0): SessionSpec(motion=MotionSpec(procedural="walk 2 s", seed=4), seed=4)}
    recs = {key: simulate(spec) for key, spec in specs.items()}
    pairs = {key: (session_info(specs[key].to_dict(), rec, key[0], key[1], f"procedural:test:{key}"),
                   session_arrays(rec)) for key, rec in recs.items()}
    root = tmp_path_factory.mktemp("dataset")
    entries = []
    for split, shard, keys in (("train", 0, [("train", 0), ("train", 1)]), ("train", 1, [("train", 2)]),
                               ("val", 0, [("val", 0)])):
        name = shard_name(split, shard)
        entries.append({"file": name, "split": split, "shard": shard,
                        "sha256": write_shard(root / name, [pairs[k] for k in keys])})
    (root / "manifest.json").write_text(json.dumps({"format": 1, "shards": entries}))
    return root, recs


def _recording_of(item, recs):
    key = {(0, 0): ("train", 0), (0, 1): ("train", 1), (1, 0): ("train", 2)}[(int(item["shard"]), int(item["session"]))]
    return recs[key]


def test_windows_follow_the_recording_and_never_cross_sessions(dataset_dir):
    root, recs = dataset_dir
    ds = WindowDataset(root, split="train", window_frames=WINDOW, stride=25)
    per_session = Counter((int(k), int(i)) for k, i, _ in ds.index)
    assert per_session == {(0, 0): 6, (0, 1): 6, (1, 0): 4}  # (181 - 40) // 25 + 1 and (121 - 40) // 25 + 1
    for n in range(len(ds)):
        item = ds[n]
        rec = _recording_of(item, recs)
        s = int(item["start_frame"])
        assert s + WINDOW <= rec.num_frames
        t = rec.streams["time_s"][s:s + WINDOW]
        assert float(item["window_start_s"]) == t[0]
        np.testing.assert_allclose(item["time_s"].numpy(), t - t[0], atol=1e-6)
        np.testing.assert_array_equal(item["gt_root_pos_m"].numpy(), rec.streams["gt_root_pos_m"][s:s + WINDOW]
                                      .astype(np.float32))
        np.testing.assert_array_equal(item["imu_free_accel_mps2"].numpy(),
                                      rec.streams["imu_free_accel_mps2"][s:s + WINDOW].astype(np.float32))
        np.testing.assert_allclose(item["imu_global_to_camera"].numpy(),
                                   rec.meta["calibration_imu_global_to_camera"], atol=1e-6)
        np.testing.assert_allclose(item["K"].numpy(), rec.meta["camera"]["K"], rtol=1e-6)
    assert ds[0]["gt_joint_local_quat"].dtype == torch.float32 and ds[0]["cam_arrived"].dtype == torch.bool
    remapping = WindowDataset(root, split="train", window_frames=WINDOW, stride=25, max_open_shards=1)
    for n in (0, len(ds) - 1, 1, len(ds) - 2):  # shards 0, 1, 0, 1: each access maps its shard again
        a, b = ds[n], remapping[n]
        assert a.keys() == b.keys() and all(torch.equal(a[key], b[key]) for key in a)
    batch = next(iter(DataLoader(ds, batch_size=4)))
    assert batch["cam_keypoints_px"].shape == (4, WINDOW, 33, 2) and batch["K"].shape == (4, 3, 3)


@pytest.mark.parametrize("stride", [WINDOW, 7])
def test_camera_frames_are_attached_where_they_arrived(dataset_dir, stride):
    root, recs = dataset_dir
    ds = WindowDataset(root, split="train", window_frames=WINDOW, stride=stride)
    period = 1.0 / 60.0
    seen_latency = False
    for n in range(len(ds)):
        item = ds[n]
        rec = _recording_of(item, recs)
        st = rec.streams
        s = int(item["start_frame"])
        t = st["time_s"][s:s + WINDOW]
        prev = np.concatenate([[t[0] - period], t[:-1]])
        arrived = item["cam_arrived"].numpy()
        frame = item["cam_frame_index"].numpy()
        valid_inside = st["cam_frame_valid"] & (st["cam_delivered_s"] > t[0] - period) & (st["cam_delivered_s"] <= t[-1])
        assert arrived.sum() == valid_inside.sum() > 0
        assert sorted(frame[arrived]) == list(np.flatnonzero(valid_inside))
        for j in np.flatnonzero(arrived):
            f = frame[j]
            assert st["cam_frame_valid"][f] and prev[j] < st["cam_delivered_s"][f] <= t[j]
            np.testing.assert_array_equal(item["cam_keypoints_px"][j].numpy(), st["cam_keypoints_px"][f].astype(np.float32))
            np.testing.assert_array_equal(item["cam_landmark_status"][j].numpy(), st["cam_landmark_status"][f])
            assert abs(float(item["cam_exposure_s"][j]) + t[0] - st["cam_time_s"][f]) < 1e-5
            seen_latency |= st["cam_delivered_s"][f] - st["cam_time_s"][f] > 0.04
        assert (item["cam_keypoints_px"].numpy()[~arrived] == 0).all()
        assert (item["cam_phase"].numpy()[~arrived] == -1).all() and (frame[~arrived] == -1).all()
    assert seen_latency


def test_shuffled_order_is_a_function_of_seed_and_epoch(dataset_dir):
    root, _ = dataset_dir
    a = WindowStream(root, window_frames=WINDOW, seed=5)
    b = WindowStream(root, window_frames=WINDOW, seed=5)
    order = list(a.windows())
    assert order == list(b.windows())
    assert order != list(WindowStream(root, window_frames=WINDOW, seed=6).windows())
    b.set_epoch(1)
    assert list(b.windows()) != order
    assert sorted(order) == sorted(list(b.windows())) == sorted(tuple(int(v) for v in r)
                                                                for r in WindowDataset(root, window_frames=WINDOW).index)
    ds = WindowDataset(root, window_frames=WINDOW, seed=5)
    assert (ds.permutation(0) == WindowDataset(root, window_frames=WINDOW, seed=5).permutation(0)).all()
    assert (ds.permutation(0) != ds.permutation(1)).any() and sorted(ds.permutation(1)) == list(range(len(ds)))


def test_workers_and_ranks_share_an_epoch_exactly_once(dataset_dir):
    root, _ = dataset_dir
    stream = WindowStream(root, window_frames=20, seed=0, mix_shards=1)
    stream.set_epoch(3)
    loader = DataLoader(stream, batch_size=8, num_workers=2)
    seen = [tuple(row) for batch in loader
            for row in torch.stack([batch["shard"], batch["session"], batch["start_frame"]], 1).tolist()]
    assert len(seen) == len(set(seen)) == stream.count_windows() == 9 + 9 + 6
    ranks = [WindowStream(root, window_frames=20, seed=0, rank=r, world_size=2) for r in range(2)]
    split = [set(r.windows(epoch=3)) for r in ranks]
    assert not split[0] & split[1] and split[0] | split[1] == set(seen)


def test_splits_manifests_and_checksums(dataset_dir, tmp_path):
    root, _ = dataset_dir
    assert len(WindowDataset(root, split="val", window_frames=WINDOW)) == 3
    files = [p for p, _ in shard_files(root, split="train")]
    listed = WindowDataset(files, split="train", window_frames=WINDOW)  # plain shard paths, no manifest
    assert len(listed) == len(WindowDataset(root / "manifest.json", split="train", window_frames=WINDOW))
    copy = tmp_path / "copy"
    shutil.copytree(root, copy)
    data = bytearray((copy / "train-00001.npz").read_bytes())
    data[len(data) // 2] ^= 1
    (copy / "train-00001.npz").write_bytes(bytes(data))
    with pytest.raises(DatasetError, match="train-00001.npz.*sha256"):
        WindowDataset(copy, window_frames=WINDOW)
    with pytest.raises(DatasetError, match="no such file"):
        WindowDataset(tmp_path / "nowhere", window_frames=WINDOW)
    with pytest.raises(ConfigError, match="split='valid'"):
        WindowStream(root, split="valid")
    with pytest.raises(ConfigError, match="stride=0"):
        WindowDataset(root, window_frames=WINDOW, stride=0)
    fresh = tmp_path / "fresh"
    shutil.copytree(root, fresh)
    ds = WindowDataset(fresh, window_frames=WINDOW, max_open_shards=1)
    ds[0]  # maps shard 0, unmapping shard 1
    (fresh / "train-00001.npz").write_bytes((fresh / "train-00001.npz").read_bytes()[:5000])
    with pytest.raises(DatasetError, match="train-00001.npz.*size changed"):
        ds[len(ds) - 1]
