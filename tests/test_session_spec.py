"""Reproducible sessions: a SessionSpec stored in a recording rebuilds it byte for byte; spec files
are validated with errors naming the file, the key and the problem; seeds come from SeedSequence
children, one per random component; a second camera is refused, not dropped."""

from __future__ import annotations

import importlib.util
import json
import os
from pathlib import Path

import numpy as np
import pytest

from sim.capture import seeds
from sim.body.anatomy import StrapPlacement
from sim.world.camera import PinholeCamera
from sim.sensors.detector import detector_profile
from sim.errors import ConfigError
from sim.capture.faults import Fault
from sim.sensors.imu_errors import profile
from sim.motions.io import load_motion
from sim.motions.procedural.library import make_clip, sequence
from sim.recordings.recording import Recording
from sim.world.scene import Box, MovingPanel, Scene
from sim.capture.seeds import SEED_COMPONENTS, component_seed
from sim.capture.session import SensorSetup, simulate, simulate_spec
from sim.body.skeleton import BodyShape
from sim.capture.spec import MotionSpec, SessionSpec, load_spec

REPO = Path(__file__).resolve().parents[1]
SPECS = sorted(p for p in (REPO / "examples" / "specs").iterdir() if p.suffix in (".json", ".yaml"))

CAMERA = PinholeCamera(position_m=(1.0, 5.0, 1.3), look_at_m=(1.0, 0.0, 0.9), fps=30.0, latency_s=0.04, name="side")
SCENE = Scene(occluders=(Box(center_m=(0.6, 1.5, 0.5), size_m=(0.6, 0.5, 1.0), name="crate"),
                         MovingPanel(size_m=(1.0, 0.05, 2.0), start_m=(-2.0, 1.0, 1.0), end_m=(0.8, 1.0, 1.0),
                                     t_start_s=0.5, t_end_s=1.5, name="door")),
              cameras=(CAMERA,), name="crate_and_door")
FAULTS = (Fault("frame_drops", start_s=0.0, params={"probability": 0.3}),
          Fault("bias_step", start_s=1.0, params={"sensor": "head", "gyro_dps": (1.0, 0.0, -0.5)}),
          Fault("occluder", start_s=1.2, duration_s=0.6, params={"panel": 0, "slide_s": 0.2}),
          Fault("camera_off", event=("pelvis_x_above", 1.5), duration_s=0.2))


def _spec(**changes) -> SessionSpec:
    """A 2 s walk with a box, a panel and four faults, non-default sensor profiles and random straps."""
    base = dict(motion=MotionSpec(procedural="walk 2 s", seed=3), body=BodyShape(height_m=1.8), scene=SCENE,
                imu=profile("xsens").with_(name="xsens_noisy", gyro_noise_dps_rthz=0.08),
                imu_mode="parametric", detector=detector_profile("mediapipe").with_(jitter_frac=0.02),
                faults=FAULTS, straps="random", seed=5)
    return SessionSpec(**{**base, **changes})


def _same_streams(a: Recording, b: Recording) -> None:
    assert sorted(a.streams) == sorted(b.streams)
    for name in a.streams:
        x, y = np.asarray(a.streams[name]), np.asarray(b.streams[name])
        assert (x.dtype, x.shape) == (y.dtype, y.shape), name
        assert x.tobytes() == y.tobytes(), f"stream {name} differs"


def test_recording_spec_rebuilds_the_same_bytes(tmp_path):
    spec = _spec()
    original = simulate(spec)
    path = original.save(tmp_path / "session.npz")
    stored = Recording.load(path).meta["spec"]
    rebuilt = simulate(SessionSpec.from_dict(stored))
    _same_streams(original, rebuilt)
    assert json.dumps(rebuilt.meta, sort_keys=True) == json.dumps(original.meta, sort_keys=True)
    # The stored spec carries what the Python objects said: the same session through the plain API.
    motion = spec.motion.build(spec.body)
    plain = simulate(motion, SensorSetup(scene=SCENE, imu=spec.imu, imu_mode="parametric", detector=spec.detector,
                                         faults=FAULTS, straps="random"), seed=5)
    _same_streams(original, plain)
    assert stored["imu"]["gyro_noise_dps_rthz"] == 0.08 and stored["detector"]["jitter_frac"] == 0.02
    assert stored["scene"]["occluders"][1]["type"] == "moving_panel" and len(stored["faults"]) == 4
    assert not original["cam_frame_valid"].all()  # the faults acted: frame drops and camera off


