"""The on-disk shard format of a dataset: many simulated sessions in one NumPy `.npz`-compatible zip.

A shard holds what training needs (observations and targets, float32; times float64) for a few
sessions, concatenated along each clock with offsets, plus `sessions.json`: per session its split,
index, clip identity, full SessionSpec (so it can be simulated again exactly) and the constants a
consumer needs (intrinsics, calibration, rates, camera pose, IMU global frame). `np.load(path)`
opens it without this package; docs/DATASET.md ("Shard format") describes every entry.

Writing is byte-deterministic: the zip is written here entry by entry, in a fixed order, with a
fixed date (1980-01-01), fixed attributes and no compression. ZIP_STORED was chosen over deflate
(docs/DATASET.md, "Shard format"): deflate makes shards 1.6-2.1x smaller but costs 10x the write and
4x the read time, ties the bytes to the zlib build (so two cluster nodes could write different
bytes for the same shard) and rules out memory-mapping. The same sessions give the same sha256 on
every machine with the same numpy. It is also atomic
(sim.atomic: a temporary file in the same folder, fsync, os.replace): a reader never sees a partial
shard. `read_shard` checks everything a training job relies on and raises one DatasetError naming
the file and the problem. Stored entries can be memory-mapped (`read_shard(..., mmap=True)`), which
the reader uses to open shards lazily at no memory cost.

No torch here: numpy, zipfile and json only.
"""

from __future__ import annotations

import hashlib
import json
import os
import struct
import zipfile
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.lib import format as npy_format

from sim.atomic import atomic_path
from sim.body.anatomy import IMU_NAMES, NUM_LANDMARKS
from sim.body.skeleton import NUM_JOINTS
from sim.errors import DatasetError, TestbedError

SHARD_FORMAT_VERSION = 1
SESSIONS_ENTRY = "sessions.json"
VERSION_ENTRY = "shard_format_version"
OFFSET_ENTRIES = {"imu": "imu_frame_offsets", "cam": "cam_frame_offsets"}
INFO_KEYS = ("split", "index", "clip_id", "spec", "frames", "camera_frames", "meta")
COMPRESSION = zipfile.ZIP_STORED
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # the earliest date a zip entry can carry: no clock in the bytes
_S, _J, _L = len(IMU_NAMES), NUM_JOINTS, NUM_LANDMARKS


class ArraySpec(NamedTuple):
    """One array of a shard: its clock ("imu": T frames, "cam": F camera frames), dtype, trailing
    shape, the Recording stream it comes from and its meaning."""

    clock: str
    dtype: str
    tail: tuple[int, ...]
    source: str
    meaning: str


