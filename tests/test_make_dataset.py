"""Sharded synthesis on Ray (sim.datasets.build, scripts/make_dataset.py): a tiny spec made by a
local Ray instance with two workers, its manifest and checksums, byte identity across worker counts,
resume after an interrupted run, a corrupt shard, a failing session and the CLI's bad inputs.

One Ray instance (2 CPUs) serves the whole module; make_dataset uses it as it finds it, with at most
`workers` shards in flight."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from sim.datasets.build import MANIFEST_NAME, WORKER_ENV, load_manifest, make_dataset, plan
from sim.datasets.sampling import motion_clip_id
from sim.datasets.shards import file_sha256, read_shard
from sim.datasets.spec import DatasetSpec, load_dataset_spec, spec_hash
from sim.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]
TINY = REPO / "examples" / "datasets" / "tiny.yaml"
SCRIPT = REPO / "scripts" / "make_dataset.py"


@pytest.fixture(scope="module")
def ray_instance():
    ray = pytest.importorskip("ray")
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, runtime_env={"env_vars": dict(WORKER_ENV)},
                 logging_level="WARNING")
    yield ray
    if started:
        ray.shutdown()


@pytest.fixture(scope="module")
def tiny():
    return load_dataset_spec(TINY)


@pytest.fixture(scope="module")
def made(ray_instance, tiny, tmp_path_factory):
    """The tiny dataset made once with two workers; tests copy the folder before changing it."""
    out = tmp_path_factory.mktemp("tiny2")
    return make_dataset(tiny, out, workers=2, progress=False)


def _shas(folder: Path) -> dict[str, str]:
    return {p.name: file_sha256(p) for p in sorted(folder.glob("[!.]*.npz"))}


def test_plan_groups_sessions_in_shards_per_split(tiny):
    tasks = plan(tiny)
    assert plan(tiny) == tasks  # pure
    size = tiny.sessions_per_shard
    for split in ("train", "val", "test"):
        mine = [t for t in tasks if t.split == split]
        indices = [i for t in mine for i in t.session_indices]
        assert indices == list(range(tiny.sessions(split)))
        assert all(len(t.session_indices) == size for t in mine[:-1]) and 1 <= len(mine[-1].session_indices) <= size
        assert [t.file for t in mine] == [f"{split}-{k:05d}.npz" for k in range(len(mine))]


def test_two_workers_make_every_shard_with_a_complete_manifest(made, tiny):
    out = made.path.parent
    data = json.loads((out / MANIFEST_NAME).read_text())
    assert data["spec_hash"] == spec_hash(tiny) and DatasetSpec.from_dict(data["spec"]) == tiny
    assert [e["file"] for e in data["shards"]] == [t.file for t in plan(tiny)]  # plan order
    assert sorted(made.run.made) == sorted(t.file for t in plan(tiny)) and not made.run.skipped
    totals = data["totals"]
    assert totals["complete"] and totals["failed_sessions"] == 0
    assert totals["sessions"] == sum(tiny.sessions(s) for s in ("train", "val", "test"))
    for entry in data["shards"]:
        path = out / entry["file"]
        assert entry["sha256"] == file_sha256(path) and entry["bytes"] == path.stat().st_size
        shard = read_shard(path, verify_sha256=entry["sha256"])
        assert [s["index"] for s in shard.sessions] == entry["session_indices"]
        assert entry["frames"] == sum(s["frames"] for s in shard.sessions) > 0
    assert totals["frames"] == sum(e["frames"] for e in data["shards"])
    assert totals["bytes"] == sum(e["bytes"] for e in data["shards"])
    assert 0.9 < totals["duration_s"] * 60 / totals["frames"] < 1.1  # 60 Hz
    versions = data["created_by"]["package_versions"]
    assert all(versions[p] for p in ("numpy", "scipy", "mujoco", "torch", "ray"))
    assert "command" in data["created_by"] and "commit" in data["created_by"]
    assert not list(out.glob(".*.tmp*"))


def test_shard_bytes_do_not_depend_on_the_worker_count(made, tiny, tmp_path):
    one = make_dataset(tiny, tmp_path / "one", workers=1, progress=False)
    assert _shas(tmp_path / "one") == _shas(made.path.parent)
    assert [e["sha256"] for e in one.shards] == [e["sha256"] for e in made.shards]


def _interrupted_copy(made, tmp_path: Path) -> tuple[Path, str]:
    """The folder as a run killed while making its last shard leaves it: the manifest lists the
    shards finished before, the last shard's writer left a partial temporary file and no shard."""
    out = tmp_path / "killed"
    shutil.copytree(made.path.parent, out)
    data = json.loads((out / MANIFEST_NAME).read_text())
    victim = data["shards"].pop()["file"]
    (out / MANIFEST_NAME).write_text(json.dumps(data))
    partial = (out / victim).read_bytes()[:4000]
    (out / victim).unlink()
    (out / f".{victim}.k3j2x9q1.tmp.npz").write_bytes(partial)  # sim.atomic's temporary name
    return out, victim


