"""PyTorch readers of a dataset: fixed-length training windows on the IMU clock.

    ds = WindowDataset("out/tiny", split="train", window_frames=120)        # map-style
    stream = WindowStream("out/tiny", split="train", seed=0); stream.set_epoch(e)   # shuffled stream
    loader = torch.utils.data.DataLoader(stream, batch_size=32, num_workers=4)

A window is `window_frames` consecutive IMU frames of one session (never across sessions), starting
every `stride` frames (default: `window_frames`, so windows do not overlap; frames after the last
whole window are not used). Each item is a dict of tensors (docs/DATASET.md, "Reader"):

- the IMU observations and the IMU-clock targets, sliced;
- the camera frames attached at the IMU frame where they ARRIVED: a valid frame delivered in
  (time_s[t-1], time_s[t]] is attached at t (at a window's first frame, and a session's, the interval
  is (time_s[t] - 1/imu_rate, time_s[t]]), so an estimator sees a frame only once it has it; its
  exposure time `cam_exposure_s` says how old it is and `cam_frame_index` which frame of the session
  it is. `cam_arrived` marks them; where none arrived the keypoints are zeros, the labels and the
  index -1. Should two frames arrive in one IMU interval (a camera
  faster than the IMU), the later one is attached;
- the camera-clock labels attached the same way, and the per-session constants (intrinsics,
  calibration, camera pose, IMU global frame).

Times: `time_s` and `cam_exposure_s` are float32 seconds relative to the window's first IMU frame
(float32 of absolute times would lose microseconds after a few minutes); `window_start_s` (float64)
gives that frame's absolute time.

Shards are opened lazily and memory-mapped (they are stored uncompressed, sim.datasets.shards), so
a map-style dataset with a global shuffle costs no memory beyond the page cache; at most
`max_open_shards` are kept open per process. Each shard's sha256 is checked against the manifest
the first time a process opens it (`verify=False` skips it).

Determinism: `WindowDataset.permutation(epoch)` and the order of `WindowStream` depend only on
(seed, epoch) and, for the stream, on how shards are split over ranks and DataLoader workers.
"""

from __future__ import annotations

import json
import os
from collections import OrderedDict
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset, IterableDataset, get_worker_info

from sim.datasets.shards import SHARD_ARRAYS, Shard, map_shard_arrays, read_shard
from sim.errors import ConfigError, DatasetError

NUM_DISTORTION = 5  # OpenCV k1, k2, p1, p2, k3; shorter lists are padded with zeros

# IMU-clock arrays sliced into a window, and the camera-clock arrays attached where frames arrive.
IMU_ITEMS = tuple(n for n, s in SHARD_ARRAYS.items() if s.clock == "imu" and n != "time_s")
CAM_ITEMS = ("cam_keypoints_px", "cam_confidence", "cam_detected", "cam_true_px", "cam_landmark_status", "cam_phase")
_FILL = {"cam_landmark_status": -1, "cam_phase": -1}  # labels where no frame arrived (0 means "visible")

ShardRef = tuple[Path, "str | None"]  # a shard file and its expected sha256 (None: not checked)


def shard_files(root_or_manifest, split: str | None = "train") -> list[ShardRef]:
    """The shards of `split` in a dataset: `root_or_manifest` is a dataset folder (holding
    manifest.json), a manifest.json, one shard .npz, or a list of shard paths (all of them: the
    readers then select sessions by the split in their info). Manifest shards with no file (every
    session failed) are left out. Order: the manifest's."""
    from sim.datasets.spec import SPLITS

    if split is not None and split not in SPLITS:
        raise ConfigError(f"split={split!r}: use one of {', '.join(SPLITS)}, or None for every session")
    if isinstance(root_or_manifest, (list, tuple)):
        return [(Path(p), None) for p in root_or_manifest]
    path = Path(root_or_manifest)
    if path.is_dir():
        path = path / "manifest.json"
    if path.suffix == ".npz":
        return [(path, None)]
    where = f"manifest '{path}'"
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DatasetError(f"{where}: no such file (give a dataset folder, its manifest.json or shard files)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{where}: not a readable manifest ({exc})") from None
    shards = data.get("shards") if isinstance(data, dict) else None
    if not isinstance(shards, list):
        raise DatasetError(f"{where}: no 'shards' list")
    out = []
    for k, entry in enumerate(shards):
        if not isinstance(entry, dict) or not isinstance(entry.get("file"), str) or "split" not in entry:
            raise DatasetError(f"{where}: shards[{k}] lacks 'file' or 'split'")
        if split is not None and entry["split"] != split:
            continue
        if entry.get("sha256") is None:
            continue  # every session of this shard failed: no file (listed with its errors)
        out.append((path.parent / entry["file"], str(entry["sha256"])))
    return out