# The arrays of a shard, in the order they are written. One definition: session_arrays fills them,
# write_shard and read_shard check them, docs/DATASET.md lists them (a test keeps it in step).
SHARD_ARRAYS: dict[str, ArraySpec] = {
    "time_s": ArraySpec("imu", "<f8", (), "time_s", "IMU clock timestamps (s, from the session's start)"),
    "imu_orientation": ArraySpec("imu", "<f4", (_S, 4), "imu_orientation",
                                 "reported orientation sensor -> IMU global frame (w, x, y, z)"),
    "imu_free_accel_mps2": ArraySpec("imu", "<f4", (_S, 3), "imu_free_accel_mps2",
                                     "reported free acceleration, IMU global frame, gravity removed"),
    "imu_valid": ArraySpec("imu", "|b1", (_S,), "imu_valid", "False where the IMU sample was dropped"),
    "gt_joint_local_quat": ArraySpec("imu", "<f4", (_J, 4), "gt_joint_local_quat",
                                     "target: local joint rotations child -> parent (SMPL order)"),
    "gt_joint_pos_m": ArraySpec("imu", "<f4", (_J, 3), "gt_joint_pos_m", "target: joint positions, world"),
    "gt_root_pos_m": ArraySpec("imu", "<f4", (3,), "gt_root_pos_m", "target: pelvis position, world"),
    "gt_root_quat": ArraySpec("imu", "<f4", (4,), "gt_root_quat", "target: pelvis orientation body -> world"),
    "gt_foot_contact": ArraySpec("imu", "|b1", (2,), "gt_foot_contact", "target: left/right foot contact"),
    "gt_imu_pos_m": ArraySpec("imu", "<f4", (_S, 3), "gt_imu_pos_m", "target: IMU site positions, world"),
    "fault_any": ArraySpec("imu", "|b1", (), "fault_active", "some fault of the schedule is active (any over K)"),
    "cam_time_s": ArraySpec("cam", "<f8", (), "cam_time_s", "camera exposure times (s, the camera's clock)"),
    "cam_delivered_s": ArraySpec("cam", "<f8", (), "cam_delivered_s", "time each frame reaches the estimator"),
    "cam_frame_valid": ArraySpec("cam", "|b1", (), "cam_frame_valid", "False: no frame (camera off or dropped)"),
    "cam_detected": ArraySpec("cam", "|b1", (), "cam_detected", "the detector reported a person"),
    "cam_keypoints_px": ArraySpec("cam", "<f4", (_L, 2), "cam_keypoints_px", "detected keypoints (0 where none)"),
    "cam_confidence": ArraySpec("cam", "<f4", (_L,), "cam_confidence", "detector confidence 0..1 (0 where none)"),
    "cam_true_px": ArraySpec("cam", "<f4", (_L, 2), "cam_true_px", "target: true landmark projections (px)"),
    "cam_landmark_status": ArraySpec("cam", "|i1", (_L,), "cam_landmark_status",
                                     "label: 0 seen, 1 occluded, 2 out of view (sim.sensors.labels)"),
    "cam_phase": ArraySpec("cam", "|i1", (), "cam_phase",
                           "label: 0 visible .. 4 dark (sim.sensors.labels.PHASES)"),
}

# The order of the entries in the zip (fixed, so the bytes are).
ENTRY_ORDER = (VERSION_ENTRY, SESSIONS_ENTRY, OFFSET_ENTRIES["imu"], OFFSET_ENTRIES["cam"], *SHARD_ARRAYS)


def shard_name(split: str, shard_index: int) -> str:
    """The file name of a shard: `{split}-{shard:05d}.npz`."""
    return f"{split}-{int(shard_index):05d}.npz"


# ---- from a recording ---------------------------------------------------------------------------

def session_arrays(rec) -> dict[str, np.ndarray]:
    """The arrays of SHARD_ARRAYS for one simulated session (a sim.recordings Recording made by
    sim.capture.session.simulate), read through its observations() / ground_truth() views and
    converted to the shard dtypes (float32 values, float64 times)."""
    if "cam_time_s" not in rec.streams or "imu_valid" not in rec.streams:
        raise DatasetError("session_arrays: the recording has no camera or sensor streams (a replay?); "
                           "datasets hold sensor sessions made by sim.capture.session.simulate")
    obs, gt = rec.observations(), rec.ground_truth()
    values = {
        "time_s": obs.imu.time_s, "imu_orientation": obs.imu.orientation,
        "imu_free_accel_mps2": obs.imu.free_accel_mps2, "imu_valid": obs.imu.valid,
        "gt_joint_local_quat": gt.gt_joint_local_quat, "gt_joint_pos_m": gt.gt_joint_pos_m,
        "gt_root_pos_m": gt.gt_root_pos_m, "gt_root_quat": gt.gt_root_quat,
        "gt_foot_contact": gt.gt_foot_contact, "gt_imu_pos_m": gt.gt_imu_pos_m,
        "fault_any": gt.fault_active.any(axis=1),
        "cam_time_s": obs.camera.exposure_s, "cam_delivered_s": obs.camera.delivered_s,
        "cam_frame_valid": obs.camera.frame_valid, "cam_detected": obs.camera.detected,
        "cam_keypoints_px": obs.camera.keypoints_px, "cam_confidence": obs.camera.confidence,
        "cam_true_px": gt.cam_true_px, "cam_landmark_status": gt.cam_landmark_status, "cam_phase": gt.cam_phase,
    }
    return {name: np.ascontiguousarray(values[name], dtype=spec.dtype) for name, spec in SHARD_ARRAYS.items()}