def test_a_rerun_after_an_interrupted_run_makes_only_the_missing_shard(made, tiny, tmp_path):
    out, victim = _interrupted_copy(made, tmp_path)
    before = {p.name: p.stat().st_mtime_ns for p in out.glob("[!.]*.npz")}
    again = make_dataset(tiny, out, workers=2, progress=False)
    assert again.run.made == [victim] and not again.run.remade
    assert sorted(again.run.skipped) == sorted(before)
    assert again.run.cleaned == [f".{victim}.k3j2x9q1.tmp.npz"] and not list(out.glob(".*.tmp*"))
    assert {n: (out / n).stat().st_mtime_ns for n in before} == before  # untouched
    assert _shas(out) == _shas(made.path.parent) and again.complete
    assert [e["file"] for e in again.shards] == [e["file"] for e in made.shards]


def test_a_corrupt_shard_is_detected_and_remade(made, tiny, tmp_path):
    out = tmp_path / "corrupt"
    shutil.copytree(made.path.parent, out)
    flipped = made.shards[-1]["file"]
    data = bytearray((out / flipped).read_bytes())
    data[len(data) // 2] ^= 0x01
    (out / flipped).write_bytes(bytes(data))
    truncated = made.shards[0]["file"]
    with open(out / truncated, "r+b") as fh:
        fh.truncate(1000)
    again = make_dataset(tiny, out, workers=2, progress=False)
    assert sorted(again.run.remade) == sorted([flipped, truncated]) and not again.run.made
    assert _shas(out) == _shas(made.path.parent)


def test_a_folder_of_another_spec_is_refused_unless_forced(made, tiny, tmp_path):
    out = tmp_path / "other"
    shutil.copytree(made.path.parent, out)
    other = DatasetSpec.from_dict(dict(tiny.to_dict(), seed=tiny.seed + 1, splits={"train": 1}))
    with pytest.raises(ConfigError, match=r"holds dataset 'tiny' of another spec.*--force"):
        make_dataset(other, out, workers=2, progress=False)
    assert _shas(out) == _shas(made.path.parent)  # nothing overwritten
    forced = make_dataset(other, out, workers=2, progress=False, force=True)
    assert [p.name for p in out.glob("[!.]*.npz")] == ["train-00000.npz"] and forced.complete
    assert load_manifest(out).data["spec_hash"] == spec_hash(other)


def _failing_spec(tmp_path: Path, tiny) -> tuple[Path, DatasetSpec]:
    """A dataset of one motion file that passes validation and is then damaged on disk before the
    workers read it (a real failure inside the worker, not a stub)."""
    from sim.motions.io.bvh import write_bvh
    from sim.motions.procedural.library import make_clip

    clips = tmp_path / "clips"
    clips.mkdir()
    write_bvh(make_clip("walk", seed=1), clips / "walk.bvh")
    d = tiny.to_dict()
    d["splits"] = {"train": 4, "val": 0, "test": 0}
    d["motions"] = dict(d["motions"], sources=[
        {"procedural": d["motions"]["sources"][0]["procedural"], "weight": 1.0},
        {"files": str(clips), "split": "train", "licence": "CC0", "weight": 1.0}])
    path = tmp_path / "failing.json"
    path.write_text(json.dumps(d))
    spec = load_dataset_spec(path)
    (clips / "walk.bvh").write_text("HIERARCHY\nROOT Hips\n{\n")  # damaged after validation
    return path, spec


def _import_cli():
    sys.path.insert(0, str(SCRIPT.parent))
    try:
        import make_dataset as cli
    finally:
        sys.path.pop(0)
    return cli


def test_a_failing_session_is_retried_and_recorded_never_dropped(ray_instance, tiny, tmp_path):
    path, spec = _failing_spec(tmp_path, tiny)
    cli = _import_cli()
    out = tmp_path / "failing_out"
    code = cli.main([str(path), "--out", str(out), "--workers", "2", "--quiet"])
    assert code == cli.EXIT_FAILED
    manifest = load_manifest(out)
    failed = manifest.failed
    from_file = [i for i in range(4) if motion_clip_id(spec, "train", i).startswith("file:")]
    assert 0 < len(from_file) < 4  # the spec mixes the damaged file with procedural motions
    assert [f["index"] for f in failed] == from_file  # exactly the sessions of the damaged file
    assert all(f["attempts"] == 2 and "MotionFileError" in f["error"] and "walk.bvh" in f["error"]
               for f in failed)
    stored = [s["index"] for e in manifest.shards if e["sha256"] for s in read_shard(out / e["file"]).sessions]
    assert stored == [i for i in range(4) if i not in from_file]  # the others are kept
    assert manifest.totals["failed_sessions"] == len(failed)
    assert manifest.totals["sessions"] + len(failed) == manifest.totals["sessions_planned"]
    # a rerun keeps the recorded result (a deterministic failure fails again); --retry-failed retries
    again = make_dataset(spec, out, workers=2, progress=False)
    assert not again.run.made and not again.run.remade and again.failed == failed


def _cli(*args):
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, cwd=REPO,
                          timeout=120, env=env)