def _check_window(window_frames, stride) -> tuple[int, int]:
    for name, value in (("window_frames", window_frames), ("stride", stride)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise ConfigError(f"{name}={value!r}: give a whole number >= 1")
    return int(window_frames), int(stride)


class _ShardIndex:
    """What a reader keeps of a shard once it has opened it (small: no session specs): the file's
    layout for remapping, the offsets, each session's split, index and window constants."""

    def __init__(self, shard: Shard) -> None:
        self.path, self.layout = shard.path, shard.layout
        self.imu_offsets, self.cam_offsets = np.asarray(shard.imu_offsets), np.asarray(shard.cam_offsets)
        self.splits = [info.get("split") for info in shard.sessions]
        self.session_index = [int(info["index"]) for info in shard.sessions]
        per_session = [_constants(shard, i) for i in range(len(shard.sessions))]
        self.constants = {key: np.stack([c[key] for c in per_session]) for key in per_session[0]}  # [N, ...]

    def frames(self, i: int) -> int:
        return int(self.imu_offsets[i + 1] - self.imu_offsets[i])

    def arrays(self, data: dict[str, np.ndarray], i: int) -> dict[str, np.ndarray]:
        """Session i's arrays, views into the shard's mapped `data`."""
        bounds = {"imu": slice(int(self.imu_offsets[i]), int(self.imu_offsets[i + 1])),
                  "cam": slice(int(self.cam_offsets[i]), int(self.cam_offsets[i + 1]))}
        return {name: data[name][bounds[spec.clock]] for name, spec in SHARD_ARRAYS.items()}


class _Shards:
    """Lazily opened, memory-mapped shards. The first time this process opens a shard it is read
    and checked (sha256 against the manifest unless verify=False) and its small index kept; its
    memory map is kept in an LRU of at most `max_open` and remapped from the index when needed
    again (one mmap call, no zip parsing). Pickles without its maps, so DataLoader workers map
    their own."""

    def __init__(self, refs: list[ShardRef], verify: bool, max_open: int) -> None:
        if isinstance(max_open, bool) or not isinstance(max_open, int) or max_open < 1:
            raise ConfigError(f"max_open_shards={max_open!r}: give a whole number >= 1")
        self.refs, self.verify, self.max_open = refs, verify, max_open
        self._index: dict[int, _ShardIndex] = {}
        self._maps: OrderedDict[int, dict[str, np.ndarray]] = OrderedDict()

    def __getstate__(self) -> dict:
        return {"refs": self.refs, "verify": self.verify, "max_open": self.max_open,
                "_index": dict(self._index), "_maps": OrderedDict()}

    def __len__(self) -> int:
        return len(self.refs)

    def index(self, k: int) -> _ShardIndex:
        """Shard k's index (reads and checks the shard the first time)."""
        if k not in self._index:
            path, sha = self.refs[k]
            shard = read_shard(path, verify_sha256=sha if self.verify else None, mmap=True)
            self._index[k] = _ShardIndex(shard)
            self._keep(k, shard.data)
        return self._index[k]

    def data(self, k: int) -> dict[str, np.ndarray]:
        """Shard k's arrays, memory-mapped."""
        if k in self._maps:
            self._maps.move_to_end(k)
            return self._maps[k]
        index = self.index(k)
        if k not in self._maps:
            self._keep(k, map_shard_arrays(index.path, index.layout))
        return self._maps[k]

    def _keep(self, k: int, data: dict[str, np.ndarray]) -> None:
        self._maps[k] = data
        self._maps.move_to_end(k)
        while len(self._maps) > self.max_open:
            self._maps.popitem(last=False)


def _starts(frames: int, window: int, stride: int) -> np.ndarray:
    return np.arange(0, frames - window + 1, stride, dtype=np.int64) if frames >= window else np.zeros(0, np.int64)


def _windows_of(index: _ShardIndex, k: int, split: str | None, window: int, stride: int) -> np.ndarray:
    """[n, 3] int64 (shard, session, start frame) of every window of shard k's sessions in `split`."""
    rows = []
    for i, session_split in enumerate(index.splits):
        if split is not None and session_split != split:
            continue
        starts = _starts(index.frames(i), window, stride)
        rows.append(np.stack([np.full_like(starts, k), np.full_like(starts, i), starts], axis=1))
    return np.concatenate(rows) if rows else np.zeros((0, 3), np.int64)


def _constants(shard: Shard, i: int) -> dict[str, np.ndarray]:
    """The per-session constants every window of session i carries."""
    m = shard.sessions[i]["meta"]
    where = f"shard '{shard.path}': sessions.json[{i}].meta"
    try:
        dist = np.asarray(m["distortion"], np.float32).reshape(-1)
        if dist.size > NUM_DISTORTION:
            raise DatasetError(f"{where}: {dist.size} distortion coefficients; the reader takes at most "
                               f"{NUM_DISTORTION} (k1, k2, p1, p2, k3)")
        values = {
            "K": np.asarray(m["K"], np.float32).reshape(3, 3),
            "distortion": np.pad(dist, (0, NUM_DISTORTION - dist.size)),
            "image_size": np.array([m["width"], m["height"]], np.float32),
            "imu_global_to_camera": np.asarray(m["calibration_imu_global_to_camera"], np.float32).reshape(3, 3),
            "camera_rotation_cam_to_world": np.asarray(m["camera_rotation_cam_to_world"], np.float32).reshape(3, 3),
            "camera_position_m": np.asarray(m["camera_position_m"], np.float32).reshape(3),
            "imu_global_to_world": np.asarray(m["imu_global_to_world"], np.float32).reshape(4),
            "imu_rate_hz": np.float32(m["imu_rate_hz"]), "camera_fps": np.float32(m["fps"]),
            "camera_latency_s": np.float32(m["latency_s"]),
        }
    except (KeyError, TypeError, ValueError) as exc:
        raise DatasetError(f"{where}: missing or malformed constant ({type(exc).__name__}: {exc})") from None
    return {k: np.asarray(v, np.float32) for k, v in values.items()}


def _arrivals(a: dict[str, np.ndarray], t: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """For IMU times `t` (one window): which frames have a valid camera frame arrive in
    (t[j-1], t[j]] (t[-1] := t[0] - 1/rate), and the index of the latest such frame. Only the
    session's frames delivered within the window are looked at (delivery times never decrease)."""
    prev = np.empty_like(t)
    prev[0] = t[0] - 1.0 / rate_hz
    prev[1:] = t[:-1]
    all_delivered = a["cam_delivered_s"]
    first, end = (int(v) for v in np.searchsorted(all_delivered, [prev[0], t[-1]], side="right"))
    valid = first + np.flatnonzero(a["cam_frame_valid"][first:end])
    delivered = np.asarray(all_delivered[first:end])[valid - first]
    hi = np.searchsorted(delivered, t, side="right")
    lo = np.searchsorted(delivered, prev, side="right")
    arrived = hi > lo
    index = np.where(arrived, valid[np.maximum(hi - 1, 0)] if valid.size else 0, 0)
    return arrived, index


def make_window(index: _ShardIndex, data: dict[str, np.ndarray], k: int, i: int, start: int,
                window: int) -> dict[str, torch.Tensor]:
    """The training window of `window` IMU frames from `start` in session i of shard k (the shard's
    place in the dataset's list), as a dict of tensors (float32 values, bool masks, int8 labels)."""
    a = index.arrays(data, i)
    sl = slice(start, start + window)
    t = np.array(a["time_s"][sl])
    arrived, idx = _arrivals(a, t, float(index.constants["imu_rate_hz"][i]))
    hit = idx[arrived]
    item: dict[str, torch.Tensor] = {
        "time_s": torch.from_numpy((t - t[0]).astype(np.float32)),
        "window_start_s": torch.tensor(t[0], dtype=torch.float64),
        "cam_arrived": torch.from_numpy(arrived),
    }
    for name in IMU_ITEMS:
        item[name] = torch.from_numpy(np.array(a[name][sl]))
    exposure = np.zeros(window, np.float32)
    exposure[arrived] = np.asarray(a["cam_time_s"])[hit] - t[0]
    item["cam_exposure_s"] = torch.from_numpy(exposure)
    item["cam_frame_index"] = torch.from_numpy(np.where(arrived, idx, -1).astype(np.int64))
    for name in CAM_ITEMS:
        src = a[name]
        out = np.full((window, *src.shape[1:]), _FILL.get(name, 0), dtype=src.dtype)
        out[arrived] = src[hit]
        item[name] = torch.from_numpy(out)
    item.update({key: torch.from_numpy(np.array(values[i])) for key, values in index.constants.items()})
    ids = {"shard": k, "session": i, "session_index": index.session_index[i], "start_frame": start}
    item.update({name: torch.tensor(v, dtype=torch.int64) for name, v in ids.items()})
    return item


class WindowDataset(Dataset):
    """Every window of `window_frames` IMU frames, `stride` apart, of the sessions of `split`, in a
    fixed order (shard by shard, session by session). Shards are memory-mapped when first used.
    `permutation(epoch)` is a shuffled order from (seed, epoch), usable as a DataLoader sampler.
    Building the index opens every shard once (sessions.json and offsets; plus the sha256 check
    unless verify=False)."""

    def __init__(self, root_or_manifest, split: str | None = "train", window_frames: int = 120,
                 stride: int | None = None, seed: int = 0, verify: bool = True, max_open_shards: int = 32) -> None:
        self.window_frames, self.stride = _check_window(window_frames, window_frames if stride is None else stride)
        self.split, self.seed = split, int(seed)
        self._shards = _Shards(shard_files(root_or_manifest, split), verify, max_open_shards)
        index = [_windows_of(self._shards.index(k), k, split, self.window_frames, self.stride)
                 for k in range(len(self._shards))]
        self.index = np.concatenate(index) if index else np.zeros((0, 3), np.int64)

    def __len__(self) -> int:
        return int(self.index.shape[0])

    def __getitem__(self, n: int) -> dict[str, torch.Tensor]:
        k, i, start = (int(v) for v in self.index[n])
        return make_window(self._shards.index(k), self._shards.data(k), k, i, start, self.window_frames)

    def permutation(self, epoch: int = 0) -> np.ndarray:
        """A shuffled order of all windows, a function of (seed, epoch) only:
        `DataLoader(ds, sampler=ds.permutation(epoch).tolist(), ...)`."""
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([self.seed, int(epoch)])))
        return rng.permutation(len(self))