def session_info(spec_dict: dict | None, rec, split: str, index: int, clip_id: str) -> dict:
    """The JSON-able info of one session in a shard: where it belongs (split, index, clip_id), the
    SessionSpec that makes it (`spec_dict`, SessionSpec.to_dict(); None: the recording's own
    meta["spec"]), its frame counts and the per-session constants a consumer needs (`meta`)."""
    from sim.capture.spec import to_jsonable

    if spec_dict is None:
        spec_dict = rec.meta.get("spec")
    if not isinstance(spec_dict, dict):
        raise DatasetError(f"session_info: session {split}/{index}: no SessionSpec dict (got "
                           f"{type(spec_dict).__name__}); a shard keeps each session's spec")
    obs, gt = rec.observations(), rec.ground_truth()
    if obs.camera is None:
        raise DatasetError(f"session_info: session {split}/{index} has no camera (a replay?)")
    intr = obs.camera.intrinsics
    m = rec.meta
    meta = {
        "K": intr.K, "distortion": intr.distortion, "width": intr.width, "height": intr.height,
        "fps": intr.fps, "latency_s": intr.latency_s, "imu_rate_hz": obs.imu.rate_hz,
        "calibration_imu_global_to_camera": obs.imu_global_to_camera,
        "imu_global_to_world": gt.imu_global_to_world,
        "camera_position_m": gt.camera_position_m, "camera_rotation_cam_to_world": gt.camera_rotation_cam_to_world,
        "imu_misalignment": gt.imu_misalignment, "imu_time_offset_s": gt.imu_time_offset_s,
        "calibration_error_quat": gt.calibration_error_quat,
        "imu_names": list(obs.imu.names), "landmark_names": list(obs.landmark_names),
        "body_shape": m.get("body_shape"), "motion": m.get("motion"), "faults": m.get("faults", []),
        "phases": m.get("phases"), "strap_placements": m.get("strap_placements"),
        "recording_schema_version": m.get("schema_version"),
    }
    try:
        info = {"split": str(split), "index": int(index), "clip_id": str(clip_id), "spec": to_jsonable(spec_dict),
                "frames": int(rec.num_frames), "camera_frames": int(rec.streams["cam_time_s"].shape[0]),
                "meta": to_jsonable(meta)}
    except TestbedError as exc:
        raise DatasetError(f"session_info: session {split}/{index}: {exc}") from None
    return info


# ---- writing ------------------------------------------------------------------------------------

def _canonical_json(value, where: str) -> bytes:
    try:
        return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False).encode("utf-8")
    except (TypeError, ValueError) as exc:
        raise DatasetError(f"{where}: the session info is not plain JSON ({exc})") from None


def _checked_session(k: int, info, arrays, where: str) -> dict[str, np.ndarray]:
    """One session's arrays in the shard dtypes, after checking names, kinds, shapes, finiteness
    and the info's frame counts."""
    tag = f"{where}: session {k}"
    if not isinstance(info, dict):
        raise DatasetError(f"{tag}: info is a {type(info).__name__}, not a dict")
    missing_keys = [key for key in INFO_KEYS if key not in info]
    if missing_keys:
        raise DatasetError(f"{tag}: info lacks {', '.join(missing_keys)}")
    if not isinstance(arrays, dict):
        raise DatasetError(f"{tag}: arrays is a {type(arrays).__name__}, not a dict of numpy arrays")
    missing = [n for n in SHARD_ARRAYS if n not in arrays]
    unknown = sorted(set(arrays) - set(SHARD_ARRAYS))
    if missing or unknown:
        raise DatasetError(f"{tag}: " + "; ".join(
            p for p in (f"missing arrays {', '.join(missing)}" if missing else "",
                        f"unknown arrays {', '.join(unknown)}" if unknown else "") if p))
    length = {key: info[key] for key in ("frames", "camera_frames")}
    for key, n in length.items():
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise DatasetError(f"{tag}: info {key}={n!r}: give the session's frame count (a whole number >= 1)")
    length = {"imu": int(length["frames"]), "cam": int(length["camera_frames"])}
    out = {}
    for name, spec in SHARD_ARRAYS.items():
        a = np.asarray(arrays[name])
        want_kind = np.dtype(spec.dtype).kind
        if a.dtype.kind != want_kind and not (want_kind == "f" and a.dtype.kind in "iu"):
            raise DatasetError(f"{tag}: array '{name}' has dtype {a.dtype}, expected {np.dtype(spec.dtype)}")
        shape = (length[spec.clock], *spec.tail)
        if a.shape != shape:
            raise DatasetError(f"{tag}: array '{name}' has shape {a.shape}, expected {shape} "
                               f"({spec.clock} clock: {length[spec.clock]} frames in the info)")
        if want_kind == "f" and not np.isfinite(a).all():
            raise DatasetError(f"{tag}: array '{name}' contains NaN or infinite values")
        out[name] = np.ascontiguousarray(a, dtype=spec.dtype)
    return out


