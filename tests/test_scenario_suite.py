"""The regression suite and sweeps (scenarios.suite, scenarios.sweep, scripts/run_suite.py,
scripts/run_sweep.py) on a two-second scenario file with the imu_segments baseline, in this process
(workers=1: no Ray start in the test budget; the Ray path runs the same task function)."""

from __future__ import annotations

import copy
import csv
import importlib.util
import json
import re
from pathlib import Path

import pytest

from scenarios import suite, sweep
from scenarios.spec import load_scenario
from sim.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]

TINY = """\
name: {name}
version: 1
description: two seconds of walking with the camera off for half a second
tags: [test]
session:
  version: 1
  motion: {{procedural: "walk 2 s", seed: 1, fps: 60}}
  faults:
    - {{kind: camera_off, start_s: 0.5, duration_s: 0.5}}
  seed: 3
estimators: [imu_segments]
criteria:
  - {{metric: mpjpe_mm, phase: overall, pass: 100, acceptable: 200, estimator: imu_segments}}
{extra}"""


def _scenario_file(folder: Path, name: str = "tiny", extra: str = "") -> Path:
    path = folder / f"{name}.yaml"
    path.write_text(TINY.format(name=name, extra=extra))
    return path


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    return _scenario_file(tmp_path_factory.mktemp("scen"))


@pytest.fixture(scope="module")
def summary(tiny) -> dict:
    out = suite.run_task(load_scenario(tiny), 3)
    assert out["error"] is None, out["error"]
    return out["summary"]


def test_compare_flags_a_metric_outside_its_band_and_not_one_inside(summary):
    baseline = suite.baseline_document(summary)
    assert suite.compare(summary, baseline) == []
    old = baseline["estimators"]["imu_segments"]["metrics"]["mpjpe_mm"]["overall"]
    width = suite.BANDS["mm"].width(old)
    assert width == max(suite.BANDS["mm"].abs_floor, suite.BANDS["mm"].rel * old) > 0
    for factor, moves in ((0.6, False), (1.5, True)):
        now = copy.deepcopy(summary)
        now["estimators"]["imu_segments"]["metrics"]["mpjpe_mm"]["overall"] = old + factor * width
        drifts = suite.compare(now, baseline)
        assert [(d.kind, d.estimator, d.metric, d.phase) for d in drifts] == (
            [("moved", "imu_segments", "mpjpe_mm", "overall")] if moves else [])
    text = drifts[0].describe()
    found = re.search(r"imu_segments mpjpe_mm@overall: ([\d.]+) -> ([\d.]+) mm \(delta ([-+\d.e]+).*band \+-([\d.e-]+) mm",
                      text)
    assert found, text
    base, now_mm, delta, band = map(float, found.groups())
    assert base == pytest.approx(old, rel=1e-6) and now_mm == pytest.approx(old + 1.5 * width, rel=1e-6)
    assert delta == pytest.approx(1.5 * width, rel=1e-3) and band == pytest.approx(width, rel=1e-2)
    # a failed run, a vanished phase and another seed are reported too
    now = copy.deepcopy(summary)
    now["seed"] = 4
    del now["estimators"]["imu_segments"]["metrics"]["te_cm"]["overall"]
    kinds = {(d.kind, d.metric) for d in suite.compare(now, baseline)}
    assert ("stale", "") in kinds and ("vanished", "te_cm") in kinds
    now["estimators"]["imu_segments"] = {"error": "ValueError: boom at step 3", "metrics": {}, "recovery_s": []}
    assert "failed" in {d.kind for d in suite.compare(now, baseline)}


def test_same_seed_gives_identical_numbers(tiny, summary):
    again = suite.run_task(load_scenario(tiny), 3)["summary"]
    assert again == summary
    other = suite.run_task(load_scenario(tiny), 4)["summary"]
    assert other["estimators"] != summary["estimators"]  # the seed reaches the sensors


def test_update_baselines_writes_them_then_a_rerun_passes_and_a_moved_value_fails(tiny, tmp_path, capsys):
    run_suite = _script("run_suite").main
    absent = _scenario_file(tmp_path, "absent_clips", "requires: [no/such/clip.bvh]\n")
    folder = tmp_path / "baselines"
    args = ["--names", f"{tiny},{absent}", "--workers", "1", "--baselines", str(folder), "--quiet"]
    assert run_suite(args) == 1  # no baseline yet
    out = capsys.readouterr().out
    assert "no baseline" in out and "--update-baselines" in out
    assert "skipped" in out and "no/such/clip.bvh" in out
    assert run_suite(args + ["--update-baselines"]) == 0
    assert (folder / "tiny.json").is_file() and not (folder / "absent_clips.json").exists()
    assert "new baseline" in capsys.readouterr().out
    assert run_suite(args) == 0
    assert "0 failing" in capsys.readouterr().out
    data = json.loads((folder / "tiny.json").read_text())
    te = data["estimators"]["imu_segments"]["metrics"]["te_cm"]["overall"]
    data["estimators"]["imu_segments"]["metrics"]["te_cm"]["overall"] = te * 1.2
    (folder / "tiny.json").write_text(json.dumps(data))
    assert run_suite(args) == 1
    out = capsys.readouterr().out
    assert "imu_segments te_cm@overall" in out and "moved outside the bands" in out
    assert run_suite(args + ["--update-baselines"]) == 0  # the diff names what changed
    out = capsys.readouterr().out
    assert "1 values changed" in out and "te_cm@overall" in out
    assert run_suite(["--names", "no_such_scenario", "--baselines", str(folder)]) == 2


