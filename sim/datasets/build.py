"""Sharded synthesis of a dataset on Ray: planning, execution, the manifest, resume and retries.

    spec = load_dataset_spec("examples/datasets/tiny.yaml")
    manifest = make_dataset(spec, "out/tiny", workers=2)      # a local Ray instance with 2 CPUs
    manifest = make_dataset(spec, "out/big", address="auto")  # an existing Ray cluster

The sessions of each split are grouped in shards of `spec.sessions_per_shard` (`plan`). A shard is
a pure function of (spec, shard index) (`make_shard`): every session in it is drawn by
`sample_session`, simulated in memory and stored by `write_shard`, so its bytes do not depend on
which worker made it, when, or how many workers there were. A session that raises is retried with
the same inputs and then recorded in the shard's manifest entry with its error, never dropped.

`make_dataset` runs one Ray task per shard and writes `DIR/manifest.json` atomically after every
finished shard, so an interrupted run keeps what it had made. A rerun with the same spec skips every
shard whose file is present, readable and has the checksum the manifest records; a missing,
partial, corrupt or mismatched file is made again. A manifest for another spec in the same folder
is refused (`force=True` starts over). See docs/DATASET.md, "Making a dataset" and "Manifest".
"""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from sim.atomic import write_text_atomic
from sim.errors import ConfigError, DatasetError

MANIFEST_NAME = "manifest.json"
MANIFEST_FORMAT = 1
LOCK_NAME = ".make_dataset.lock"
# Environment of every Ray worker: one BLAS/OpenMP thread each, so that N workers use N cores and a
# shard's numbers do not depend on the thread count.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MUJOCO_GL": "egl"}
# Packages whose versions decide the numbers in a shard (recorded in the manifest).
RECORDED_PACKAGES = ("numpy", "scipy", "mujoco", "torch", "ray", "dm_control", "mocap-testbed")
_SHARD_NAME = re.compile(r"^(?P<split>[a-z]+)-(?P<shard>\d{5})\.npz$")
# sim.atomic's temporary names: ".<target>.<random>.tmp<suffix>" next to the target.
_TEMP_NAME = re.compile(r"^\.(?:[a-z]+-\d{5}\.npz|" + re.escape(MANIFEST_NAME) + r")\..+\.tmp(?:\.npz|\.json)?$")


@dataclass(frozen=True)
class ShardTask:
    """One shard of the plan: the sessions `session_indices` of `split`, in file `file`."""

    split: str
    shard_index: int
    session_indices: tuple[int, ...]

    @property
    def file(self) -> str:
        from sim.datasets.shards import shard_name

        return shard_name(self.split, self.shard_index)


def plan(spec) -> list[ShardTask]:
    """The shards of `spec`, split by split in `SPLITS` order: `sessions_per_shard` sessions each, the
    last one of a split smaller. A pure function of the spec."""
    from sim.datasets.spec import SPLITS

    size = int(spec.sessions_per_shard)
    if size < 1:
        raise ConfigError(f"dataset '{spec.name}': sessions_per_shard={size} must be >= 1")
    tasks = []
    for split in SPLITS:
        n = int(spec.sessions(split))
        for k in range(math.ceil(n / size)):
            tasks.append(ShardTask(split, k, tuple(range(k * size, min(n, (k + 1) * size)))))
    return tasks


# ----------------------------------------------------------------------------------------------
# One shard (runs in a Ray worker, or in the calling process)


def _simulate_session(spec, split: str, index: int):
    """(info, arrays) of one session: drawn, simulated in memory (no video), stored."""
    from sim.capture.session import simulate_spec
    from sim.datasets.sampling import motion_clip_id, sample_session
    from sim.datasets.shards import session_arrays, session_info

    session_spec, motion = sample_session(spec, split, index)
    rec = simulate_spec(session_spec, motion=motion)  # the motion sample_session built, not built again
    info = session_info(None, rec, split, index, motion_clip_id(spec, split, index))  # spec: rec.meta["spec"]
    return info, session_arrays(rec)


