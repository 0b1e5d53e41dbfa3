"""Dataset specs (sim.datasets.spec) and the pure session sampler (sim.datasets.sampling)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from sim.capture.spec import SessionSpec
from sim.capture.session import simulate_spec
from sim.datasets.sampling import (camera_placement, leave_view_request, motion_clip_id, out_of_view_s, sample_session,
                                   session_spec)
from sim.datasets.spec import SPLITS, DatasetSpec, load_dataset_spec, spec_hash, split_of
from sim.errors import ConfigError
from sim.motions.io.bvh import write_bvh
from sim.motions.procedural.library import parse_sequence_items, sequence
from sim.sensors.labels import PHASES
from sim.frames import look_at_rotation
from sim.world.camera import WORLD_UP, PinholeCamera

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples" / "datasets"
TINY = EXAMPLES / "tiny.yaml"


@pytest.fixture(scope="module")
def tiny() -> DatasetSpec:
    return load_dataset_spec(TINY)


def _write(tmp_path: Path, data: dict, name: str = "spec.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    return path


def _tiny_data() -> dict:
    return yaml.safe_load(TINY.read_text(encoding="utf-8"))


def test_tiny_loads_round_trips_and_hashes(tiny):
    assert [tiny.sessions(s) for s in SPLITS] == [2, 1, 1]
    assert DatasetSpec.from_dict(tiny.to_dict()) == tiny
    assert DatasetSpec.from_dict(json.loads(json.dumps(tiny.to_dict()))) == tiny
    assert spec_hash(tiny) == spec_hash(DatasetSpec.from_dict(tiny.to_dict()))
    changed = DatasetSpec.from_dict({**tiny.to_dict(), "seed": tiny.seed + 1})
    assert spec_hash(changed) != spec_hash(tiny)


def test_default_and_eval_specs_load(shared_motions):
    default = load_dataset_spec(EXAMPLES / "default.yaml")
    assert DatasetSpec.from_dict(default.to_dict()) == default
    ids = {s: {motion_clip_id(default, s, i) for i in range(default.sessions(s))} for s in SPLITS}
    # the CMU clips are used when present; clip ids name the folder as the spec writes it
    assert any(i.startswith("file:../../../shared/motions/cmu_cc/") for i in ids["train"])
    assert not any("bandai" in i for v in ids.values() for i in v)
    for a in SPLITS:
        for b in SPLITS:
            if a < b:
                assert not ids[a] & ids[b], (a, b)
    bandai = load_dataset_spec(EXAMPLES / "bandai_eval.yaml")
    assert bandai.sessions("train") == 0 and bandai.sessions("test") > 0
    assert motion_clip_id(bandai, "test", 0).startswith("file:../../../shared/motions/bandai/")


def test_default_without_shared_motions_skips_optional_sources(tmp_path):
    data = yaml.safe_load((EXAMPLES / "default.yaml").read_text(encoding="utf-8"))
    for source in data["motions"]["sources"]:
        if "files" in source:
            source["files"] = str(tmp_path / "absent" / Path(source["files"]).name)
    spec = load_dataset_spec(_write(tmp_path, data))
    ids = {motion_clip_id(spec, s, i) for s in SPLITS for i in range(spec.sessions(s))}
    assert ids and all(i.startswith("procedural:") for i in ids)
    for source in data["motions"]["sources"]:
        source.pop("optional", None)
    with pytest.raises(ConfigError, match=r"motions\.sources\[1\]\.files: .*does not exist"):
        load_dataset_spec(_write(tmp_path, data))


def test_sampling_is_pure_and_stable_across_processes(tiny):
    first = [session_spec(tiny, s, i).to_dict() for s in SPLITS for i in range(tiny.sessions(s))]
    again = [session_spec(tiny, s, i).to_dict() for s in reversed(SPLITS) for i in range(tiny.sessions(s))]
    assert first == [again[k] for k in (2, 3, 1, 0)]  # order of making does not matter
    np.random.seed(123)  # global state plays no part
    assert session_spec(tiny, "train", 1).to_dict() == first[1]
    assert first[0] != first[1]
    code = ("import json,sys; from sim.datasets.spec import load_dataset_spec as l; "
            "from sim.datasets.sampling import session_spec as s; "
            f"print(json.dumps(s(l({str(TINY)!r}), 'train', 1).to_dict(), sort_keys=True))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONHASHSEED": "977"})
    assert json.loads(out.stdout) == json.loads(json.dumps(first[1], sort_keys=True))


def test_splits_never_share_a_clip(tmp_path):
    data = _tiny_data()
    data["splits"] = {"train": 60, "val": 20, "test": 20}
    data["motions"]["sources"][0]["procedural"]["families"] = {"walk": 1}  # one family: seeds alone differ
    spec = load_dataset_spec(_write(tmp_path, data))
    ids = {s: [motion_clip_id(spec, s, i) for i in range(spec.sessions(s))] for s in SPLITS}
    sets = {s: set(v) for s, v in ids.items()}
    assert not (sets["train"] & sets["val"] or sets["train"] & sets["test"] or sets["val"] & sets["test"])
    seeds = {s: {int(i.rsplit(":", 1)[1]) % 3 for i in v} for s, v in ids.items()}
    assert seeds == {"train": {0}, "val": {1}, "test": {2}}
    # files: one split each, by a stable hash of the relative path
    assert split_of("a/b.bvh", {"train": 0.8, "val": 0.1, "test": 0.1}) == \
        split_of("a/b.bvh", {"train": 0.8, "val": 0.1, "test": 0.1})
    names = [f"clip_{k:03d}.bvh" for k in range(400)]
    counts = {s: sum(split_of(n, {"train": 0.8, "val": 0.1, "test": 0.1}) == s for n in names) for s in SPLITS}
    assert 280 <= counts["train"] <= 360 and counts["val"] >= 20 and counts["test"] >= 20


def test_motion_returned_is_the_specs_motion(tiny):
    for split, index in (("train", 0), ("test", 0)):
        session, motion = sample_session(tiny, split, index)
        built = session.motion.build(session.body)
        assert np.array_equal(built.local_quats, motion.local_quats)
        assert np.array_equal(built.root_pos_m, motion.root_pos_m)
        again = SessionSpec.from_dict(json.loads(json.dumps(session.to_dict())))  # as simulate_spec reads it
        assert np.array_equal(again.motion.build(again.body).root_pos_m, motion.root_pos_m)
        assert 3.0 - 1e-6 <= motion.duration_s <= 4.0 + 0.05


def test_file_clips_cut_at_a_random_start(shared_motions, tmp_path):
    data = _tiny_data()
    data["motions"]["sources"] = [{"files": str(shared_motions / "cmu_cc" / "002_06.bvh"), "split": "train"}]
    data["splits"] = {"train": 2}
    spec = load_dataset_spec(_write(tmp_path, data))
    starts = []
    for index in range(2):
        session, motion = sample_session(spec, "train", index)
        built = session.motion.build(session.body)
        assert np.array_equal(built.local_quats, motion.local_quats)
        assert np.array_equal(built.root_pos_m, motion.root_pos_m)
        assert session.motion.end_s - session.motion.start_s == pytest.approx(motion.duration_s, abs=0.02)
        starts.append(session.motion.start_s)
    assert starts[0] != starts[1] and max(starts) > 0


def test_camera_is_placed_as_asked(tmp_path):
    data = _tiny_data()
    data["splits"] = {"train": 12}
    data["cameras"].update(yaw_deg=[20, 80], pitch_deg=[5, 25], roll_deg=[-5, 5], distance_m=[3, 6])
    spec = load_dataset_spec(_write(tmp_path, data))
    for index in range(spec.sessions("train")):
        session, motion = sample_session(spec, "train", index)
        cam = session.scene.cameras[0]
        view = np.subtract(cam.look_at_m, cam.position_m)
        distance = float(np.linalg.norm(view))
        pitch = math.degrees(math.asin(-view[2] / distance))
        heading = camera_placement(spec, "train", index, motion)["heading_rad"]
        yaw = (math.degrees(math.atan2(-view[1], -view[0]) - heading) + 180) % 360 - 180
        rest = look_at_rotation(view, WORLD_UP)
        roll = math.degrees(math.atan2(rest[:, 1] @ cam.rotation_cam_to_world[:, 0],
                                       rest[:, 0] @ cam.rotation_cam_to_world[:, 0]))
        assert 3.0 - 1e-9 <= distance <= 6.0 + 1e-9
        assert 5.0 - 1e-6 <= pitch <= 25.0 + 1e-6
        assert 20.0 - 1e-6 <= yaw <= 80.0 + 1e-6
        assert -5.0 - 1e-6 <= roll <= 5.0 + 1e-6 and abs(roll - cam.roll_deg) < 1e-6
        assert cam.position_m[2] >= spec.cameras.min_height_m
        assert 55 <= cam.fov_deg <= 75


def test_camera_roll_turns_the_image():
    point = np.array([0.0, -1.0, 1.0])  # right of the optical axis of the default camera (x = 4 m, looking -x)
    plain, rolled = PinholeCamera(), PinholeCamera(roll_deg=90.0)
    uv0, _ = plain.project(point)
    uv1, _ = rolled.project(point)
    centre = plain.K[:2, 2]
    assert uv0[0] < centre[0] - 50 and abs(uv0[1] - centre[1]) < 1e-6  # left of centre, level
    assert abs(uv1[0] - centre[0]) < 1e-6 and uv1[1] > centre[1] + 50  # turned a quarter: below centre
    assert np.allclose(rolled.rotation_cam_to_world[:, 2], plain.rotation_cam_to_world[:, 2])
    with pytest.raises(ConfigError, match="roll_deg"):
        PinholeCamera(roll_deg=200.0)


def _bvh(path: Path) -> None:
    """A two-frame BVH of one joint (enough for the file checks; never simulated)."""
    path.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition "
                    "Zrotation Xrotation Yrotation\n  End Site\n  {\n    OFFSET 0 10 0\n  }\n}\nMOTION\n"
                    "Frames: 2\nFrame Time: 0.0333333\n0 90 0 0 0 0\n0 90 0 0 0 0\n", encoding="utf-8")


def _families(data: dict, families: dict) -> None:
    data["motions"]["sources"][0]["procedural"]["families"] = families


@pytest.mark.parametrize("edit, words", [
    (lambda d: d.update(colour="red"), "colour: unknown key"),
    (lambda d: d["cameras"].update(zoom=2), "cameras.zoom: unknown key"),
    (lambda d: d["cameras"].update(distance_m=[]), "cameras.distance_m: empty range"),
    (lambda d: d["cameras"].update(distance_m=[8, 3]), "cameras.distance_m: reversed range"),
    (lambda d: d["cameras"].update(fov_deg="wide"), "cameras.fov_deg: expected a number"),
    (lambda d: d["scenes"]["occluders"].update(between_probability=1.5), "between_probability: 1.5 is outside"),
    (lambda d: d["motions"]["sources"][0]["procedural"].update(families={"walk": 0, "jog": 0}), "sum to 0"),
    (lambda d: d["motions"]["sources"][0]["procedural"].update(families={"fly": 1}), "unknown clip 'fly'"),
    (lambda d: d["motions"]["sources"][0]["procedural"].update(families={"sit_down": 1}), "ends seated"),
    (lambda d: d.update(splits={"train": -1}), "splits.train: -1 sessions"),
    (lambda d: d.update(splits={"training": 1}), "splits.training: unknown split"),
    (lambda d: d.update(sessions_per_shard=0), "sessions_per_shard: 0 is outside"),
    (lambda d: d["scenes"]["occluders"].update(width_m=[0, 1]), "occluders.width_m: 0 is below"),
    (lambda d: d["cameras"].update(distance_m=[0.2, 1]), "cameras.distance_m: 0.2 is below"),
    (lambda d: d["cameras"].update(pitch_deg=[-90, 10]), "cameras.pitch_deg: -90 is below"),
    (lambda d: d["cameras"].update(pitch_deg=[-60, -50], distance_m=[3, 4]), "below min_height_m"),
    (lambda d: d["cameras"].update(fov_deg=[5, 60]), "cameras.fov_deg: 5 is below"),
    (lambda d: d["cameras"].update(fov_deg=[60, 170]), "cameras.fov_deg: 170 is above"),
    (lambda d: d["subjects"].update(height_m=[1.2, 1.8]), "subjects.height_m: BodyShape.height_m=1.2"),
    (lambda d: d["sensors"]["imu"].update(profile="mems"), "sensors.imu.profile: \"mems\" is not one of"),
    (lambda d: d["faults"].update(detection_loss={"rate_per_min": -1}), "rate_per_min: -1 is outside"),
    (lambda d: d["faults"].update(darkness={"params": {"level": [0, 2]}}), "params.level: 2 is above"),
    (lambda d: d["faults"].update(camera_off={"params": {"level": 0}}), "params.level: unknown parameter"),
    (lambda d: d.update(version=2), "version: 2"),
    (lambda d: _families(d, {"walk": {"weight": 1, "params": {"colour": [1, 2]}}}),
     "procedural.params.walk.colour: unknown parameter; family 'walk' takes speed_mps, step_length_m, turn_rate_dps"),
    (lambda d: _families(d, {"walk": {"params": {"speed_mps": [0.9, 9.0]}}}), "procedural.params.walk: at"),
    (lambda d: _families(d, {"walk": {"params": {"speed_mps": []}}}), "params.walk.speed_mps: empty range"),
    (lambda d: _families(d, {"side_step": {"params": {"direction": {"choice": ["left", "up"]}}}}),
     "params.side_step: at {'direction': 'up'}: side_step direction='up': use 'left' or 'right'"),
    (lambda d: _families(d, {"walk": {"weight": 1, "colour": 1}}), "families.walk.colour: unknown key"),
    (lambda d: d["motions"]["sources"][0]["procedural"].update(params={"jog": {"speed_mps": 2}}),
     "params.jog: 'jog' is not one of the families"),
    (lambda d: d["cameras"].update(focal_px=[400, 600]), "cameras.focal_px: give one of"),
    (lambda d: (d["cameras"].pop("fov_deg"), d["cameras"].update(focal_px=[50, 600])),
     "cameras.focal_px: at 640x480 focal lengths 50..600 px give a field of view"),
    (lambda d: d["cameras"].update(principal_offset_px=[-200, 0]), "cameras.principal_offset_px: an offset of 200"),
    (lambda d: d["cameras"].update(aspect_ratio=[0.2, 1]), "cameras.aspect_ratio: 0.2 is below"),
    (lambda d: d["faults"].update(leave_view={"rate_per_min": -1}), "leave_view.rate_per_min: -1 is outside"),
    (lambda d: d["faults"].update(leave_view={"duration_s": [0, 2]}), "leave_view.duration_s: 0 is below"),
])
def test_bad_specs_are_refused_naming_file_key_and_problem(tmp_path, edit, words):
    data = _tiny_data()
    edit(data)
    path = _write(tmp_path, data)
    with pytest.raises(ConfigError) as info:
        load_dataset_spec(path)
    message = str(info.value)
    assert message.startswith(f"dataset spec '{path}': ")
    assert words in message, message


def test_motion_files_missing_empty_and_noncommercial(tmp_path):
    data = _tiny_data()
    data["motions"]["sources"] = [{"files": "nowhere"}]
    with pytest.raises(ConfigError, match=r"motions\.sources\[0\]\.files: .*nowhere' does not exist"):
        load_dataset_spec(_write(tmp_path, data))
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("no clips here")
    data["motions"]["sources"] = [{"files": "empty"}]
    with pytest.raises(ConfigError, match=r"sources\[0\]\.files: folder .* holds no motion clips"):
        load_dataset_spec(_write(tmp_path, data))
    (tmp_path / "empty" / "clip.bvh").write_text("not a BVH")
    with pytest.raises(ConfigError, match=r"sources\[0\]\.files: .* holds no readable motion clip"):
        load_dataset_spec(_write(tmp_path, data))
    nc = tmp_path / "nc"
    (nc / "actor1").mkdir(parents=True)
    (nc / "LICENSE").write_text("Creative Commons CC BY-NC 4.0: Attribution-NonCommercial 4.0 International\n")
    for k in range(12):
        _bvh(nc / "actor1" / f"take_{k:02d}.bvh")
    data["motions"]["sources"] = [{"files": "nc"}]
    with pytest.raises(ConfigError, match=r"sources\[0\]: 'actor1/take_\d\d\.bvh' is under a non-commercial licence "
                                          r"\(.*LICENSE\) and would be in the train split"):
        load_dataset_spec(_write(tmp_path, data))
    data["motions"]["sources"] = [{"files": "nc", "split": "test"}]  # evaluation only: allowed
    data["splits"] = {"test": 1}
    assert load_dataset_spec(_write(tmp_path, data)).sessions("test") == 1
    data["motions"]["sources"] = [{"files": "nc", "allow_noncommercial_training": True}]  # explicit opt-in
    data["splits"] = {"train": 1}
    load_dataset_spec(_write(tmp_path, data))
    (nc / "LICENSE").unlink()  # an explicit licence on the source counts as well
    data["motions"]["sources"] = [{"files": "nc", "licence": "CC BY-NC 4.0"}]
    with pytest.raises(ConfigError, match="non-commercial licence"):
        load_dataset_spec(_write(tmp_path, data))


def test_bandai_clips_refused_for_training(shared_motions, tmp_path):
    data = _tiny_data()
    data["motions"]["sources"] = [{"files": str(shared_motions / "bandai"), "rig": "bandai"}]
    with pytest.raises(ConfigError, match=r"non-commercial licence .*bandai/LICENSE"):
        load_dataset_spec(_write(tmp_path, data))


def test_family_parameter_ranges_are_drawn_into_the_sequence(tmp_path):
    data = _tiny_data()
    data["splits"] = {"train": 6}
    _families(data, {"walk": {"weight": 2, "params": {"speed_mps": [0.9, 1.6], "turn_rate_dps": [-10, 10]}},
                     "side_step": {"params": {"direction": {"choice": ["left", "right"]}}}, "idle": 1})
    spec = load_dataset_spec(_write(tmp_path, data))
    assert DatasetSpec.from_dict(spec.to_dict()) == spec  # canonical form: procedural.params
    assert spec.to_dict()["motions"]["sources"][0]["procedural"]["params"]["walk"]["speed_mps"] == [0.9, 1.6]
    seen = set()
    for index in range(spec.sessions("train")):
        session = session_spec(spec, "train", index)
        (name, _, params), = parse_sequence_items(session.motion.procedural)
        seen.add(name)
        if name == "walk":
            assert set(params) == {"speed_mps", "turn_rate_dps"}
            assert 0.9 <= params["speed_mps"] <= 1.6 and -10 <= params["turn_rate_dps"] <= 10
        elif name == "side_step":
            assert params["direction"] in ("left", "right")
        else:
            assert params == {}
    assert "walk" in seen
    session, motion = next(sample_session(spec, "train", i) for i in range(6)
                           if "speed_mps" in session_spec(spec, "train", i).motion.procedural)
    assert motion.source["params"][0]["speed_mps"] == parse_sequence_items(session.motion.procedural)[0][2]["speed_mps"]
    plain = load_dataset_spec(TINY)
    assert "params" not in plain.to_dict()["motions"]["sources"][0]["procedural"]  # short form: as before


def test_intrinsics_from_focal_length_and_principal_offset(tmp_path):
    data = _tiny_data()
    data["splits"] = {"train": 4}
    data["cameras"].pop("fov_deg")
    data["cameras"].update(focal_px=[400, 700], aspect_ratio=[0.95, 1.05], principal_offset_px=[-8, 8],
                           distortion={"k1": [-0.05, 0.0]})
    spec = load_dataset_spec(_write(tmp_path, data))
    assert spec.cameras.fov_deg is None and DatasetSpec.from_dict(spec.to_dict()) == spec
    centres = []
    for index in range(spec.sessions("train")):
        cam = session_spec(spec, "train", index).scene.cameras[0]
        fx, fy, cx, cy = cam.K[0, 0], cam.K[1, 1], cam.K[0, 2], cam.K[1, 2]
        assert 400 <= fx <= 700 and 0.95 <= fy / fx <= 1.05
        assert abs(cx - 319.5) <= 8 and abs(cy - 239.5) <= 8
        centres.append((cx, cy))
    assert len(set(centres)) == len(centres)  # jittered per session


def test_spec_hash_and_clip_ids_do_not_depend_on_where_the_spec_lives(tmp_path):
    data = _tiny_data()
    data["splits"] = {"train": 6}
    data["motions"]["sources"] = [{"files": "one/clips", "split": "train"}, {"files": "two/clips", "split": "train"}]
    clip = sequence("walk 2 s", seed=1)
    specs = []
    for place in ("a", "b/deeper"):
        for source in ("one", "two"):
            folder = tmp_path / place / source / "clips"
            folder.mkdir(parents=True)
            write_bvh(clip, folder / "take.bvh")
        specs.append(load_dataset_spec(_write(tmp_path / place, data)))
    a, b = specs
    assert a.base_dir != b.base_dir and spec_hash(a) == spec_hash(b)
    assert a.to_dict()["motions"]["sources"][0]["files"] == "one/clips"  # as written, relative to the spec
    assert DatasetSpec.from_dict(json.loads(json.dumps(a.to_dict()))) == a  # base_dir travels with it
    ids = {motion_clip_id(a, "train", i) for i in range(6)}
    assert ids == {"file:one/clips/take.bvh", "file:two/clips/take.bvh"}  # same folder name, two clips
    assert ids == {motion_clip_id(b, "train", i) for i in range(6)}
    plan = session_spec(a, "train", 0).motion.file
    assert Path(plan).is_absolute() and Path(plan).is_file() and str(tmp_path / "a") in plan


def test_leaving_the_view_at_a_rate(tmp_path):
    data = _tiny_data()
    data["splits"] = {"train": 300}
    data["motions"]["session_s"] = 10
    data["faults"] = {"leave_view": {"rate_per_min": 6, "probability": 0.5, "duration_s": [2.5, 2.5]}}
    spec = load_dataset_spec(_write(tmp_path, data))
    counts = [len(leave_view_request(spec, "train", i)) for i in range(spec.sessions("train"))]
    assert 1.3 <= np.mean(counts) <= 1.7  # Poisson(6/min x 10 s) + one with probability 0.5: 1.5
    index = counts.index(1)
    session, motion = sample_session(spec, "train", index)
    assert "turn_rate_dps=" in session.motion.procedural  # the walk out and back
    predicted = out_of_view_s([session.scene.cameras[0]], motion)[0]
    phase = np.asarray(simulate_spec(session, motion=motion)["cam_phase"])
    measured = np.count_nonzero(phase == PHASES.index("out_of_view")) / session.scene.cameras[0].fps
    # measured within 0.25 s of the asked 2.5 s over 20 sessions (scripts/measure_dataset_phases.py)
    assert abs(measured - 2.5) < 0.5 and abs(predicted - 2.5) < 0.5, (measured, predicted)
    none = next(i for i, n in enumerate(counts) if n == 0)
    assert "turn_rate_dps" not in session_spec(spec, "train", none).motion.procedural