def write_shard(path: str | os.PathLike, sessions: list[tuple[dict, dict[str, np.ndarray]]]) -> str:
    """Write `sessions` ((info, arrays) per session) as one shard at `path`, atomically and
    byte-deterministically; returns the file's sha256 (hex). Everything is checked before the
    file is begun, and a failure at any point leaves `path` as it was."""
    path = Path(path)
    where = f"shard '{path}'"
    if path.suffix != ".npz":
        raise DatasetError(f"{where}: shards are .npz files")
    if not isinstance(sessions, (list, tuple)) or not sessions:
        raise DatasetError(f"{where}: give a non-empty list of (info, arrays) sessions")
    checked, infos = [], []
    for k, item in enumerate(sessions):
        if not isinstance(item, (tuple, list)) or len(item) != 2:
            raise DatasetError(f"{where}: session {k} is not an (info, arrays) pair")
        checked.append(_checked_session(k, item[0], item[1], where))
        infos.append(item[0])
    sessions_json = _canonical_json(infos, where)
    entries: dict[str, np.ndarray] = {
        VERSION_ENTRY: np.array(SHARD_FORMAT_VERSION, dtype="<i8"),
        SESSIONS_ENTRY: np.frombuffer(sessions_json, dtype=np.uint8),
    }
    for clock, name in OFFSET_ENTRIES.items():
        key = "frames" if clock == "imu" else "camera_frames"
        entries[name] = np.concatenate([[0], np.cumsum([int(i[key]) for i in infos])]).astype("<i8")
    for name in SHARD_ARRAYS:
        entries[name] = np.concatenate([c[name] for c in checked])
    del checked
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh, zipfile.ZipFile(fh, "w", compression=COMPRESSION, allowZip64=True) as zf:
            for name in ENTRY_ORDER:
                zi = zipfile.ZipInfo(name + ".npy", date_time=_ZIP_DATE)
                zi.compress_type = COMPRESSION
                zi.create_system = 3  # unix, whatever the writing platform
                zi.external_attr = 0o644 << 16
                with zf.open(zi, "w", force_zip64=True) as out:
                    npy_format.write_array(out, entries[name], version=(1, 0), allow_pickle=False)
        digest = file_sha256(tmp)
    return digest


def file_sha256(path: str | os.PathLike) -> str:
    """sha256 (hex) of a file's bytes, read in 4 MiB blocks."""
    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 22), b""):
                h.update(block)
    except OSError as exc:
        raise DatasetError(f"shard '{path}': cannot be read ({exc.strerror or exc})") from None
    return h.hexdigest()


# ---- reading ------------------------------------------------------------------------------------

class Shard:
    """A shard read back: `sessions` (the info dicts), `data` (each entry of SHARD_ARRAYS,
    concatenated; in memory or memory-mapped), the offsets, and `arrays(i)`: session i's arrays as
    views. len() is the number of sessions."""

    def __init__(self, path: Path, sessions: list[dict], data: dict[str, np.ndarray],
                 imu_offsets: np.ndarray, cam_offsets: np.ndarray, layout: dict | None = None) -> None:
        self.path, self.sessions, self.data = path, sessions, data
        self.imu_offsets, self.cam_offsets = imu_offsets, cam_offsets
        # Memory-mapped shards: where each array lies in the file ({name: (byte offset, dtype, shape)}
        # and the file size under "__size__"), so `map_shard_arrays` can map it again cheaply.
        self.layout = layout

    def __len__(self) -> int:
        return len(self.sessions)

    def arrays(self, i: int) -> dict[str, np.ndarray]:
        """Session i's arrays (views into the concatenated ones, no copy)."""
        if not 0 <= i < len(self.sessions):
            raise IndexError(f"shard '{self.path}' has {len(self.sessions)} sessions, not {i + 1}")
        bounds = {"imu": (int(self.imu_offsets[i]), int(self.imu_offsets[i + 1])),
                  "cam": (int(self.cam_offsets[i]), int(self.cam_offsets[i + 1]))}
        return {name: self.data[name][slice(*bounds[spec.clock])] for name, spec in SHARD_ARRAYS.items()}