def _error_text(exc: BaseException) -> str:
    message = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {message}" if message else type(exc).__name__


def make_shard(spec, task: ShardTask, out_dir: str | os.PathLike, retries: int = 1) -> dict:
    """Make shard `task` of `spec` in `out_dir` and return its manifest entry.

    Each session is simulated; one that raises is tried again up to `retries` times with the same
    inputs (a deterministic failure fails again, a transient one such as MemoryError or OSError may
    pass) and is then listed in the entry's "failed" with its error type and message. The shard file
    holds the sessions that succeeded, in index order, and is written atomically; when every session
    failed there is no file (the entry's "sha256" is None)."""
    from sim.datasets.shards import write_shard

    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise ConfigError(f"retries={retries!r}: give a whole number >= 0")
    out_dir = Path(out_dir)
    sessions, failed = [], []
    frames = camera_frames = 0
    duration_s = 0.0
    for index in task.session_indices:
        errors = []
        for _attempt in range(retries + 1):
            try:
                info, arrays = _simulate_session(spec, task.split, index)
            except Exception as exc:  # noqa: BLE001 - any failure is recorded, never dropped
                errors.append(exc)
                continue
            sessions.append((info, arrays))
            frames += int(info["frames"])
            camera_frames += int(info["camera_frames"])
            duration_s += _duration_s(arrays)
            break
        else:
            last = errors[-1]
            failed.append({"index": int(index), "error": _error_text(last), "attempts": len(errors),
                           "where": _where(last)})
    path = out_dir / task.file
    if sessions:
        sha, size = write_shard(path, sessions), path.stat().st_size
    else:
        path.unlink(missing_ok=True)
        sha, size = None, 0
    return {"file": task.file, "split": task.split, "shard": task.shard_index,
            "session_indices": list(task.session_indices), "sessions": len(sessions), "frames": frames,
            "camera_frames": camera_frames, "duration_s": round(duration_s, 6), "bytes": size,
            "sha256": sha, "failed": failed}


def _duration_s(arrays: dict) -> float:
    """Simulated time of one session on the IMU clock: its span plus one frame period."""
    t = arrays["time_s"]
    if len(t) < 2:
        return 0.0
    return float(t[-1] - t[0]) * len(t) / (len(t) - 1)


def _where(exc: BaseException) -> str:
    """file:line of the innermost frame of the traceback (where a failure comes from)."""
    tb = traceback.extract_tb(exc.__traceback__)
    if not tb:
        return ""
    frame = tb[-1]
    return f"{Path(frame.filename).name}:{frame.lineno}"


def _remote_make_shard(spec, task: ShardTask, out_dir: str, retries: int) -> dict:
    """The Ray task: `make_shard` in a worker, with its wall and CPU time."""
    start, cpu = time.perf_counter(), time.process_time()
    entry = make_shard(spec, task, out_dir, retries)
    return {"entry": entry, "wall_s": time.perf_counter() - start, "cpu_s": time.process_time() - cpu,
            "pid": os.getpid()}


# ----------------------------------------------------------------------------------------------
# The manifest


@dataclass
class RunStats:
    """What one `make_dataset` call did (not stored in the manifest)."""

    made: list[str] = field(default_factory=list)      # shard files made by this run (new ones)
    remade: list[str] = field(default_factory=list)    # files present but missing, partial, corrupt or mismatched
    skipped: list[str] = field(default_factory=list)   # complete shards kept from an earlier run
    shard_errors: list[dict] = field(default_factory=list)  # shards whose task failed as a whole
    cleaned: list[str] = field(default_factory=list)   # stale temporary files removed
    frames_made: int = 0
    task_s: float = 0.0      # wall time of the shard tasks, summed over workers
    task_cpu_s: float = 0.0  # their CPU time (task_cpu_s / task_s < 1: the workers waited for a core)
    ray_start_s: float = 0.0
    wall_s: float = 0.0