def test_sweep_gives_one_row_per_value_and_seed_and_writes_table_and_plots(tiny, tmp_path):
    scenario = load_scenario(tiny)
    result = sweep.run_sweep(scenario, {"imu.gyro_bias_dps": [0.0, 2.0]}, seeds=2, estimators=["imu_segments"],
                             workers=1)
    assert [(r["params"]["imu.gyro_bias_dps"], r["seed"]) for r in result.rows] == [
        (0.0, 3), (0.0, 4), (2.0, 3), (2.0, 4)]
    assert all(r["error"] is None for r in result.rows)
    mpjpe = [result.value(r, "imu_segments", "mpjpe_mm") for r in result.rows]
    assert len(set(mpjpe)) == 4  # both the bias and the seed change the sensors
    paths = result.write(tmp_path / "sw", metrics=("mpjpe_mm", "te_cm"))
    with open(paths["csv"]) as f:
        rows = list(csv.DictReader(f))
    assert [(r["imu.gyro_bias_dps"], r["seed"]) for r in rows] == [("0.0", "3"), ("0.0", "4"), ("2.0", "3"),
                                                                   ("2.0", "4")]
    assert float(rows[0]["mpjpe_mm@overall"]) == pytest.approx(mpjpe[0])
    assert paths["mpjpe_mm"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads(paths["json"].read_text())["seeds"] == [3, 4]
    assert "[" in result.table()  # mean [min..max] over the 2 seeds


def test_bad_params_get_one_clear_error_before_anything_runs(tiny, tmp_path, capsys):
    scenario = load_scenario(tiny)
    with pytest.raises(ConfigError, match="--param 'gyro_bias_dps'"):
        sweep.parse_grid(["gyro_bias_dps"])
    with pytest.raises(ConfigError, match="imu.gyro_bias: .*no key 'gyro_bias'"):
        sweep.run_sweep(scenario, {"imu.gyro_bias": [0, 1]}, workers=1)
    with pytest.raises(ConfigError, match="--param imu.gyro_bias_dps=-1"):
        sweep.run_sweep(scenario, {"imu.gyro_bias_dps": [0, -1]}, workers=1)
    with pytest.raises(ConfigError, match="occlusion_s: scenario 'tiny' has no fault of kind occluder"):
        sweep.run_sweep(scenario, {"occlusion_s": [1, 2]}, workers=1)
    with pytest.raises(ConfigError, match="--estimator nope"):
        sweep.run_sweep(scenario, {"unseen_s": [1]}, estimators=["nope"], workers=1)
    with pytest.raises(ConfigError, match="--set motion.nope=1: .*no key 'nope' in motion"):
        sweep.apply_settings(scenario, ["motion.nope=1"])
    assert sweep.apply_settings(scenario, ["motion.end_s=1.8"]).session.motion.end_s == 1.8
    out = tmp_path / "never"
    code = _script("run_sweep").main([str(tiny), "--param", "faults.3.duration_s=1,2", "--out", str(out)])
    assert code == 2 and not out.exists()
    assert "faults.3.duration_s" in capsys.readouterr().err


def test_every_ci_scenario_has_a_baseline_of_its_current_spec():
    """The committed baselines are those of the ci scenarios as they are now (an edited scenario
    needs --update-baselines); the numbers themselves are compared by scripts/run_suite.py in .ci/run."""
    from scenarios import registry

    for name in registry.names("ci"):
        scenario = registry.get(name)
        baseline = suite.load_baseline(suite.baseline_path(name))
        assert baseline is not None, f"no baseline for {name}: run scripts/run_suite.py --update-baselines"
        assert (baseline["version"], baseline["seed"], baseline["spec_digest"]) == (
            scenario.version, scenario.session.seed, suite.spec_digest(scenario)), name
        assert set(baseline["estimators"]) == set(scenario.estimators)
        assert all(e["error"] is None for e in baseline["estimators"].values()), name