def test_default_scene_is_stored_resolved():
    spec = SessionSpec(motion=MotionSpec(procedural="idle 1 s"), imu="ideal", imu_mode="parametric", seed=2)
    rec = simulate(spec)
    stored = rec.meta["spec"]
    assert stored["scene"]["name"] == "side_view" and len(stored["scene"]["cameras"]) == 1
    assert stored["imu"]["name"] == "ideal" and stored["version"] == 1
    _same_streams(rec, simulate(SessionSpec.from_dict(stored)))


def _write(tmp_path: Path, data, name: str = "spec.json") -> Path:
    path = tmp_path / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


def _good() -> dict:
    return json.loads(json.dumps(_spec().to_dict()))


def _set(path: list, value, data: dict | None = None) -> dict:
    data = data if data is not None else _good()
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return data


BAD_FILES = [  # (what, contents, key path named, problem named)
    ("misspelt top-level key", lambda: {**_good(), "sed": 3}, "sed", "unknown key"),
    ("width as a string", lambda: _set(["scene", "cameras", 0, "width"], "640"), "scene.cameras[0].width",
     "whole number"),
    ("negative box size", lambda: _set(["scene", "occluders", 0, "size_m"], [0.6, -0.5, 1.0]),
     "scene.occluders[0]", "positive"),
    ("unknown occluder type", lambda: _set(["scene", "occluders", 0, "type"], "sphere"), "scene.occluders[0].type",
     "not an occluder type"),
    ("two numbers for a 3-vector", lambda: _set(["scene", "occluders", 0, "center_m"], [1.0, 2.0]),
     "scene.occluders[0].center_m", "3 values"),
    ("unknown IMU profile", lambda: _set(["imu"], "xsense"), "imu", "unknown IMU profile"),
    ("IMU parameter misspelt", lambda: _set(["imu", "gyro_noise"], 0.1), "imu.gyro_noise", "unknown key"),
    ("detector jitter negative", lambda: _set(["detector", "jitter_frac"], -1.0), "detector", "non-negative"),
    ("fault on a missing sensor", lambda: _set(["faults", 1, "params", "sensor"], "tail"), "faults[1]", "tail"),
    ("fault on a missing panel", lambda: _set(["faults", 2, "params", "panel"], 3), "faults[2]", "moving panels"),
    ("light level above one", lambda: _set(["scene", "lights", 0, "schedule"], [[0.0, 1.5]]), "scene.lights[0]",
     "outside [0, 1]"),
    ("misspelt clip", lambda: _set(["motion", "procedural"], "wlak 2 s"), "motion", "wlak"),
    ("both procedural and file", lambda: _set(["motion", "file"], "clip.bvh"), "motion", "exactly one"),
    ("seed negative", lambda: _set(["seed"], -1), "seed", ">= 0"),
    ("seed not whole", lambda: _set(["seed"], 1.5), "seed", "whole number"),
    ("NaN fps", lambda: _set(["motion", "fps"], float("nan")), "motion.fps", "not finite"),
    ("body height out of range", lambda: _set(["body", "height_m"], 2.5), "body", "height_m"),
    ("version missing", lambda: {k: v for k, v in _good().items() if k != "version"}, "version", "missing"),
    ("newer version", lambda: _set(["version"], 2), "version", "version 1"),
    ("top level a list", lambda: [1, 2], "spec.json", "top level"),
    ("not JSON", lambda: '{"version": 1, "motion": ', "spec.json", "line 1"),
    ("required key missing", lambda: {"version": 1}, "motion", "missing"),
]