@dataclass
class Manifest:
    """`DIR/manifest.json` as a dict (`data`), with the run that wrote it (`run`)."""

    path: Path
    data: dict
    run: RunStats = field(default_factory=RunStats)

    @property
    def shards(self) -> list[dict]:
        return self.data["shards"]

    @property
    def totals(self) -> dict:
        return self.data["totals"]

    @property
    def failed(self) -> list[dict]:
        """Every failed session: {"split", "index", "error", ...}."""
        return [dict(f, split=s["split"], shard=s["shard"]) for s in self.shards for f in s["failed"]]

    @property
    def complete(self) -> bool:
        return bool(self.totals["complete"])


def load_manifest(path: str | os.PathLike) -> Manifest:
    """Read `path` (a manifest.json, or the folder holding one). DatasetError if it is not one."""
    path = Path(path)
    if path.is_dir():
        path = path / MANIFEST_NAME
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DatasetError(f"{path}: no manifest (make the dataset with scripts/make_dataset.py)") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{path}: not a readable manifest ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT:
        raise DatasetError(f"{path}: not a dataset manifest of format {MANIFEST_FORMAT}")
    for key in ("spec", "spec_hash", "shards", "totals"):
        if key not in data:
            raise DatasetError(f"{path}: manifest has no '{key}'")
    return Manifest(path, data)


def _git_commit() -> str | None:
    """The repository's commit (with "-dirty" when files differ from it), or None outside git."""
    repo = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True,
                                timeout=10)
        if commit.returncode != 0:
            return None
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=repo,
                               capture_output=True, text=True, timeout=10)
        return commit.stdout.strip() + ("-dirty" if dirty.returncode == 0 and dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def package_versions(names) -> dict[str, str | None]:
    """The installed version of each package (None where it is not installed)."""
    from importlib import metadata

    versions = {}
    for name in names:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def created_by(command: list[str] | None = None) -> dict:
    """Package versions, the repository commit (None when unknown) and the command line."""
    versions = package_versions(RECORDED_PACKAGES)
    return {"package_versions": versions, "python": sys.version.split()[0], "commit": _git_commit(),
            "command": list(sys.argv if command is None else command)}


def _totals(tasks: list[ShardTask], entries: dict[str, dict], shard_errors: list[dict]) -> dict:
    listed = [entries[t.file] for t in tasks if t.file in entries]
    return {"shards": len(listed), "shards_planned": len(tasks),
            "sessions": sum(e["sessions"] for e in listed),
            "sessions_planned": sum(len(t.session_indices) for t in tasks),
            "failed_sessions": sum(len(e["failed"]) for e in listed),
            "frames": sum(e["frames"] for e in listed), "camera_frames": sum(e["camera_frames"] for e in listed),
            "duration_s": round(sum(e["duration_s"] for e in listed), 6),
            "bytes": sum(e["bytes"] for e in listed),
            "per_split": {split: {"shards": sum(1 for e in listed if e["split"] == split),
                                  "sessions": sum(e["sessions"] for e in listed if e["split"] == split),
                                  "frames": sum(e["frames"] for e in listed if e["split"] == split)}
                          for split in dict.fromkeys(t.split for t in tasks)},
            "shard_errors": list(shard_errors),
            "complete": len(listed) == len(tasks) and not shard_errors}


def _manifest_data(spec, digest: str, tasks: list[ShardTask], entries: dict[str, dict], who: dict,
                   shard_errors: list[dict], previous_runs: list[dict]) -> dict:
    data = {"format": MANIFEST_FORMAT, "name": spec.name, "spec": spec.to_dict(), "spec_hash": digest,
            "created_by": who, "shards": [entries[t.file] for t in tasks if t.file in entries],
            "totals": _totals(tasks, entries, shard_errors)}
    if previous_runs:
        data["previous_runs"] = previous_runs
    return data


def _write_manifest(path: Path, data: dict) -> None:
    write_text_atomic(path, json.dumps(data, indent=1, sort_keys=False) + "\n")


# ----------------------------------------------------------------------------------------------
# Resume


def _shard_is_complete(path: Path, entry: dict) -> bool:
    """The file exists, has the size and checksum the manifest records and reads as a shard."""
    from sim.datasets.shards import read_shard

    if entry.get("sha256") is None:  # every session failed: no file
        return entry.get("sessions") == 0 and bool(entry.get("failed")) and not path.exists()
    try:
        if not path.is_file() or path.stat().st_size != entry.get("bytes"):
            return False
        shard = read_shard(path, verify_sha256=entry["sha256"])
        return len(shard) == entry["sessions"]
    except (DatasetError, OSError, KeyError, ValueError):
        return False


def _clean_stale_temps(out_dir: Path) -> list[str]:
    """Remove temporary files a killed run left (sim.atomic names them .<target>.<random>.tmp...)."""
    removed = []
    for item in out_dir.iterdir():
        if item.is_file() and _TEMP_NAME.match(item.name):
            item.unlink(missing_ok=True)
            removed.append(item.name)
    return sorted(removed)


class _FolderLock:
    """An exclusive lock on the output folder, so that two runs never write (or clean) it at once."""

    def __init__(self, out_dir: Path) -> None:
        self.path = out_dir / LOCK_NAME
        self.fd: int | None = None

    def __enter__(self) -> "_FolderLock":
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock
            return self
        self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(self.fd)
            self.fd = None
            raise ConfigError(f"out folder {self.path.parent}: another make_dataset run is writing it "
                              f"(wait for it or give another folder)") from None
        return self

    def __exit__(self, *exc) -> None:
        if self.fd is not None:
            import fcntl

            fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None


def _prepare_folder(out_dir: Path) -> None:
    """Make `out_dir` and check it can be written, or a ConfigError naming it."""
    if out_dir.exists() and not out_dir.is_dir():
        raise ConfigError(f"out folder {out_dir}: is a file, not a folder")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"out folder {out_dir}: cannot be made ({exc.strerror})") from None
    probe = out_dir / f".write-probe-{os.getpid()}"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ConfigError(f"out folder {out_dir}: cannot be written ({exc.strerror})") from None