def test_cli_bad_spec_gives_one_line_and_exit_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(TINY.read_text().replace("sessions_per_shard: 2", "sessions_per_shard: 2\nshard_size: 3"))
    result = _cli(str(bad), "--out", str(tmp_path / "o"))
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "shard_size" in lines[0], result.stderr
    assert str(bad) in lines[0] and not (tmp_path / "o").exists()


def test_cli_unwritable_folder_gives_one_line_and_exit_2(tmp_path, capsys):
    cli = _import_cli()
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    assert cli.main([str(TINY), "--out", str(blocker / "sub"), "--quiet"]) == cli.EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: out folder {blocker / 'sub'}: cannot be made"), err


def test_a_folder_another_run_is_writing_is_refused(tiny, tmp_path):
    from sim.datasets.build import _FolderLock

    with _FolderLock(tmp_path):  # as a second process would hold it
        with pytest.raises(ConfigError, match="another make_dataset run is writing it"):
            make_dataset(tiny, tmp_path, workers=1, progress=False)


def test_a_shard_that_cannot_be_written_is_reported_and_the_rest_kept(made, tiny, tmp_path):
    out = tmp_path / "blocked"
    shutil.copytree(made.path.parent, out)
    blocked = made.shards[1]["file"]
    (out / blocked).unlink()
    (out / blocked).mkdir()  # a folder where the shard file goes: its atomic replace fails
    again = make_dataset(tiny, out, workers=2, progress=False)
    assert [e["file"] for e in again.totals["shard_errors"]] == [blocked]
    assert "IsADirectoryError" in again.totals["shard_errors"][0]["error"]
    assert not again.complete and blocked not in [e["file"] for e in again.shards]
    assert sorted(again.run.skipped) == sorted(e["file"] for e in made.shards if e["file"] != blocked)
    assert load_manifest(out).totals["shard_errors"] == again.totals["shard_errors"]


def test_a_rerun_after_the_process_was_killed_completes_the_same_dataset(ray_instance, tiny, tmp_path):
    """A real kill: make_dataset.py (its own Ray instance, one worker, one session per shard) is
    killed with SIGKILL once its manifest lists a shard; a rerun keeps what was recorded, makes the
    rest, and gives the shards an uninterrupted run gives."""
    import signal
    import time

    import yaml

    spec_file = tmp_path / "tiny1.yaml"
    spec_file.write_text(yaml.safe_dump({**yaml.safe_load(TINY.read_text()), "sessions_per_shard": 1}))
    spec = load_dataset_spec(spec_file)
    out = tmp_path / "killed"
    ray_tmp = Path(tempfile.mkdtemp(prefix="rk"))  # short: Ray's socket paths must fit 107 bytes
    env = {**os.environ, **WORKER_ENV, "RAY_TMPDIR": str(ray_tmp)}
    proc = subprocess.Popen([sys.executable, str(SCRIPT), str(spec_file), "--out", str(out), "--workers", "1",
                             "--quiet"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / MANIFEST_NAME).is_file() and json.loads((out / MANIFEST_NAME).read_text())["shards"]:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "make_dataset finished before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:  # Ray's own daemons of that run (named by its temporary folder)
        subprocess.run(["pkill", "-9", "-f", str(ray_tmp)], check=False)
        shutil.rmtree(ray_tmp, ignore_errors=True)
    recorded = {e["file"] for e in json.loads((out / MANIFEST_NAME).read_text())["shards"]}
    assert 0 < len(recorded) < len(plan(spec))
    again = make_dataset(spec, out, workers=2, progress=False)
    assert again.complete and recorded <= set(again.run.skipped)
    assert set(again.run.made) | set(again.run.remade) == {e["file"] for e in again.shards} - set(again.run.skipped)
    fresh = make_dataset(spec, tmp_path / "fresh", workers=2, progress=False)
    assert _shas(out) == _shas(tmp_path / "fresh") and len(fresh.shards) == len(plan(spec))