def map_shard_arrays(path: str | os.PathLike, layout: dict) -> dict[str, np.ndarray]:
    """The arrays of a shard read before with `read_shard(path, mmap=True)`, mapped again from its
    `layout` without parsing the zip (one memory map, read-only views). DatasetError if the file's
    size changed since."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise DatasetError(f"shard '{path}': cannot be opened ({exc.strerror or exc})") from None
    if size != layout["__size__"]:
        raise DatasetError(f"shard '{path}': its size changed from {layout['__size__']} to {size} bytes "
                           f"since it was first read (replaced or truncated)")
    whole = np.memmap(path, dtype=np.uint8, mode="r")
    return {name: _view(whole, *layout[name]) for name in SHARD_ARRAYS}


def _view(whole: np.memmap, start: int, dtype: str, shape: tuple) -> np.ndarray:
    dtype = np.dtype(dtype)
    nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if nbytes == 0:
        return np.zeros(shape, dtype)
    return whole[start:start + nbytes].view(dtype).reshape(shape)


def _mapped_entry(path: Path, fh, zi: zipfile.ZipInfo) -> tuple[int, str, tuple]:
    """Where a stored zip entry's array lies in the file: (byte offset, dtype, shape); checked
    against the entry's size (the data are not read: no CRC check)."""
    if zi.compress_type != zipfile.ZIP_STORED:
        raise DatasetError(f"shard '{path}': entry {zi.filename} is compressed and cannot be memory-mapped")
    fh.seek(zi.header_offset)
    local = fh.read(30)
    if len(local) != 30 or local[:4] != b"PK\x03\x04":
        raise DatasetError(f"shard '{path}': entry {zi.filename}: bad local header (corrupt file)")
    name_len, extra_len = struct.unpack("<HH", local[26:30])
    start = zi.header_offset + 30 + name_len + extra_len
    fh.seek(start)
    version = npy_format.read_magic(fh)
    read_header = npy_format.read_array_header_1_0 if version == (1, 0) else npy_format.read_array_header_2_0
    shape, fortran, dtype = read_header(fh)
    data_start = fh.tell()
    nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if fortran or data_start - start + nbytes != zi.file_size:
        raise DatasetError(f"shard '{path}': entry {zi.filename}: header says {shape} {dtype}, "
                           f"which does not fill the entry's {zi.file_size} bytes")
    return data_start, dtype.str, tuple(shape)


def read_shard(path: str | os.PathLike, verify_sha256: str | None = None, mmap: bool = False) -> Shard:
    """Read and check a shard. `verify_sha256`: the expected sha256 hex (from the manifest); a
    mismatch is an error. `mmap`: map the arrays instead of reading them (lazy, no memory; the
    zip's CRCs are then not checked, so pass `verify_sha256` to detect flipped bytes).
    Raises DatasetError naming the file on a missing, truncated, partial or corrupt file, missing or
    unknown entries, wrong dtypes or shapes, offsets inconsistent with the arrays or the session
    info, or a checksum mismatch."""
    path = Path(path)
    where = f"shard '{path}'"
    if not path.is_file():
        raise DatasetError(f"{where}: no such shard file")
    if verify_sha256 is not None:
        got = file_sha256(path)
        if got != str(verify_sha256).lower():
            raise DatasetError(f"{where}: sha256 {got} does not match the expected {verify_sha256} "
                               f"(a corrupt, partial or replaced file)")
    try:
        with open(path, "rb") as fh, zipfile.ZipFile(fh) as zf:
            infos = {zi.filename: zi for zi in zf.infolist()}
            names = {n[:-4] if n.endswith(".npy") else n for n in infos}
            missing = [n for n in ENTRY_ORDER if n not in names]
            unknown = sorted(names - set(ENTRY_ORDER))
            if missing or unknown:
                raise DatasetError(f"{where}: " + "; ".join(
                    p for p in (f"missing entries {', '.join(missing)}" if missing else "",
                                f"unknown entries {', '.join(unknown)}" if unknown else "") if p))
            raw: dict[str, np.ndarray] = {}
            layout: dict | None = {"__size__": path.stat().st_size} if mmap else None
            whole = np.memmap(path, dtype=np.uint8, mode="r") if mmap else None  # one map for all entries
            for name in ENTRY_ORDER:
                zi = infos[name + ".npy"]
                if mmap and name in SHARD_ARRAYS:
                    layout[name] = _mapped_entry(path, fh, zi)
                    raw[name] = _view(whole, *layout[name])
                else:
                    with zf.open(zi) as f:
                        raw[name] = npy_format.read_array(f, allow_pickle=False)
                        if f.read(1):
                            raise DatasetError(f"{where}: entry {name} has bytes beyond its array")
    except DatasetError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError, EOFError, KeyError,
            struct.error, NotImplementedError) as exc:
        raise DatasetError(f"{where}: not a readable shard (truncated or corrupt: {exc})") from None
    return _checked_shard(path, raw, layout)