def _remove_shards(out_dir: Path) -> None:
    """Starting over: every shard file of the folder goes (listed in the old manifest or not, e.g.
    one a killed run finished after its last manifest update), other files stay."""
    for item in out_dir.iterdir():
        if item.is_file() and _SHARD_NAME.match(item.name):
            item.unlink()


def _previous(out_dir: Path, digest: str, spec, force: bool) -> tuple[dict[str, dict], list[dict]]:
    """Entries of an earlier run for the same spec (file -> entry) and its created_by records."""
    path = out_dir / MANIFEST_NAME
    if not path.exists():
        return {}, []
    try:
        old = load_manifest(path)
    except DatasetError:
        if force:
            _remove_shards(out_dir)
            return {}, []
        raise ConfigError(f"out folder {out_dir}: {MANIFEST_NAME} is not a readable dataset manifest; "
                          f"give another folder, or start over with force (--force)") from None
    if old.data["spec_hash"] != digest:
        if force:
            _remove_shards(out_dir)
            return {}, []
        raise ConfigError(f"out folder {out_dir} holds dataset '{old.data.get('name')}' of another spec "
                          f"(spec_hash {old.data['spec_hash'][:12]}..., this spec '{spec.name}' is "
                          f"{digest[:12]}...); give another folder, or start over with force (--force)")
    entries = {e["file"]: e for e in old.shards if isinstance(e, dict) and "file" in e}
    runs = list(old.data.get("previous_runs", [])) + [old.data.get("created_by", {})]
    return entries, runs