@pytest.mark.parametrize("what,contents,key,problem", BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_bad_spec_file_names_file_key_and_problem(tmp_path, what, contents, key, problem):
    path = _write(tmp_path, contents())
    with pytest.raises(ConfigError) as err:
        load_spec(path)
    message = str(err.value)
    assert str(path) in message and key in message and problem in message, message


def test_yaml_spec_and_file_errors(tmp_path):
    good = _write(tmp_path, "version: 1\nmotion: {procedural: walk 2 s, seed: 3}\nimu: consumer\nseed: 4\n", "s.yaml")
    spec = load_spec(good)
    assert spec.imu == profile("consumer") and spec.motion.seed == 3 and spec.seed == 4
    bad = _write(tmp_path, "version: 1\nmotion: {procedural: walk 2 s}\nuse_magnetometer: maybe\n", "b.yaml")
    with pytest.raises(ConfigError, match=r"b\.yaml.*use_magnetometer.*true or false"):
        load_spec(bad)
    with pytest.raises(ConfigError, match=r"nothing\.json.*no such file"):
        load_spec(tmp_path / "nothing.json")
    with pytest.raises(ConfigError, match=r"spec\.txt.*unknown file type"):
        load_spec(_write(tmp_path, "{}", "spec.txt"))


def test_spec_round_trips_through_json():
    for spec in (_spec(), _spec(straps={"head": StrapPlacement(along_m=0.01, tilt_deg=-4.0)}),
                 _spec(straps=tuple(StrapPlacement(around_deg=10.0 * k) for k in range(6)))):
        again = SessionSpec.from_dict(json.loads(json.dumps(spec.to_dict())))
        assert again == spec


def test_motion_frame_range():
    spec = MotionSpec(procedural="walk 3 s", seed=1, fps=50, start_s=0.5, end_s=2.0)
    motion = spec.build(BodyShape(height_m=1.6))
    whole = sequence("walk 3 s", seed=1, fps=50, shape=BodyShape(height_m=1.6))
    assert motion.fps == 50.0 and abs(motion.duration_s - 1.5) < 1e-9
    assert motion.root_pos_m.tobytes() == whole.root_pos_m[25:101].tobytes()


def test_file_motion_spec_found_next_to_the_spec_file(tmp_path, shared_motions):
    """A motion file named relative to the spec file, cut to a frame range and smoothed, rebuilds the
    same session from the recording's stored spec (which holds the resolved path)."""
    clip = shared_motions / "cmu_cc" / "002_01.bvh"
    rel = os.path.relpath(clip, tmp_path)
    path = _write(tmp_path, {"version": 1, "motion": {"file": rel, "rig": "cc_base", "lowpass_hz": 6.0,
                                                      "start_s": 0.5, "end_s": 2.0, "fps": 60},
                             "imu": "ideal", "imu_mode": "parametric", "seed": 1})
    spec = load_spec(path)
    assert Path(spec.motion.file) == clip.resolve()
    motion = spec.motion.build(spec.body)
    reference = load_motion(clip, rig="cc_base", lowpass_hz=6.0).resample(60.0).trim(0.5, 2.0)  # 59.9988 Hz file
    assert abs(motion.duration_s - 1.5) < 1e-9 and motion.root_pos_m.tobytes() == reference.root_pos_m.tobytes()
    rec = simulate(spec)
    _same_streams(rec, simulate(SessionSpec.from_dict(json.loads(json.dumps(rec.meta["spec"])))))


def test_component_seeds_are_fixed_seedsequence_children(monkeypatch):
    """Each component's seed is its own SeedSequence child: the same however many components exist,
    so adding one changes no other component's draws."""
    for s in (0, 1, 7919, 2**40):
        children = np.random.SeedSequence(s).spawn(len(SEED_COMPONENTS) + 3)
        for name, index in SEED_COMPONENTS.items():
            assert component_seed(s, name) == int(children[index].generate_state(1, np.uint64)[0])
    before = {name: component_seed(9, name) for name in SEED_COMPONENTS}
    monkeypatch.setitem(seeds.SEED_COMPONENTS, "new_sensor", max(SEED_COMPONENTS.values()) + 1)
    assert {name: component_seed(9, name) for name in before} == before
    assert component_seed(9, "new_sensor") not in before.values()
    # No two sessions share a stream between components (seed + 7919 made session 0's frame drops
    # session 7919's IMU noise).
    drawn = [component_seed(s, c) for s in (0, 1, 7919, 104729, 104729 + 7919) for c in SEED_COMPONENTS]
    assert len(set(drawn)) == len(drawn)
    with pytest.raises(ConfigError, match="unknown_part"):
        component_seed(0, "unknown_part")


def test_drawing_one_component_leaves_the_others_unchanged():
    """Random straps draw from their own child: the IMU error draws (the gyro bias stream is pure
    draw) and the camera's frame drops are the same bytes with or without them."""
    m = make_clip("walk", seed=1, duration_s=2.0)
    setup = SensorSetup(scene=SCENE, imu_mode="parametric", faults=FAULTS[:1])
    nominal = simulate(m, setup, seed=8)
    strapped = simulate(m, SensorSetup(scene=SCENE, imu_mode="parametric", faults=FAULTS[:1], straps="random"), seed=8)
    assert nominal["imu_gyro_bias_radps"].tobytes() == strapped["imu_gyro_bias_radps"].tobytes()
    assert nominal["cam_frame_valid"].tobytes() == strapped["cam_frame_valid"].tobytes()
    assert nominal["gt_imu_pos_m"].tobytes() != strapped["gt_imu_pos_m"].tobytes()  # the straps did move


def test_second_camera_is_refused_by_name():
    m = make_clip("idle", seed=0, duration_s=1.0)
    scene = Scene(cameras=(PinholeCamera(name="front"), PinholeCamera(position_m=(0.0, 4.0, 1.2), name="left")),
                  name="two_views")
    with pytest.raises(ConfigError, match=r"scene 'two_views': camera 'left' is a second camera"):
        simulate(m, SensorSetup(scene=scene), seed=0)


def test_simulate_spec_refuses_a_setup_too():
    with pytest.raises(ConfigError, match="gives the sensors and the seed"):
        simulate(_spec(), SensorSetup(imu="ideal"))


def test_simulate_spec_takes_the_motion_already_built():
    """A caller that built the spec's motion (a dataset sampler) passes it in: the same recording;
    a motion that is not the spec's is refused before anything is simulated."""
    spec = _spec()
    motion = spec.motion.build(spec.body)
    _same_streams(simulate_spec(spec), simulate_spec(spec, motion=motion))
    wrong = ((make_clip("walk", seed=3, duration_s=2.0, shape=spec.body), "not the spec's motion"),
             (sequence("walk 2 s", seed=4, shape=spec.body), "not the spec's motion"),
             (motion.resample(50.0), "50.0 Hz"), (sequence("walk 2 s", seed=3), "was made for"),
             (sequence("walk 2 s (speed_mps=1.5)", seed=3, shape=spec.body), "not the spec's motion"))
    for other, problem in wrong:
        with pytest.raises(ConfigError, match=problem):
            simulate_spec(spec, motion=other)
    with pytest.raises(ConfigError, match="not the spec's motion"):
        simulate(spec, spec_motion=wrong[1][0])


@pytest.mark.parametrize("path", SPECS, ids=[p.name for p in SPECS])
def test_example_specs_load(path):
    spec = load_spec(path)
    motion = spec.motion.build(spec.body)
    assert motion.duration_s > 1.0 and spec.scene is not None


def _synthesize():
    loader = importlib.util.spec_from_file_location("synthesize", REPO / "scripts" / "synthesize.py")
    module = importlib.util.module_from_spec(loader)
    loader.loader.exec_module(module)
    return module


def test_cli_runs_a_spec_file(tmp_path, capsys):
    spec = _spec(motion=MotionSpec(procedural="walk 2 s", seed=2), faults=FAULTS[:2])
    path = _write(tmp_path, json.dumps(spec.to_dict()))
    out = tmp_path / "run.npz"
    cli = _synthesize()
    assert cli.main(["--spec", str(path), "--out", str(out)]) == 0
    rec = Recording.load(out)
    _same_streams(rec, simulate(spec))
    assert cli.main(["--spec", str(path), "--seed", "3"]) == 2
    assert "drop --seed" in capsys.readouterr().err


def test_cli_flag_sessions_store_their_spec(tmp_path):
    """A session made from the CLI's flags is made through a SessionSpec too: its recording rebuilds."""
    out = tmp_path / "flags.npz"
    assert _synthesize().main(["--motion", "walk 2 s", "--sensors", "--imu-profile", "ideal", "--seed", "3",
                               "--imu-rate", "50", "--out", str(out)]) == 0
    rec = Recording.load(out)
    assert rec.meta["spec"]["motion"]["fps"] == 50.0 and rec.meta["spec"]["seed"] == 3
    _same_streams(rec, simulate(SessionSpec.from_dict(rec.meta["spec"])))