class WindowStream(IterableDataset):
    """A shuffled stream of the windows of `split`. Each epoch the shards are permuted from
    (seed, epoch) and dealt round-robin to the `world_size` ranks and, within a rank, to its
    DataLoader workers (get_worker_info), so every window comes exactly once per epoch; a worker
    takes its shards `mix_shards` at a time and yields their windows in an order shuffled from
    (seed, epoch, the group's shards), so at most `mix_shards` shards are open per worker.
    Call `set_epoch(e)` before each epoch (with persistent DataLoader workers the new epoch does not
    reach the workers: use persistent_workers=False). Ranks get whole shards: with fewer shards than
    ranks x workers, some get none, and rank loads differ by up to a shard."""

    def __init__(self, root_or_manifest, split: str | None = "train", window_frames: int = 120,
                 stride: int | None = None, seed: int = 0, shuffle: bool = True, rank: int = 0,
                 world_size: int = 1, mix_shards: int = 2, verify: bool = True) -> None:
        super().__init__()
        self.window_frames, self.stride = _check_window(window_frames, window_frames if stride is None else stride)
        for name, value, lo in (("world_size", world_size, 1), ("rank", rank, 0), ("mix_shards", mix_shards, 1)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
                raise ConfigError(f"{name}={value!r}: give a whole number >= {lo}")
        if rank >= world_size:
            raise ConfigError(f"rank={rank}: must be below world_size={world_size}")
        self.split, self.seed, self.shuffle = split, int(seed), bool(shuffle)
        self.rank, self.world_size, self.mix_shards = int(rank), int(world_size), int(mix_shards)
        self.epoch = 0
        self._shards = _Shards(shard_files(root_or_manifest, split), verify, mix_shards)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = int(epoch)

    def shard_order(self, epoch: int | None = None) -> np.ndarray:
        """The epoch's shard order (all ranks and workers compute the same one)."""
        epoch = self.epoch if epoch is None else int(epoch)
        n = len(self._shards)
        if not self.shuffle:
            return np.arange(n)
        rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([self.seed, epoch])))
        return rng.permutation(n)

    def assigned_shards(self, worker_id: int = 0, num_workers: int = 1, epoch: int | None = None) -> np.ndarray:
        """The shards this rank's worker `worker_id` of `num_workers` reads in an epoch, in order."""
        slot, slots = self.rank * num_workers + worker_id, self.world_size * num_workers
        return self.shard_order(epoch)[slot::slots]

    def windows(self, worker_id: int = 0, num_workers: int = 1, epoch: int | None = None):
        """(shard, session, start) of the windows one worker yields, in order (groups of shards)."""
        epoch = self.epoch if epoch is None else int(epoch)
        mine = self.assigned_shards(worker_id, num_workers, epoch)
        for g in range(0, len(mine), self.mix_shards):
            group = [int(k) for k in mine[g:g + self.mix_shards]]
            rows = np.concatenate([_windows_of(self._shards.index(k), k, self.split, self.window_frames,
                                               self.stride) for k in group])
            if self.shuffle:
                rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([self.seed, epoch, *group])))
                rows = rows[rng.permutation(len(rows))]
            yield from (tuple(int(v) for v in row) for row in rows)

    def __iter__(self):
        info = get_worker_info()
        worker_id, num_workers = (info.id, info.num_workers) if info is not None else (0, 1)
        for k, i, start in self.windows(worker_id, num_workers):
            yield make_window(self._shards.index(k), self._shards.data(k), k, i, start, self.window_frames)

    def count_windows(self) -> int:
        """Windows per epoch over all ranks (opens every shard's index)."""
        return sum(len(_windows_of(self._shards.index(k), k, self.split, self.window_frames, self.stride))
                   for k in range(len(self._shards)))