def _other_software(runs: list[dict], who: dict) -> list[dict]:
    """The earlier runs whose software (package versions, Python, commit) differs from this run's,
    each once: kept shards may have been made by them."""
    def key(run: dict) -> str:
        return json.dumps([run.get("package_versions"), run.get("python"), run.get("commit")], sort_keys=True)

    seen, out = {key(who)}, []
    for run in runs:
        if isinstance(run, dict) and key(run) not in seen:
            seen.add(key(run))
            out.append(run)
    return out


# ----------------------------------------------------------------------------------------------
# The whole dataset


def start_ray(workers: int | None, address: str | None):
    """Ray: the instance already running in this process, a new local one, or a cluster's."""
    import logging

    import ray

    if ray.is_initialized():
        return ray, False
    runtime_env = {"env_vars": dict(WORKER_ENV)}
    if address:
        ray.init(address=address, runtime_env=runtime_env, logging_level=logging.WARNING,
                 log_to_driver=True)
    else:
        ray.init(num_cpus=workers, include_dashboard=False, runtime_env=runtime_env,
                 logging_level=logging.WARNING, log_to_driver=True)
    return ray, True


def make_dataset(spec, out_dir: str | os.PathLike, workers: int | None = None, address: str | None = None,
                 progress: bool = True, retries: int = 1, force: bool = False, retry_failed: bool = False,
                 command: list[str] | None = None) -> Manifest:
    """Synthesise every shard of `spec` into `out_dir` on Ray and return the manifest.

    Ray: a local instance with `workers` CPUs (None: all of them) unless `address` names a cluster
    ("auto", "ray://host:10001"); when Ray is already running in this process it is used as it is,
    with at most `workers` shards in flight. Shards already complete from an earlier run of the same
    spec are kept; with `retry_failed`, shards that recorded failed sessions are made again too.
    `force`: start over in a folder that holds another spec's dataset (its shard files are removed).
    The shard files must be on a file system every worker can write (a cluster: a shared one)."""
    from sim.datasets.spec import spec_hash

    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"workers={workers!r}: give a whole number >= 1, or None for every CPU")
    if address is not None and (not isinstance(address, str) or not address.strip()):
        raise ConfigError(f"address={address!r}: give a Ray address ('auto', 'host:6379', 'ray://host:10001')")
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise ConfigError(f"retries={retries!r}: give a whole number >= 0")
    start = time.perf_counter()
    out_dir = Path(out_dir)
    _prepare_folder(out_dir)
    digest = spec_hash(spec)
    tasks = plan(spec)
    stats = RunStats()
    manifest_path = out_dir / MANIFEST_NAME
    with _FolderLock(out_dir):
        stats.cleaned = _clean_stale_temps(out_dir)
        old_entries, previous_runs = _previous(out_dir, digest, spec, force)
        who = created_by(command)
        previous_runs = _other_software(previous_runs, who)
        entries: dict[str, dict] = {}
        todo: list[ShardTask] = []
        for task in tasks:
            entry = old_entries.get(task.file)
            keep = (entry is not None and entry.get("session_indices") == list(task.session_indices)
                    and not (retry_failed and entry.get("failed"))
                    and _shard_is_complete(out_dir / task.file, entry))
            if keep:
                entries[task.file] = entry
                stats.skipped.append(task.file)
            else:
                todo.append(task)
        existing = {t.file for t in todo if (out_dir / t.file).exists()}
        data = _manifest_data(spec, digest, tasks, entries, who, [], previous_runs)
        _write_manifest(manifest_path, data)
        if todo:
            _run_tasks(spec, todo, existing, out_dir, entries, stats, workers, address, progress, retries,
                       lambda errors: _write_manifest(manifest_path, _manifest_data(
                           spec, digest, tasks, entries, who, errors, previous_runs)))
        data = _manifest_data(spec, digest, tasks, entries, who, stats.shard_errors, previous_runs)
        _write_manifest(manifest_path, data)
    stats.wall_s = time.perf_counter() - start
    return Manifest(manifest_path, data, stats)


