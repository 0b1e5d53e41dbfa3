"""scripts/train.py end to end: the tiny dataset made by make_dataset (Ray, one worker) inside the
script, quick networks trained for a few dozen steps, weights and manifest written, the same seed
giving the same weights in another process, a variant, and bad arguments refused in one line."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "train.py"
STEPS = 20
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "MUJOCO_GL": "egl"}


def run(*args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], cwd=ROOT, env=ENV, capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One quick run that makes the tiny dataset first (no manifest in the folder yet)."""
    tmp = tmp_path_factory.mktemp("train")
    proc = run("--quick", "--dataset", str(tmp / "tiny"), "--out", str(tmp / "w.pt"), "--steps", str(STEPS),
               "--quiet")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return tmp, proc


def test_quick_run_writes_weights_and_manifest(trained):
    from estimator.robustcap.training import load_checkpoint
    from estimator.robustcap.features import window_inputs
    from sim.datasets.build import load_manifest

    tmp, proc = trained
    summary = json.loads(proc.stdout)
    assert summary["complete"] and summary["steps"] == STEPS
    info = json.loads((tmp / "w.json").read_text())
    dataset = load_manifest(tmp / "tiny")
    assert dataset.complete
    assert info["dataset_manifest"]["spec_hash"] == dataset.data["spec_hash"]
    assert [s["sha256"] for s in info["dataset_manifest"]["shards"]] == [s["sha256"] for s in dataset.shards]
    for key in ("config", "seeds", "created_by", "command", "wall_s", "final_train", "best_val", "log", "licences",
                "variant", "weights"):
        assert key in info, key
    assert info["variant"] == "robustcap" and info["config"]["train_steps"] == STEPS
    assert set(info["created_by"]["package_versions"]) >= {"torch", "numpy", "mujoco"}
    assert info["licences"] == [{"source": 0, "kind": "procedural", "licence": "procedural motions of this project",
                                 "noncommercial": False, "weight": 1.0}]
    assert sorted(info["best_val"]) == ["p1", "p2", "p3", "t1", "t2", "t3"]
    assert all(math.isfinite(v) and v >= 0 for v in info["best_val"].values())
    assert [e["step"] for e in info["log"]] == [STEPS]
    model, manifest = load_checkpoint(tmp / "w.pt")
    assert manifest["steps_done"] == STEPS and model.config.p1_hidden == 32
    # the loaded networks give finite outputs on a validation window of the dataset
    from estimator.robustcap.data import validation_batches

    batch = validation_batches(tmp / "tiny", model.config, max_windows=2)[0]
    x = window_inputs(batch, t3_geometry=model.config.t3_geometry)
    with torch.no_grad():
        out = model.p1(x["x_r"]), model.p2(x["p2_in"]), model.t3(x["t3_in"])
    assert all(torch.isfinite(o).all() for o in out)


