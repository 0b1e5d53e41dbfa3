"""The scenario runner (scenarios.runner, scenarios.report, scripts/run_scenario.py) on a tiny
scenario: a 3 s walk past a crate (partly occluded, then hidden), run with imu_segments and
robustcap on --quick weights, plus estimators registered here that break (one raises at a step,
one returns NaN) and a name that is not registered: the broken runs are reported as failed runs
while the others are scored; the report files parse; verdicts follow the measured values; the
CLI's exit statuses; the same seed gives the same numbers."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import estimator
from estimator.interface import Estimate, Estimator
from estimator.robustcap.online import WEIGHTS_ENV
from estimator.robustcap.quick import write_quick_weights
from scenarios.runner import check_sequence, judge, run_scenario, write_report, format_table
from scenarios.spec import Criterion, save_scenario, scenario_from_dict
from sim.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]
RAISE_AT, NAN_FROM = 50, 30
SCORED = ("imu_segments", "robustcap")
BROKEN = ("broken_raises_test", "broken_nan_test")
UNKNOWN = "no_such_estimator"


class _Broken(Estimator):
    """imu_segments that raises at step RAISE_AT, or returns NaN joint positions from step NAN_FROM."""

    def __init__(self, mode: str) -> None:
        self.inner, self.mode, self.k = estimator.make("imu_segments"), mode, 0

    def reset(self, rig) -> None:
        self.inner.reset(rig)
        self.k = 0

    def step(self, imu, frame) -> Estimate:
        out = self.inner.step(imu, frame)
        self.k += 1
        if self.mode == "raises" and self.k - 1 == RAISE_AT:
            raise RuntimeError("the filter diverged")
        if self.mode == "nan" and self.k - 1 >= NAN_FROM:
            out = dataclasses.replace(out, joint_pos_cam_m=np.full_like(out.joint_pos_cam_m, np.nan))
        return out


def _tiny(criteria=None, estimators=SCORED + BROKEN, name="tiny_walk") -> dict:
    return {
        "name": name, "version": 1, "description": "a 3 s walk past a crate", "tags": ["test"],
        "session": {
            "version": 1, "motion": {"procedural": "walk 3 s (speed_mps=1.4)", "seed": 3, "fps": 60},
            "scene": {"name": "tiny_crate",
                      "occluders": [{"type": "box", "center_m": [1.3, 1.5, 0.8], "size_m": [0.6, 0.5, 1.6],
                                     "name": "crate"}],
                      "cameras": [{"name": "side", "width": 640, "height": 480, "fov_deg": 70,
                                   "position_m": [2.0, 5.0, 1.3], "look_at_m": [2.0, 0.0, 0.9], "fps": 30,
                                   "latency_s": 0.05}]},
            "seed": 5},
        "estimators": list(estimators),
        "criteria": criteria if criteria is not None else [
            {"metric": "mpjpe_mm", "phase": "hidden", "pass": 1000, "acceptable": 2000, "estimator": "imu_segments"},
            {"metric": "te_cm", "phase": "overall", "pass": 0.0, "acceptable": 0.0, "estimator": "robustcap",
             "required": False},
            {"metric": "mpjpe_mm", "phase": "dark", "pass": 100, "acceptable": 200, "estimator": "robustcap"},
            {"metric": "recovery_s", "phase": "overall", "pass": 1, "acceptable": 2, "estimator": "robustcap"},
            {"metric": "mpjpe_mm", "phase": "overall", "pass": 1000, "acceptable": 2000,
             "estimator": "broken_raises_test"},
        ]}


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    """Quick robustcap weights for `make("robustcap")`, and the broken estimators registered."""
    folder = tmp_path_factory.mktemp("quick_weights")
    write_quick_weights(folder, variants=("robustcap",))
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv(WEIGHTS_ENV, str(folder))
        estimator.register(BROKEN[0], lambda: _Broken("raises"))
        estimator.register(BROKEN[1], lambda: _Broken("nan"))
        try:
            yield folder
        finally:
            for name in BROKEN:
                estimator.unregister(name)


@pytest.fixture(scope="module")
def scenario(env):
    return scenario_from_dict(_tiny())


@pytest.fixture(scope="module")
def result(scenario):
    return run_scenario(scenario, list(SCORED + BROKEN) + [UNKNOWN])


def test_good_runs_are_scored_and_broken_ones_are_failed_runs(result):
    T = result.recording.num_frames
    assert list(result.runs) == list(SCORED + BROKEN) + [UNKNOWN]
    for name in SCORED:
        run = result.runs[name]
        assert run.ok and run.error is None and len(run.estimate) == T and run.seconds > 0
        assert check_sequence(run.estimate, result.recording["time_s"]) is None
        # the crate hides the walker for part of the walk: both phases are scored
        assert {"partly_occluded", "hidden", "overall"} <= set(run.scores.values["mpjpe_mm"])
        assert run.errors.values["mpjpe_mm"].shape == (T,)
        assert 20 < run.scores.values["mpjpe_mm"]["overall"] < 400
    raised, nan, unknown = (result.runs[n] for n in BROKEN + (UNKNOWN,))
    assert raised.estimate is None and raised.scores is None
    assert raised.error.startswith("RuntimeError: the filter diverged") and f"step {RAISE_AT} " in raised.error
    assert "non-finite joint_pos_cam_m" in nan.error and f"step {NAN_FROM} " in nan.error
    assert "unknown estimator" in unknown.error and nan.scores is None and unknown.scores is None
    table = format_table(result)
    assert "FAILED RUN" in table and "imu_segments" in table and "hidden" in table


def test_check_sequence_names_the_first_bad_step(result):
    seq, time_s = result.runs["imu_segments"].estimate, result.recording["time_s"]
    q = seq.local_quat.copy()
    q[40, 3] *= 2.0
    assert "local_quat at step 40 " in check_sequence(dataclasses.replace(seq, local_quat=q), time_s)
    t = seq.time_s.copy()
    t[7:] += 0.01
    assert "at step 7 " in check_sequence(dataclasses.replace(seq, time_s=t), time_s)
    assert "estimates for" in check_sequence(seq, time_s[:-1])


def test_verdicts_follow_the_measured_values(result, scenario):
    verdicts = {c.label: (c, v, x) for c, v, x in result.verdicts}
    assert len(verdicts) == len(scenario.criteria)
    for c, value, verdict in result.verdicts:
        run = result.runs[c.estimator]
        if not run.ok:
            assert verdict == "fail" and value is None
        elif value is None:
            assert verdict == "n/a"  # no dark frames, no re-entry in this session
        else:
            assert value == result.metric(c.estimator, c.metric, c.phase)
            expected = "pass" if value <= c.pass_max else "acceptable" if value <= c.acceptable_max else "fail"
            assert verdict == expected
    assert [x for *_, x in result.verdicts] == ["pass", "fail", "n/a", "n/a", "fail"]
    assert not result.passed  # a required criterion names the estimator that raised
    # thresholds placed around each measured value give each verdict
    v = result.metric("robustcap", "mpjpe_mm", "hidden")
    around = [Criterion("mpjpe_mm", "hidden", v + 1, v + 2, "robustcap"),
              Criterion("mpjpe_mm", "hidden", v - 1, v + 1, "robustcap"),
              Criterion("mpjpe_mm", "hidden", v - 2, v - 1, "robustcap", required=False)]
    moved = dataclasses.replace(result, scenario=dataclasses.replace(scenario, criteria=tuple(around)))
    moved.verdicts = judge(moved)
    assert [x for *_, x in moved.verdicts] == ["pass", "acceptable", "fail"]
    assert moved.passed  # acceptable does not fail, the fail is optional, the broken runs are not named


def test_recovery_criterion_takes_the_longest_re_entry_and_never_fails(result, scenario):
    """recovery_s: the longest recovery time of the session's re-entries; one never recovered from
    is infinite (fails, shown as "never", null in the JSON); without a re-entry it is n/a."""
    crit = Criterion("recovery_s", "overall", 1.0, 2.0, "robustcap")
    base = result.runs["robustcap"]
    assert base.scores.reentry_s == [] and result.metric("robustcap", "recovery_s", "overall") is None
    out = []
    for recovery in ([0.4, 1.5], [0.4, None]):
        scores = dataclasses.replace(base.scores, reentry_s=[1.0, 2.0], recovery_s=recovery)
        runs = {**result.runs, "robustcap": dataclasses.replace(base, scores=scores)}
        moved = dataclasses.replace(result, scenario=dataclasses.replace(scenario, criteria=(crit,)), runs=runs)
        moved.verdicts = judge(moved)
        out.append((moved.verdicts[0][1:], moved.to_dict()["verdicts"][0]))
        assert "never" in format_table(moved) if None in recovery else "1.50" in format_table(moved)
    assert out[0][0] == (1.5, "acceptable") and out[0][1]["value"] == 1.5
    assert out[1][0] == (float("inf"), "fail") and out[1][1]["value"] is None and out[1][1]["measured"] == "never"
    json.dumps([o[1] for o in out], allow_nan=False)


def test_report_files_parse(result, scenario, tmp_path):
    files = write_report(result, tmp_path / "report")
    assert set(files) == {"report", "junit", "plot"} and all(p.is_file() for p in files.values())
    assert not [p for p in (tmp_path / "report").iterdir() if p.name.startswith(".")]  # no temporary left

    def no_constant(text):
        raise AssertionError(f"{text} in report.json")

    report = json.loads(files["report"].read_text(), parse_constant=no_constant)
    assert report["seed"] == 5 and report["passed"] is False
    assert report["scenario"]["name"] == "tiny_walk"
    assert set(report["estimators"]) == set(result.runs)
    assert report["estimators"]["robustcap"]["scores"]["values"]["mpjpe_mm"]["hidden"] == pytest.approx(
        result.metric("robustcap", "mpjpe_mm", "hidden"))
    assert "step 50" in report["estimators"][BROKEN[0]]["error"]
    assert [v["verdict"] for v in report["verdicts"]] == [x for *_, x in result.verdicts]

    root = ET.parse(files["junit"]).getroot()
    suite = root.find("testsuite")
    assert suite.get("name") == "tiny_walk"
    cases = suite.findall("testcase")
    assert len(cases) == len(scenario.criteria) + len(result.runs)
    assert int(suite.get("tests")) == len(cases)
    assert int(suite.get("failures")) == 2 == sum(c.find("failure") is not None for c in cases)
    assert int(suite.get("skipped")) == 2 == sum(c.find("skipped") is not None for c in cases)
    errored = [c.get("name") for c in cases if c.find("error") is not None]
    assert errored == [f"run {n}" for n in BROKEN + (UNKNOWN,)]
    assert files["plot"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_an_unwritable_out_dir_is_refused_and_nothing_is_written(result, tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(ConfigError, match="a_file"):
        write_report(result, blocker / "report")
    with pytest.raises(ConfigError, match="is a file"):
        write_report(result, blocker)
    assert blocker.read_text() == "x" and list(tmp_path.iterdir()) == [blocker]


def test_a_report_that_cannot_be_finished_leaves_the_old_one(result, tmp_path):
    out = tmp_path / "report"
    files = write_report(result, out)
    before = {k: (p.stat().st_ino, p.read_bytes()) for k, p in files.items() if k != "plot"}
    files["plot"].unlink()
    files["plot"].mkdir()  # errors.png is now a folder: moving the new plot into place fails
    with pytest.raises(ConfigError, match="could not write the report"):
        write_report(result, out)
    assert {k: (files[k].stat().st_ino, files[k].read_bytes()) for k in before} == before
    assert sorted(p.name for p in out.iterdir()) == ["errors.png", "junit.xml", "report.json"]


def test_same_seed_same_numbers_other_seed_other_numbers(result, scenario):
    again = run_scenario(scenario, list(SCORED))
    for name in SCORED:
        a, b = result.runs[name], again.runs[name]
        assert a.scores.to_dict() == b.scores.to_dict()
        assert a.estimate.joint_pos_cam_m.tobytes() == b.estimate.joint_pos_cam_m.tobytes()
    other = run_scenario(scenario, ["imu_segments"], seed=6)
    assert other.seed == 6
    assert other.metric("imu_segments", "mpjpe_mm", "overall") != result.metric("imu_segments", "mpjpe_mm", "overall")


# ----------------------------------------------------------------------------------- the CLI

@pytest.fixture(scope="module")
def cli():
    spec = importlib.util.spec_from_file_location("run_scenario_cli", REPO / "scripts" / "run_scenario.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.main


def _file(tmp_path, name, **changes) -> Path:
    data = {**_tiny(estimators=["imu_segments"], criteria=[], name=name), **changes}
    path = tmp_path / f"{name}.yaml"
    save_scenario(scenario_from_dict(data), path)
    return path


def test_cli_exit_status_follows_the_required_criteria(cli, tmp_path, capsys):
    lenient = [{"metric": "mpjpe_mm", "phase": "overall", "pass": 1000, "acceptable": 2000, "estimator": "imu_segments"}]
    strict = [{"metric": "mpjpe_mm", "phase": "overall", "pass": 0, "acceptable": 0, "estimator": "imu_segments"}]
    good = _file(tmp_path, "lenient_walk", criteria=lenient)
    assert cli([str(good), "--out", str(tmp_path / "good"), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "result: PASSED" in out and "mpjpe_mm" in out
    assert json.loads((tmp_path / "good" / "report.json").read_text())["passed"] is True
    bad = _file(tmp_path, "strict_walk", criteria=strict)
    assert cli([str(bad), "--out", str(tmp_path / "bad"), "--quiet", "--seed", "2"]) == 1
    assert "FAIL" in capsys.readouterr().out
    assert ET.parse(tmp_path / "bad" / "junit.xml").getroot().find("testsuite").get("failures") == "1"


def test_cli_bad_input_is_one_line_and_exit_2(cli, tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    good = _file(tmp_path, "plain_walk")
    missing = _file(tmp_path, "real_walk", requires=["../no_such_folder/clip.bvh"])
    cases = [
        (["occlusoin_walk"], "did you mean 'occlusion_walk'"),
        ([str(good), "--estimator", "imu_segment"], "did you mean 'imu_segments'"),
        ([str(good), "--out", str(blocker / "sub")], "a_file"),
        ([str(missing)], "no_such_folder/clip.bvh"),
        ([str(tmp_path / "nope.yaml")], "nope.yaml"),
        ([], "give a scenario NAME"),
    ]
    for argv, match in cases:
        try:
            status = cli(argv + ["--quiet"])
        except SystemExit as exc:  # argparse's own errors exit
            status = exc.code
        err = capsys.readouterr().err
        assert status == 2 and err.count("\n") == 1 and match in err, (argv, err)
    assert blocker.read_text() == "x" and not (REPO / "out" / "scenarios" / "plain_walk").exists()


def test_cli_list_prints_each_builtin_scenario(cli, capsys):
    from scenarios import registry

    assert cli(["--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines == [registry.describe(n) for n in registry.names()] and len(lines) >= 1