def _run_tasks(spec, todo: list[ShardTask], existing: set[str], out_dir: Path, entries: dict[str, dict], stats: RunStats,
               workers: int | None, address: str | None, progress: bool, retries: int,
               save: Callable[[list[dict]], None]) -> None:
    """Run `todo` as Ray tasks, recording each finished shard in `entries` and saving the manifest."""
    from tqdm import tqdm

    t0 = time.perf_counter()
    ray, started = start_ray(workers, address)
    stats.ray_start_s = time.perf_counter() - t0
    try:
        remote = ray.remote(num_cpus=1, max_retries=1, retry_exceptions=False)(_remote_make_shard)
        remote = remote.options(runtime_env={"env_vars": dict(WORKER_ENV)})
        cpus = int(ray.cluster_resources().get("CPU", 1))
        limit = workers if workers is not None else max(1, 2 * cpus)
        spec_ref = ray.put(spec)
        pending = list(reversed(todo))  # popped from the end: plan order
        in_flight: dict = {}
        frames_per_session = _expected_frames_per_session(spec)
        sessions_left = sum(len(t.session_indices) for t in todo)
        bar = tqdm(total=int(frames_per_session * sessions_left) or None, unit="frame", unit_scale=True,
                   disable=not progress, dynamic_ncols=True, smoothing=0.1, desc=f"{spec.name}",
                   file=sys.stderr)
        sessions_done = 0
        try:
            while pending or in_flight:
                while pending and len(in_flight) < limit:
                    task = pending.pop()
                    in_flight[remote.remote(spec_ref, task, str(out_dir), retries)] = task
                done, _ = ray.wait(list(in_flight), num_returns=1)
                task = in_flight.pop(done[0])
                try:
                    result = ray.get(done[0])
                except ray.exceptions.RayError as exc:  # the task as a whole: a write failed, a worker died
                    cause = getattr(exc, "cause", None) or exc
                    stats.shard_errors.append({"file": task.file, "error": _error_text(cause)})
                    sessions_done += len(task.session_indices)
                    save(stats.shard_errors)
                    continue
                entry = result["entry"]
                entries[task.file] = entry
                (stats.remade if task.file in existing else stats.made).append(task.file)
                stats.frames_made += entry["frames"]
                stats.task_s += result["wall_s"]
                stats.task_cpu_s += result["cpu_s"]
                sessions_done += len(task.session_indices)
                if sessions_done and sessions_done < sessions_left:  # total from the frames seen so far
                    bar.total = bar.n + entry["frames"] + int(stats.frames_made / sessions_done
                                                              * (sessions_left - sessions_done))
                else:
                    bar.total = bar.n + entry["frames"]
                bar.set_postfix(shards=f"{len(entries)}", failed=sum(len(e["failed"]) for e in entries.values()),
                                refresh=False)
                bar.update(entry["frames"])
                save(stats.shard_errors)
        finally:
            bar.close()  # interrupted: ray.shutdown (or the end of this job on a cluster) stops the rest
    finally:
        if started:
            ray.shutdown()


def _expected_frames_per_session(spec) -> float:
    """A first guess of the IMU frames per session for the progress bar's total: the mean session
    length times the mean rate (0: unknown). The total is corrected as shards finish."""
    try:
        return _dist_mean(spec.motions.session_s) * _dist_mean(spec.motions.fps)
    except (AttributeError, TypeError, ValueError, ZeroDivisionError):
        return 0.0


def _dist_mean(dist) -> float:
    if dist.kind == "choice":
        return sum(float(v) * float(w) for v, w in zip(dist.values, dist.weights)) / sum(map(float, dist.weights))
    return sum(map(float, dist.values)) / len(dist.values)