def train_in_process(*args: str) -> int:
    """scripts/train.py's main in this process (its imports are loaded already), leaving torch's
    thread count and deterministic flag as they were."""
    spec = importlib.util.spec_from_file_location("train_script", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    threads, deterministic = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    try:
        return module.main(list(args))
    finally:
        torch.set_num_threads(threads)
        torch.use_deterministic_algorithms(deterministic)


def test_same_seed_gives_the_same_weights_and_a_variant_trains(trained, capsys):
    tmp, _ = trained
    assert train_in_process("--quick", "--dataset", str(tmp / "tiny"), "--out", str(tmp / "again.pt"),
                            "--steps", str(STEPS), "--quiet") == 0
    a = torch.load(tmp / "w.pt", weights_only=True)["state_dict"]
    b = torch.load(tmp / "again.pt", weights_only=True)["state_dict"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)  # another process, the same bits
    assert train_in_process("--quick", "--dataset", str(tmp / "tiny"), "--out", str(tmp / "seed1.pt"), "--steps", "3",
                            "--seed", "1", "--variant", "vision_only", "--quiet") == 0
    info = json.loads((tmp / "seed1.json").read_text())
    assert info["variant"] == "vision_only" and info["config"]["visual_uses_imu"] is False
    c = torch.load(tmp / "seed1.pt", weights_only=True)["state_dict"]
    assert not torch.equal(a["nets.p1.inp.weight"], c["nets.p1.inp.weight"])  # another seed, other weights
    assert '"variant": "vision_only"' in capsys.readouterr().out  # the summary on stdout


def test_finetune_trains_only_the_named_networks_and_records_its_base(trained, tmp_path):
    """--finetune W --networks t3 with a configuration change that reshapes T3 (t3_geometry off ->
    on): T3 starts fresh and trains, the other five networks keep W's weights bit for bit, and the
    manifest names the base file, its checksum and its command."""
    tmp, _ = trained
    base_cfg = tmp_path / "no_geometry.json"
    base_cfg.write_text(json.dumps({**json.loads((tmp / "w.json").read_text())["config"], "t3_geometry": False}))
    assert train_in_process("--quick", "--dataset", str(tmp / "tiny"), "--config", str(base_cfg), "--out",
                            str(tmp_path / "base.pt"), "--steps", "3", "--quiet") == 0
    geometry = tmp_path / "geometry.json"
    geometry.write_text('{"t3_geometry": true}')
    assert train_in_process("--dataset", str(tmp / "tiny"), "--finetune", str(tmp_path / "base.pt"), "--networks", "t3",
                            "--config", str(geometry), "--out", str(tmp_path / "ft.pt"), "--steps", "4", "--quiet") == 0
    a = torch.load(tmp_path / "base.pt", weights_only=True)["state_dict"]
    b = torch.load(tmp_path / "ft.pt", weights_only=True)["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a if not k.startswith("nets.t3."))
    assert b["nets.t3.inp.weight"].shape[1] == a["nets.t3.inp.weight"].shape[1] + 4  # the 4 geometry inputs
    info = json.loads((tmp_path / "ft.json").read_text())
    assert info["networks_trained"] == ["t3"] and set(info["best_val"]) == {"t3"}
    assert info["config"]["t3_geometry"] is True and info["finetuned_from"]["fresh_networks"] == ["t3"]
    assert info["finetuned_from"]["sha256"] == hashlib.sha256((tmp_path / "base.pt").read_bytes()).hexdigest()
    assert info["finetuned_from"]["command"] == json.loads((tmp_path / "base.json").read_text())["command"]


@pytest.mark.parametrize("args, message", [
    (["--steps", "0"], "--steps"),
    (["--networks", "t3"], "--finetune"),
    (["--finetune", "nosuch.pt"], "nosuch.pt"),
    (["--variant", "imu_only"], "--variant"),
    (["--out", "w.npz"], ".pt"),
    (["--config", "nosuch.json", "--quick"], "nosuch.json"),
])
def test_bad_arguments_are_one_line_errors(tmp_path, args, message):
    proc = run("--dataset", str(tmp_path / "none"), *args, timeout=60)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and message in lines[0], proc.stderr
    assert not (tmp_path / "none").exists()


def _loss_change(config, batch, changed):
    """Per-loss absolute change when the batch's entries are replaced by `changed` (same weights, no augmentation)."""
    from estimator.robustcap.networks import RobustCapNetworks
    from estimator.robustcap.training import batch_losses

    torch.manual_seed(0)
    model = RobustCapNetworks(config).eval()
    with torch.no_grad():
        base = batch_losses(model, batch)
        other = batch_losses(model, {**batch, **changed})
    return {k: abs(float(other[k] - base[k])) for k in base}


def _turned_imu_frame(batch, angle_rad: float = 0.5) -> dict:
    """The IMU global frame turned about vertical: orientations and accelerations turned, the
    calibration turned back (the same physical rig), so only features that carry the IMU frame's
    heading change: x_r is heading-invariant, x_c is not... unless the calibration compensates."""
    c, s = math.cos(angle_rad / 2), math.sin(angle_rad / 2)
    w, x, y, z = batch["imu_orientation"].unbind(-1)
    q = torch.stack([c * w - s * z, c * x - s * y, c * y + s * x, c * z + s * w], dim=-1)  # Rz(angle) * q
    Rz = torch.tensor([[math.cos(angle_rad), -math.sin(angle_rad), 0.0],
                       [math.sin(angle_rad), math.cos(angle_rad), 0.0], [0.0, 0.0, 1.0]])
    return {"imu_orientation": q, "imu_free_accel_mps2": batch["imu_free_accel_mps2"] @ Rz.T}


def test_variant_flags_choose_the_inputs_and_frames(trained):
    from estimator.robustcap.config import RobustCapConfig
    from estimator.robustcap.data import validation_batches
    from estimator.robustcap.features import window_inputs, variant_imu_inputs
    from sim.errors import ConfigError

    tmp, _ = trained
    quick = RobustCapConfig.quick()
    vision, nodual = quick.with_variant("vision_only"), quick.with_variant("no_dual_coordinate")
    assert (quick.variant, vision.variant, nodual.variant) == ("robustcap", "vision_only", "no_dual_coordinate")
    assert (quick.p1_frame, quick.p3_frame, nodual.p1_frame, nodual.p3_frame, vision.p1_frame, vision.p3_frame) == (
        "root", "root", "camera", "camera", "root", "camera")
    with pytest.raises(ConfigError, match="imu_only"):
        quick.with_variant("imu_only")
    x_r, x_c = torch.randn(2, 5, 72), torch.randn(2, 5, 72)
    v = variant_imu_inputs(x_r, x_c, visual_uses_imu=False)
    assert v["body"] is x_r and not v["visual"].any() and not v["p3"].any()
    assert variant_imu_inputs(x_r, x_c, dual_coordinate=False)["body"] is x_c
    batch = validation_batches(tmp / "tiny", quick, max_windows=4)[0]
    turned = _turned_imu_frame(batch)  # x_r unchanged, x_c changed (the calibration is left as it was)
    a, b = window_inputs(batch), window_inputs({**batch, **turned})
    assert torch.allclose(a["x_r"], b["x_r"], atol=1e-5) and (a["x_c"] - b["x_c"]).abs().max() > 0.05
    robust, blind, camera = (_loss_change(c, batch, turned) for c in (quick, vision, nodual))
    assert robust["p2"] > 1e-6 and robust["t3"] > 1e-6 and robust["p1"] < 1e-5
    assert blind["p2"] == 0.0 and blind["t3"] == 0.0 and blind["p3_rot"] == 0.0  # vision_only sees no IMU
    assert camera["p1"] > 1e-6 and camera["t1"] > 1e-6 and camera["p3_rot"] > 1e-6  # no_dual_coordinate: on x_c
    # no_dual_coordinate: P1's target is in the camera frame (moves with the true camera), robustcap's is not
    tilt = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    cam = {"camera_rotation_cam_to_world": batch["camera_rotation_cam_to_world"] @ tilt}
    assert _loss_change(nodual, batch, cam)["p1"] > 1e-6 and _loss_change(quick, batch, cam)["p1"] == 0.0
