"""Scenario files (scenarios.spec) and the built-in registry (scenarios.registry): every kind of bad
file gets one ConfigError naming the file and the key; to_dict round-trips; with_params edits the
session by key path; and every registered scenario loads, names metrics, phases and estimators that
exist, and simulates a short slice with camera frames."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
import yaml

from scenarios import registry
from scenarios.metrics import ALL_PHASES, METRICS
from scenarios.spec import Criterion, Scenario, load_scenario, save_scenario
from sim.errors import ConfigError

SLICE_S = 2.0  # the conformance test's slice of each scenario


def _base() -> dict:
    """A small valid scenario as file data."""
    return {
        "name": "tiny", "version": 1, "description": "a short walk", "tags": ["ci"],
        "session": {"version": 1, "motion": {"procedural": "walk 3 s", "seed": 1, "fps": 60},
                    "faults": [{"kind": "camera_off", "start_s": 1.0, "duration_s": 1.0}], "seed": 4},
        "estimators": ["robustcap", "imu_only"],
        "criteria": [{"metric": "mpjpe_mm", "phase": "visible", "pass": 80, "acceptable": 120},
                     {"metric": "te_cm", "phase": "overall", "pass": 20, "acceptable": 40, "estimator": "imu_only",
                      "required": False}],
    }


def _write(tmp_path, data, name="tiny.yaml"):
    path = tmp_path / name
    path.write_text(json.dumps(data) if name.endswith(".json") else yaml.safe_dump(data))
    return path


def test_load_a_valid_file(tmp_path):
    s = load_scenario(_write(tmp_path, _base()))
    assert s.name == "tiny" and s.tags == ("ci",) and s.estimators == ("robustcap", "imu_only")
    assert s.criteria[1] == Criterion("te_cm", "overall", 20.0, 40.0, "imu_only", False)
    assert s.session.seed == 4 and s.session.faults[0].kind == "camera_off"
    assert s.available() and s.source.name == "tiny.yaml"


def _edit(path: str, value):
    """A copy of _base() with the value at a dotted path (list items by index) set; `...` deletes it."""
    data = copy.deepcopy(_base())
    *head, last = path.split(".")
    node = data
    for part in head:
        node = node[int(part)] if isinstance(node, list) else node[part]
    key = int(last) if isinstance(node, list) else last
    if value is ...:
        del node[key]
    else:
        node[key] = value
    return data


BAD = [
    # (edit path, value, the key the message must name, a word of the problem)
    ("colour", "red", "colour", "unknown key"),
    ("version", 2, "version", "version 1"),
    ("description", ..., "description", "missing"),
    ("tags", "ci", "tags", "list"),
    ("estimators", ["robustcap", "robustcapp"], "estimators[1]", "did you mean 'robustcap'"),
    ("criteria.0.metric", "mpjpe", "criteria[0].metric", "unknown metric"),
    ("criteria.0.phase", "occluded", "criteria[0].phase", "unknown phase"),
    ("criteria.0.pass", "80", "criteria[0].pass", "expected a number"),
    ("criteria.0.acceptable", 50, "criteria[0].acceptable", "below pass"),
    ("criteria.0.estimator", "imu_segment", "criteria[0].estimator", "did you mean"),
    ("criteria.0.estimator", "vision_only", "criteria[0].estimator", "not among"),
    ("criteria.0.limit", 3, "criteria[0].limit", "unknown key"),
    ("criteria.1.metric", "recovery_s", "criteria[1].phase", "overall"),  # phase overall: fine, see below
    ("session.motion.fps", "60", "session.motion.fps", "expected a number"),
    ("session.faults.0.kind", "blackout", "session.faults[0]", "unknown kind"),
    ("session.camera", {}, "session.camera", "unknown key"),
    ("name", "other", "name", "differs from the file name"),
    ("requires", "../x", "requires", "list of paths"),
]


@pytest.mark.parametrize("path,value,key,problem", BAD, ids=[f"{b[0]}={b[1]!r}" for b in BAD])
def test_bad_files_get_one_config_error_naming_file_and_key(tmp_path, path, value, key, problem):
    data = _edit(path, value)
    if (path, value) == ("criteria.1.metric", "recovery_s"):
        data["criteria"][1]["phase"] = "reentry"  # recovery time is judged over the whole session only
    file = _write(tmp_path, data)
    with pytest.raises(ConfigError) as info:
        load_scenario(file)
    msg = str(info.value)
    assert str(file) in msg and f": {key}:" in msg and problem in msg, msg


def test_unreadable_and_malformed_files(tmp_path):
    for name, text, problem in (("tiny.yaml", "name: [unclosed", "not valid YAML"),
                                ("tiny.json", "{", "not valid JSON"), ("tiny.txt", "x", "unknown file type"),
                                ("tiny.yaml", "- a list", "top level")):
        (tmp_path / name).write_text(text)
        with pytest.raises(ConfigError, match=problem):
            load_scenario(tmp_path / name)
    with pytest.raises(ConfigError, match="no such file"):
        load_scenario(tmp_path / "absent.yaml")


def test_judge_and_label():
    c = Criterion("mpjpe_mm", "hidden", 80.0, 120.0)
    assert [c.judge(v) for v in (50.0, 80.0, 100.0, 121.0, None, float("nan"), math.inf)] == \
        ["pass", "pass", "acceptable", "fail", "n/a", "n/a", "fail"]
    assert c.label == "robustcap mpjpe_mm@hidden <= 80 (acceptable 120)"


def test_round_trip_through_a_file(tmp_path):
    s = load_scenario(_write(tmp_path, _base()))
    for name in ("tiny.json", "tiny.yaml"):
        out = tmp_path / "copy"
        out.mkdir(exist_ok=True)
        back = load_scenario(save_scenario(s, out / name))
        assert back.to_dict() == s.to_dict()
        assert dataclasses_equal(back, s)


def dataclasses_equal(a: Scenario, b: Scenario) -> bool:
    return (a.name, a.session, a.criteria, a.estimators, a.tags, a.requires) == \
        (b.name, b.session, b.criteria, b.estimators, b.tags, b.requires)


def test_relative_motion_file_is_found_next_to_the_scenario(tmp_path):
    data = _base()
    data["session"]["motion"] = {"file": "clips/walk.bvh", "fps": 60}
    (tmp_path / "clips").mkdir()
    s = load_scenario(_write(tmp_path, data))
    assert s.session.motion.file == str((tmp_path / "clips" / "walk.bvh").resolve())


def test_with_params_and_with_seed(tmp_path):
    s = load_scenario(_write(tmp_path, _base()))
    t = s.with_params({"faults.0.duration_s": 0.5, "imu.gyro_bias_dps": "0.3", "motion.end_s": 2, "straps_deg": 12})
    assert t.session.faults[0].duration_s == 0.5 and t.session.imu.gyro_bias_dps == 0.3
    assert t.session.motion.end_s == 2.0 and all(p.around_deg == 12.0 for p in t.session.straps)
    assert s.session.faults[0].duration_s == 1.0  # the original is unchanged
    assert s.with_seed(9).session.seed == 9 and s.with_seed(9).session.motion == s.session.motion
    with pytest.raises(ConfigError, match=r"imu\.gyro_bias: no key 'gyro_bias' in imu; keys there: .*gyro_bias_dps"):
        s.with_params({"imu.gyro_bias": 1})
    with pytest.raises(ConfigError, match=r"faults\.3\.duration_s: '3' is not an index of faults \(a list of 1; indices 0\.\.0\)"):
        s.with_params({"faults.3.duration_s": 1})
    with pytest.raises(ConfigError, match=r"no key 'imus' in the session; keys there: motion, body"):
        s.with_params({"imus.gyro_bias_dps": 1})
    with pytest.raises(ConfigError, match=r"session\.faults\[0\].*duration_s=-1"):
        s.with_params({"faults.0.duration_s": -1})
    with pytest.raises(ConfigError, match="seed"):
        s.with_seed(-1)


def test_registry_names_get_describe_and_suggestions(tmp_path):
    names = registry.names()
    assert names == sorted(names) and "occlusion_walk" in names
    assert set(registry.names("ci")) <= set(names)
    s = registry.get("occlusion_walk")
    assert registry.describe("occlusion_walk").startswith("occlusion_walk  [") and s.description in \
        registry.describe("occlusion_walk")
    with pytest.raises(ConfigError, match="did you mean 'occlusion_walk'"):
        registry.get("occlusion_wlak")
    assert registry.get(str(_write(tmp_path, _base()))).name == "tiny"


@pytest.mark.parametrize("name", registry.names())
def test_every_registered_scenario_conforms(name, request):
    """It loads, its criteria name metrics, phases and estimators that exist (among its own), and the
    first SLICE_S of its session simulates into a recording with camera frames and phase labels."""
    import estimator
    from sim.capture.session import simulate_spec
    from sim.sensors.labels import PHASES

    s = registry.get(name)
    assert s.name == name and s.version == 1 and s.description and s.source.stem == name
    assert set(s.estimators) <= set(estimator.names()) and "robustcap" in s.estimators
    assert s.criteria, f"{name} has no criteria"
    for c in s.criteria:
        assert c.metric in set(METRICS) | {"recovery_s"} and c.phase in ALL_PHASES
        assert c.estimator in s.estimators and 0 <= c.pass_max <= c.acceptable_max
    assert s.to_dict() == Scenario.to_dict(s) and yaml.safe_dump(s.to_dict())
    if s.requires:
        request.getfixturevalue("shared_motions")  # skips where ../shared/motions is absent
        if not s.available():
            pytest.skip(f"{name}: missing {', '.join(s.missing())}")
    start = s.session.motion.start_s
    rec = simulate_spec(s.with_params({"motion.end_s": start + SLICE_S}).session)
    assert rec.streams["time_s"][-1] == pytest.approx(SLICE_S, abs=0.05)
    phase = np.asarray(rec.streams["cam_phase"])
    assert len(phase) >= 1 and len(rec.streams["cam_time_s"]) == len(phase)
    assert set(np.unique(phase)) <= set(range(len(PHASES)))


def test_tags():
    assert {"ci", "stress", "real"} <= set(registry.tags())
    for name in registry.names("ci"):  # the CI subset stays short (<= 12 s of motion each)
        s = registry.get(name)
        if s.available():
            motion = s.session.motion.build(s.session.body)
            assert (motion.num_frames - 1) / motion.fps <= 12.0 + 1e-6, name
    assert set(registry.names("real")) == {n for n in registry.names() if registry.get(n).requires}