def _checked_shard(path: Path, raw: dict[str, np.ndarray], layout: dict | None) -> Shard:
    where = f"shard '{path}'"
    version = raw[VERSION_ENTRY]
    if version.shape != () or version.dtype.kind not in "iu" or int(version) != SHARD_FORMAT_VERSION:
        raise DatasetError(f"{where}: shard format version {version!r}; this package reads version "
                           f"{SHARD_FORMAT_VERSION}")
    blob = raw[SESSIONS_ENTRY]
    if blob.dtype != np.uint8 or blob.ndim != 1:
        raise DatasetError(f"{where}: entry {SESSIONS_ENTRY} is {blob.dtype} {blob.shape}, expected 1-D uint8")
    try:
        sessions = json.loads(blob.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{where}: entry {SESSIONS_ENTRY} is not UTF-8 JSON ({exc})") from None
    if not isinstance(sessions, list) or not sessions:
        raise DatasetError(f"{where}: entry {SESSIONS_ENTRY} is not a non-empty list of sessions")
    for k, info in enumerate(sessions):
        if not isinstance(info, dict) or any(key not in info for key in INFO_KEYS):
            raise DatasetError(f"{where}: {SESSIONS_ENTRY}[{k}] lacks some of {', '.join(INFO_KEYS)}")
    n = len(sessions)
    data = {name: raw[name] for name in SHARD_ARRAYS}
    totals = {"imu": data["time_s"].shape[0] if data["time_s"].ndim else -1,
              "cam": data["cam_time_s"].shape[0] if data["cam_time_s"].ndim else -1}
    for name, spec in SHARD_ARRAYS.items():
        a = data[name]
        if a.dtype != np.dtype(spec.dtype):
            raise DatasetError(f"{where}: entry {name} has dtype {a.dtype}, expected {np.dtype(spec.dtype)}")
        shape = (totals[spec.clock], *spec.tail)
        if a.shape != shape:
            raise DatasetError(f"{where}: entry {name} has shape {a.shape}, expected {shape}")
    offsets = {}
    for clock, name in OFFSET_ENTRIES.items():
        off = raw[name]
        key = "frames" if clock == "imu" else "camera_frames"
        counts = [info[key] for info in sessions]
        if off.dtype != np.dtype("<i8") or off.shape != (n + 1,):
            raise DatasetError(f"{where}: entry {name} is {off.dtype} {off.shape}, expected int64 ({n + 1},) "
                               f"for {n} sessions")
        if off[0] != 0 or (np.diff(off) < 0).any() or off[-1] != totals[clock]:
            raise DatasetError(f"{where}: entry {name} {off.tolist()[:8]} is inconsistent with the "
                               f"{totals[clock]} frames of the {clock} clock")
        if np.diff(off).tolist() != counts:
            raise DatasetError(f"{where}: entry {name} gives {np.diff(off).tolist()} frames per session, "
                               f"{SESSIONS_ENTRY} says {counts}")
        offsets[clock] = off
    return Shard(path, sessions, data, offsets["imu"], offsets["cam"], layout)
