"""A corpus of bad inputs, each tried as a new user would try it, and the answer each should get.

Every case is: what the user does (a function of a scratch folder), the typed error it must raise
(a `sim.errors.TestbedError` subclass, or `CLI` for the command line: exit status 2 and one
`error:` line, no traceback) and words the message must contain, naming the input and the problem.
`outcome` runs a case and says how it was answered; `tests/test_bad_inputs.py` asserts every case
is answered clearly, and `scripts/validate_bad_inputs.py` counts the answers (run it on an older
tree with PYTHONPATH to get its counts).

Inputs are written into the scratch folder; anything a case would write goes under its `out/`
sub-folder, which must be empty after the failure (no partial files).
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import zipfile
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Callable

import numpy as np

import sim
from sim.errors import ConfigError, MotionFileError, RecordingError, TestbedError

CLI = "cli"  # expected answer of a command-line case: exit 2, an 'error:' line naming the problem


@dataclass(frozen=True)
class Case:
    id: str
    action: Callable[[Path], object]
    error: type | str  # the exception class expected, or CLI
    words: tuple[str, ...]  # each must appear in the message (case-insensitive)
    slow: bool = False  # runs a simulation or a subprocess: left to the script, not the test


@dataclass
class Outcome:
    kind: str  # clear | vague | raw | silent | n/a (the feature is not in the tree tried)
    message: str
    partial: list[str] = field(default_factory=list)


# ------------------------------------------------------------------------------------------ inputs

@lru_cache(maxsize=None)
def _idle():
    from sim.motions.procedural.library import make_clip

    return make_clip("idle", seed=0, duration_s=1.0, fps=30.0)


def _simulate(tmp: Path, **setup):
    """simulate() a one-second idle clip with this SensorSetup (scene given as keyword)."""
    from sim.capture.session import SensorSetup, simulate

    seed = setup.pop("seed", 0)
    return simulate(_idle(), SensorSetup(**setup), seed=seed)


def _scene(**kw):
    from sim.world.scene import Scene

    return Scene(**kw)


def _camera(**kw):
    from sim.world.camera import PinholeCamera

    return PinholeCamera(**kw)


def _occluder_scene(tmp: Path, kind: str, camera_at=(4.0, 0.0, 1.2), **kw):
    import sim.world.scene as sc

    item = getattr(sc, kind)(**kw)
    cam = sc.PinholeCamera(position_m=camera_at, look_at_m=(0.0, 0.0, 1.0))
    return _simulate(tmp, scene=sc.Scene(occluders=(item,), cameras=(cam,)))


def _fault(tmp: Path, kind: str, scene=None, **kw):
    from sim.capture.faults import Fault

    return _simulate(tmp, scene=scene, faults=(Fault(kind, **kw),))


def _bvh_text(tmp: Path) -> str:
    from sim.motions.io.bvh import write_bvh

    return write_bvh(_idle(), tmp / "good.bvh").read_text()


def _bvh(tmp: Path, text: str, **options):
    from sim.motions.io import load_motion

    path = tmp / "clip.bvh"
    path.write_text(text)
    return load_motion(path, **options)


def _bvh_rows(tmp: Path, edit: Callable[[list[str]], None]):
    head, _, body = _bvh_text(tmp).partition("Frame Time:")
    time_line, _, rows = body.partition("\n")
    rows = rows.strip().split("\n")
    edit(rows)
    return _bvh(tmp, head + "Frame Time:" + time_line + "\n" + "\n".join(rows) + "\n")


def _short_then_long(rows: list[str]) -> None:
    a, b = rows[3].split(), rows[4].split()
    b.insert(0, a.pop())
    rows[3], rows[4] = " ".join(a), " ".join(b)


def _amass(tmp: Path, **changes):
    from sim.motions.io import load_motion
    from sim.motions.io.amass import save_amass

    path = save_amass(_idle(), tmp / "clip.npz")
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    for k, v in changes.items():
        if v is None:
            arrays.pop(k, None)
        else:
            arrays[k] = v
    np.savez(path, **arrays)
    return load_motion(path)


def _rig(tmp: Path, rig_text: str | None, rig: str = "rig.json"):
    from sim.motions.io import load_motion
    from sim.motions.io.bvh import write_bvh

    bvh = write_bvh(_idle(), tmp / "clip.bvh")
    if rig_text is not None:
        (tmp / rig).write_text(rig_text)
    return load_motion(bvh, rig=str(tmp / rig) if rig.endswith(".json") else rig)


@lru_cache(maxsize=None)
def _recording_arrays() -> tuple[dict, dict]:
    from sim.capture.session import SensorSetup, simulate

    rec = simulate(_idle(), SensorSetup(imu="ideal", imu_mode="parametric"), seed=0)
    return {k: np.asarray(v) for k, v in rec.streams.items()}, dict(rec.meta)


def _recording(tmp: Path, edit: Callable[[dict, dict], object] | None = None, raw: bytes | None = None):
    """Write a recording file (from a real replay, then edited), then load it as a user would."""
    from sim.recordings.recording import Recording

    path = tmp / "rec.npz"
    if raw is not None:
        path.write_bytes(raw)
    else:
        streams, meta = _recording_arrays()
        streams, meta = {k: v.copy() for k, v in streams.items()}, json.loads(json.dumps(meta))
        meta = (edit(streams, meta) if edit else None) or meta
        np.savez(path, **streams, **{"__meta__.json": np.frombuffer(json.dumps(meta).encode(), np.uint8)})
    rec = Recording.load(path)
    return rec.summary()


def _cli_module():
    """scripts/synthesize.py of the tree `sim` is imported from (so older trees test their own CLI)."""
    script = Path(sim.__file__).resolve().parents[1] / "scripts" / "synthesize.py"
    spec = importlib.util.spec_from_file_location("_synthesize_under_test", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class CliAnswer(Exception):
    """What the CLI answered: exit status and its error output."""

    def __init__(self, rc: int, stderr: str):
        super().__init__(stderr.strip())
        self.rc, self.stderr = rc, stderr


def cli(tmp: Path, *argv: str):
    """Run scripts/synthesize.py's main in-process, as `python scripts/synthesize.py ARGV`."""
    err = io.StringIO()
    rc = 0
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = _cli_module().main([a.replace("{tmp}", str(tmp)) for a in argv])
        except SystemExit as exc:  # argparse's own usage errors
            rc = exc.code if isinstance(exc.code, int) else 2
    if rc == 0:
        return rc
    raise CliAnswer(rc, err.getvalue())


def _video_writer_interrupted(tmp: Path):
    """The overlay writer stopped half-way (Ctrl-C while frames are written)."""
    from sim.capture.overlay import write_overlay_video

    class Frames(list):
        def __iter__(self):
            yield self[0]
            raise KeyboardInterrupt

    frames = Frames([np.zeros((48, 64, 3), np.uint8)] * 3)
    n = len(frames)
    return write_overlay_video(tmp / "out" / "video.mp4", frames, np.zeros((n, 33, 2)), np.zeros((n, 33)),
                               np.zeros(n, np.int8), np.ones(n, bool), 30.0)


def _video_frames_broken(tmp: Path):
    """The frames handed to the writer are not images (a caller's bug): typed error, no temp file."""
    from sim.capture.overlay import write_overlay_video

    frames = [np.zeros((48, 64, 3), np.uint8), None]
    return write_overlay_video(tmp / "out" / "video.mp4", frames, np.zeros((2, 33, 2)), np.zeros((2, 33)),
                               np.zeros(2, np.int8), np.ones(2, bool), 30.0)


# ------------------------------------------------------------------------------------------ corpus

def _c(id, action, error, *words, **kw) -> Case:
    return Case(id, action, error, tuple(words), **kw)


def _panel(**kw):
    from sim.world.scene import MovingPanel

    base = dict(size_m=(1.0, 0.05, 2.0), start_m=(0.0, 6.0, 1.0), end_m=(2.0, 2.0, 1.0), t_start_s=0.2, t_end_s=0.8)
    base.update(kw)
    return MovingPanel(**base)


def _light(**kw):
    from sim.world.scene import Light

    return Light(**kw)


def _zone(**kw):
    from sim.world.magnetic import MagneticZone

    return MagneticZone(**kw)


def _zone_scene(**kw):
    return _scene(magnetic_zones=(_zone(**kw),))


def _imu_with(**kw):
    from sim.sensors.imu_errors import profile

    return profile("xsens").with_(**kw)


def _detector_with(**kw):
    from sim.sensors.detector import detector_profile

    return detector_profile("mediapipe").with_(**kw)


def _clip(name, **kw):
    from sim.motions.procedural.library import make_clip

    return make_clip(name, **kw)


def _seq(text, **kw):
    from sim.motions.procedural.library import sequence

    return sequence(text, **kw)


def _strap(**kw):
    from sim.body.anatomy import StrapPlacement  # ImportError on trees from before strap placements: n/a

    return StrapPlacement(**kw)


def _shape(**kw):
    from sim.body.skeleton import BodyShape

    return BodyShape(**kw)


def _replace_rows(fn):
    return lambda tmp: _bvh_rows(tmp, fn)


def _text_edit(fn):
    return lambda tmp: _bvh(tmp, fn(_bvh_text(tmp)))


def _drop_time_monotonic(streams, meta):
    streams["time_s"][5] = streams["time_s"][2]


def _status_out_of_range(streams, meta):
    streams["cam_landmark_status"][3, 5] = 7


def _drop_stream(streams, meta):
    del streams["time_s"]


def _one_frame_bvh(text: str) -> str:
    head, _, body = text.partition("Frames:")
    count, _, rest = body.partition("\n")
    time_line, _, rows = rest.partition("\n")
    return head + "Frames: 1\n" + time_line + "\n" + rows.split("\n")[0] + "\n"


def _zero_frames(streams, meta):
    for k, v in streams.items():
        if v.ndim and v.shape[0] == len(_recording_arrays()[0]["time_s"]):
            streams[k] = v[:0]


def _rig_lacking_joint(tmp: Path):
    from sim.motions.io.retarget import builtin_rigs

    rig = json.loads(json.dumps(builtin_rigs()["smpl"]))
    rig["name"] = "renamed"
    rig["joints"]["pelvis"] = "Hips"
    return _rig(tmp, json.dumps(rig))


def _duplicate_joint_bvh(text: str) -> str:
    return text.replace("JOINT l_knee", "JOINT l_hip", 1)


def _no_frames_line(text: str) -> str:
    head, _, body = text.partition("Frames:")
    return head + body.partition("\n")[2]


def _pillar_cam(tmp):
    return _occluder_scene(tmp, "Pillar", camera_at=(4.0, 0.0, 1.2), center_xy=(4.1, 0.0), radius_m=0.3)


def _dataset_spec(tmp: Path, text: str):
    """Load a dataset spec written as `text` (YAML) in the scratch folder."""
    from sim.datasets.spec import load_dataset_spec

    path = tmp / "data.yaml"
    path.write_text("version: 1\nsplits: {train: 1}\n" + text, encoding="utf-8")
    return load_dataset_spec(path)


def _noncommercial_clips(tmp: Path):
    (tmp / "nc").mkdir(exist_ok=True)
    (tmp / "nc" / "LICENSE").write_text("CC BY-NC 4.0 (Attribution-NonCommercial 4.0 International)\n")
    (tmp / "nc" / "a.bvh").write_text("HIERARCHY\n")
    return _dataset_spec(tmp, "motions: {sources: [{files: nc, split: train}]}\n")


CASES: list[Case] = [
    # --- scene objects
    _c("box negative size", lambda t: _occluder_scene(t, "Box", center_m=(2, 2, 0.5), size_m=(-1, 0.3, 1)),
       ConfigError, "box", "size_m", "positive"),
    _c("box size of two values", lambda t: _occluder_scene(t, "Box", center_m=(2, 2, 0.5), size_m=(1, 1)),
       ConfigError, "box", "size_m", "3 numbers"),
    _c("box centre NaN", lambda t: _occluder_scene(t, "Box", center_m=(np.nan, 2, 0.5), size_m=(1, 1, 1)),
       ConfigError, "box", "center_m", "finite"),
    _c("box size as text", lambda t: _occluder_scene(t, "Box", center_m=(2, 2, 0.5), size_m="1 1 1"),
       ConfigError, "box", "size_m"),
    _c("pillar radius 0", lambda t: _occluder_scene(t, "Pillar", center_xy=(2, 2), radius_m=0.0),
       ConfigError, "pillar", "radius_m", "positive"),
    _c("pillar negative height", lambda t: _occluder_scene(t, "Pillar", center_xy=(2, 2), height_m=-1.0),
       ConfigError, "pillar", "height_m", "positive"),
    _c("wall zero thickness", lambda t: _occluder_scene(t, "Wall", start_xy=(-2, 3), end_xy=(2, 3), thickness_m=0.0),
       ConfigError, "wall", "thickness_m", "positive"),
    _c("wall of zero length", lambda t: _occluder_scene(t, "Wall", start_xy=(1, 3), end_xy=(1, 3)),
       ConfigError, "wall", "coincide"),
    _c("panel ends before it starts", lambda t: _simulate(t, scene=_scene(occluders=(_panel(t_start_s=0.8, t_end_s=0.2),))),
       ConfigError, "panel", "t_end_s"),
    _c("panel negative size", lambda t: _simulate(t, scene=_scene(occluders=(_panel(size_m=(1.0, -0.05, 2.0)),))),
       ConfigError, "panel", "size_m", "positive"),
    _c("unknown occluder object", lambda t: _simulate(t, scene=_scene(occluders=("box",))),
       ConfigError, "unknown occluder", "'box'"),
    _c("occluders not a tuple", lambda t: _simulate(t, scene=_scene(occluders=_panel())),
       ConfigError, "occluders", "tuple"),
    _c("camera inside a pillar", _pillar_cam, ConfigError, "camera", "inside occluder", "pillar"),
    _c("camera inside a wall", lambda t: _occluder_scene(t, "Wall", camera_at=(4.0, 0.0, 1.2), start_xy=(4.0, -3.0),
                                                         end_xy=(4.0, 3.0), thickness_m=0.3),
       ConfigError, "camera", "inside occluder", "wall"),
    _c("camera inside a yawed box", lambda t: _occluder_scene(t, "Box", camera_at=(4.0, 0.0, 1.2), center_m=(4.3, 0.3, 1.2),
                                                              size_m=(1.2, 0.2, 1.0), yaw_deg=45.0),
       ConfigError, "camera", "inside occluder", "box"),
    _c("camera on a moving panel's path",
       lambda t: _simulate(t, scene=_scene(occluders=(_panel(start_m=(4.0, 4.0, 1.2), end_m=(4.0, -4.0, 1.2),
                                                             size_m=(1.0, 0.3, 2.0)),))),
       ConfigError, "camera", "inside occluder", "panel"),
    _c("scene without a camera", lambda t: _simulate(t, scene=_scene(cameras=())), ConfigError, "no camera"),
    _c("scene camera is not a camera", lambda t: _simulate(t, scene=_scene(cameras=((4, 0, 1.2),))),
       ConfigError, "unknown camera"),
    _c("two cameras of one name", lambda t: _scene(cameras=(_camera(), _camera(position_m=(0, 4, 1.2)))),
       ConfigError, "camera names", "unique"),
    # --- lights
    _c("light level above 1", lambda t: _scene(lights=(_light(schedule=((0.0, 1.5),)),)), ConfigError,
       "light", "1.5", "[0, 1]"),
    _c("light schedule unsorted", lambda t: _simulate(t, scene=_scene(lights=(_light(schedule=((1.0, 1.0), (0.0, 0.0))),))),
       ConfigError, "light", "schedule", "increasing order"),
    _c("light schedule not pairs", lambda t: _scene(lights=(_light(schedule=((0.0, 1.0, 2.0),)),)), ConfigError,
       "light", "schedule", "pairs"),
    _c("light schedule NaN time", lambda t: _simulate(t, scene=_scene(lights=(_light(schedule=((np.nan, 1.0),)),))),
       ConfigError, "light", "schedule", "finite"),
    _c("light direction zero", lambda t: _simulate(t, scene=_scene(lights=(_light(direction=(0, 0, 0)),))),
       ConfigError, "light", "direction", "zero"),
    _c("two lights of one name", lambda t: _simulate(t, scene=_scene(lights=(_light(), _light()))),
       ConfigError, "light names", "unique"),
    # --- magnetic zones
    _c("magnetic zone negative radius", lambda t: _simulate(t, scene=_zone_scene(center_m=(1, 1, 1), radius_m=-1.0)),
       ConfigError, "magnetic zone", "radius_m", "positive"),
    _c("magnetic zone NaN strength", lambda t: _simulate(t, scene=_zone_scene(center_m=(1, 1, 1), strength_ut=np.nan)),
       ConfigError, "magnetic zone", "strength_ut", "finite"),
    _c("magnetic zone centre of two values", lambda t: _simulate(t, scene=_zone_scene(center_m=(1, 1))),
       ConfigError, "magnetic zone", "center_m", "3 finite"),
    _c("magnetic zone negative strength", lambda t: _zone(center_m=(1, 1, 1), strength_ut=-5.0), ConfigError,
       "magnetic zone", "strength_ut", ">= 0"),
    # --- camera intrinsics, pose, clock, lens
    _c("camera width 640.5", lambda t: _simulate(t, scene=_scene(cameras=(_camera(width=640.5),))),
       ConfigError, "camera", "width", "whole number"),
    _c("camera width as text", lambda t: _camera(width="640"), ConfigError, "camera", "width"),
    _c("camera height 0", lambda t: _camera(height=0), ConfigError, "camera", "resolution"),
    _c("camera fov 0", lambda t: _camera(fov_deg=0.0), ConfigError, "camera", "field of view"),
    _c("camera fov 200", lambda t: _camera(fov_deg=200.0), ConfigError, "camera", "field of view"),
    _c("camera fx negative", lambda t: _camera(fx=-500.0, fy=500.0, cx=320.0, cy=240.0), ConfigError,
       "camera", "focal"),
    _c("camera fx without cx", lambda t: _camera(fx=500.0, fy=500.0), ConfigError, "camera", "fx, fy, cx, cy"),
    _c("camera principal point outside", lambda t: _simulate(t, scene=_scene(cameras=(_camera(fx=500.0, fy=500.0, cx=-300.0, cy=240.0),))),
       ConfigError, "camera", "principal point"),
    _c("camera distortion of 3", lambda t: _camera(distortion=(0.1, 0.0, 0.0)), ConfigError, "camera", "distortion"),
    _c("camera distortion too strong", lambda t: _simulate(t, scene=_scene(cameras=(_camera(distortion=(-1.0, 0.0, 0.0, 0.0)),))),
       ConfigError, "camera", "distortion", "too strong"),
    _c("camera fps 0", lambda t: _camera(fps=0.0), ConfigError, "camera", "frame rate"),
    _c("camera fps as text", lambda t: _camera(fps="30"), ConfigError, "camera", "fps"),
    _c("camera latency negative", lambda t: _camera(latency_s=-0.1), ConfigError, "camera", "latency"),
    _c("camera position NaN", lambda t: _simulate(t, scene=_scene(cameras=(_camera(position_m=(np.nan, 0, 1)),))),
       ConfigError, "camera", "position_m", "finite"),
    _c("camera position of two values", lambda t: _camera(position_m=(4.0, 0.0)), ConfigError, "camera", "position_m"),
    _c("camera latency as text", lambda t: _camera(latency_s="0.1"), ConfigError, "camera", "latency_s"),
    _c("camera looking at itself", lambda t: _camera(position_m=(1, 1, 1), look_at_m=(1, 1, 1)), ConfigError,
       "camera", "look_at_m"),
    _c("camera looking straight down", lambda t: _camera(position_m=(0, 0, 4), look_at_m=(0, 0, 0)), ConfigError,
       "camera", "straight"),
    _c("camera facing away", lambda t: _simulate(t, scene=_scene(cameras=(_camera(position_m=(4, 0, 1.2), look_at_m=(8, 0, 1.0)),))),
       ConfigError, "camera", "never sees"),
    # --- faults
    _c("fault unknown kind", lambda t: _fault(t, "earthquake", start_s=0.5), ConfigError, "earthquake", "unknown kind"),
    _c("fault with start and event", lambda t: _fault(t, "camera_off", start_s=0.5, event=("pelvis_x_above", 1.0)),
       ConfigError, "camera_off", "exactly one"),
    _c("fault with neither start nor event", lambda t: _fault(t, "camera_off"), ConfigError, "camera_off", "exactly one"),
    _c("fault negative start", lambda t: _fault(t, "camera_off", start_s=-1.0), ConfigError, "start_s", ">= 0"),
    _c("fault start as text", lambda t: _fault(t, "camera_off", start_s="1"), ConfigError, "start_s"),
    _c("fault unknown event", lambda t: _fault(t, "camera_off", event=("pelvis_z_above", 1.0)), ConfigError,
       "unknown event", "pelvis_z_above"),
    _c("fault NaN event threshold", lambda t: _fault(t, "camera_off", event=("pelvis_x_above", float("nan"))),
       ConfigError, "event threshold", "finite"),
    _c("fault event threshold as text", lambda t: _fault(t, "camera_off", event=("pelvis_x_above", "2")),
       ConfigError, "event threshold"),
    _c("fault event without threshold", lambda t: _fault(t, "camera_off", event="pelvis_x_above"),
       ConfigError, "event", "threshold"),
    _c("fault zero duration", lambda t: _fault(t, "camera_off", start_s=0.5, duration_s=0.0), ConfigError,
       "duration_s", "positive"),
    _c("fault unknown sensor", lambda t: _fault(t, "imu_dropout", start_s=0.5, params={"sensor": "left_ear"}),
       ConfigError, "left_ear", "does not exist"),
    _c("fault bias step of 2 values", lambda t: _fault(t, "bias_step", start_s=0.5, params={"sensor": "pelvis", "gyro_dps": (1, 2)}),
       ConfigError, "gyro_dps", "3 values"),
    _c("fault drop probability 1.5", lambda t: _fault(t, "frame_drops", start_s=0.5, params={"probability": 1.5}),
       ConfigError, "probability"),
    _c("fault drop probability as text", lambda t: _fault(t, "frame_drops", start_s=0.5, params={"probability": "0.5"}),
       ConfigError, "probability"),
    _c("fault light without level", lambda t: _fault(t, "light", start_s=0.5), ConfigError, "level"),
    _c("fault misspelt parameter", lambda t: _fault(t, "frame_drops", start_s=0.5, params={"probability": 0.2, "probabilty": 0.5}),
       ConfigError, "probabilty", "unknown parameter"),
    _c("fault negative fade", lambda t: _fault(t, "light", start_s=0.5, params={"level": 0.0, "fade_s": -1.0}),
       ConfigError, "fade_s", "positive"),
    _c("fault panel index missing", lambda t: _fault(t, "occluder", start_s=0.5, params={"panel": 0}),
       ConfigError, "panel", "moving panels"),
    _c("fault panel index fractional",
       lambda t: _fault(t, "occluder", scene=_scene(occluders=(_panel(),)), start_s=0.5, params={"panel": 0.5}),
       ConfigError, "panel", "index"),
    _c("fault zone index missing", lambda t: _fault(t, "magnetic", start_s=0.5, params={"zone": 2}),
       ConfigError, "zone", "magnetic zones"),
    _c("faults given as one fault", lambda t: _simulate(t, faults=importlib.import_module("sim.capture.faults").Fault("camera_off", start_s=0.5)),
       ConfigError, "faults", "tuple"),
    _c("fault duration as text", lambda t: _fault(t, "camera_off", start_s=0.5, duration_s="2"), ConfigError,
       "duration_s"),
    _c("fault params not a dict", lambda t: _fault(t, "light", start_s=0.5, params=[("level", 0.0)]), ConfigError,
       "params", "dict"),
    # --- sensor setup, seeds
    _c("unknown IMU profile", lambda t: _simulate(t, imu="military"), ConfigError, "military", "unknown IMU profile"),
    _c("unknown detector profile", lambda t: _simulate(t, detector="perfect"), ConfigError, "perfect", "unknown detector"),
    _c("unknown IMU mode", lambda t: _simulate(t, imu_mode="kalman"), ConfigError, "imu_mode", "kalman"),
    _c("unknown visibility", lambda t: _simulate(t, visibility="psychic"), ConfigError, "visibility", "psychic"),
    _c("straps misspelt", lambda t: _strap() and _simulate(t, straps="randm"), ConfigError, "straps", "randm"),
    _c("five strap placements", lambda t: _simulate(t, straps=(_strap(),) * 5), ConfigError, "straps", "6"),
    _c("strap unknown sensor", lambda t: _simulate(t, straps={"left_ear": _strap()}), ConfigError, "straps", "left_ear"),
    _c("strap shifted off the bone", lambda t: _strap(along_m=0.5), ConfigError, "along_m"),
    _c("simulate seed -1", lambda t: _simulate(t, seed=-1), ConfigError, "seed", ">= 0"),
    _c("simulate seed -1, random straps", lambda t: _strap() and _simulate(t, seed=-1, straps="random"), ConfigError,
       "seed", ">= 0"),
    _c("strap tilt 90 deg", lambda t: _strap(tilt_deg=90.0), ConfigError, "tilt_deg"),
    _c("simulate seed 1.5", lambda t: _simulate(t, seed=1.5), ConfigError, "seed", "whole number"),
    _c("scene is not a Scene", lambda t: _simulate(t, scene="lab"), ConfigError, "scene", "lab"),
    # --- profiles
    _c("IMU profile negative noise", lambda t: _imu_with(gyro_noise_dps_rthz=-1.0), ConfigError,
       "gyro_noise_dps_rthz", "non-negative"),
    _c("IMU profile NaN bias", lambda t: _imu_with(gyro_bias_dps=float("nan")), ConfigError, "gyro_bias_dps"),
    _c("IMU profile drop probability 1", lambda t: _imu_with(drop_probability=1.0), ConfigError, "drop_probability"),
    _c("IMU profile unknown setting", lambda t: _imu_with(gyro_noise=0.1), ConfigError, "gyro_noise"),
    _c("IMU profile value as text", lambda t: _imu_with(gyro_noise_dps_rthz="0.1"), ConfigError,
       "gyro_noise_dps_rthz"),
    _c("detector jitter_corr 1.2", lambda t: _detector_with(jitter_corr=1.2), ConfigError, "jitter_corr", "below 1"),
    _c("detector negative jitter", lambda t: _detector_with(jitter_frac=-0.1), ConfigError, "jitter_frac", "non-negative"),
    _c("detector unknown setting", lambda t: _detector_with(jiter_frac=0.1), ConfigError, "jiter_frac", "no setting"),
    _c("detector value as text", lambda t: _detector_with(jitter_frac="0.1"), ConfigError, "jitter_frac"),
    # --- motion specs
    _c("sequence 'walk -3 s'", lambda t: _seq("walk -3 s"), ConfigError, "walk -3 s", "duration"),
    _c("sequence 'walk 4' (no unit)", lambda t: _seq("walk 4"), ConfigError, "walk 4", "unit"),
    _c("sequence 'walk 700 s'", lambda t: _seq("walk 700 s"), ConfigError, "700", "600"),
    _c("sequence 'walk 0 s'", lambda t: _seq("walk 0 s"), ConfigError, "walk 0 s", "duration"),
    _c("sequence 'walk 4 min'", lambda t: _seq("walk 4 min"), ConfigError, "walk 4 min", "duration"),
    _c("sequence unknown clip", lambda t: _seq("moonwalk"), ConfigError, "moonwalk", "unknown clip"),
    _c("sequence of commas", lambda t: _seq(" , ,"), ConfigError, "names no clips"),
    _c("sequence seated start", lambda t: _seq("walk 2 s, sit still 2 s"), ConfigError, "sit_still", "seated"),
    _c("sequence seed -1", lambda t: _seq("walk 2 s", seed=-1), ConfigError, "seed"),
    _c("clip seed -1", lambda t: _clip("walk", seed=-1), ConfigError, "seed"),
    _c("clip speed as text", lambda t: _clip("walk", speed_mps="fast"), ConfigError, "speed_mps", "number"),
    _c("clip speed NaN", lambda t: _clip("walk", speed_mps=float("nan")), ConfigError, "speed_mps"),
    _c("clip side as number", lambda t: _clip("reach", side=1), ConfigError, "side"),
    _c("clip side not a side", lambda t: _clip("reach", side="middle"), ConfigError, "side", "middle"),
    _c("clip walk speed negative", lambda t: _clip("walk", speed_mps=-1.0), ConfigError, "speed_mps"),
    _c("clip wave at 0 Hz", lambda t: _clip("wave", frequency_hz=0.0), ConfigError, "frequency_hz"),
    _c("clip unknown parameter", lambda t: _clip("walk", sped=1.0), ConfigError, "sped", "no parameter"),
    _c("clip fps 5", lambda t: _clip("walk", fps=5.0), ConfigError, "fps", "[10, 1000]"),
    _c("clip duration negative", lambda t: _clip("walk", duration_s=-2.0), ConfigError, "duration_s"),
    # --- motion files: BVH
    _c("BVH missing", lambda t: importlib.import_module("sim.motions.io").load_motion(t / "nope.bvh"), MotionFileError,
       "nope.bvh", "no such"),
    _c("BVH empty", lambda t: _bvh(t, ""), MotionFileError, "clip.bvh", "empty"),
    _c("BVH without MOTION", _text_edit(lambda s: s.partition("MOTION")[0]), MotionFileError, "clip.bvh", "MOTION"),
    _c("BVH truncated mid-data", _text_edit(lambda s: s[: len(s) - 500]), MotionFileError, "clip.bvh", "truncated"),
    _c("BVH row short then long", _replace_rows(_short_then_long), MotionFileError, "clip.bvh", "frame 4", "values"),
    _c("BVH non-numeric value", _replace_rows(lambda r: r.__setitem__(2, r[2].replace(" ", " x ", 1))),
       MotionFileError, "clip.bvh", "non-numeric"),
    _c("BVH frame time 0", _text_edit(lambda s: s.replace("Frame Time: 0.03333333", "Frame Time: 0")),
       MotionFileError, "clip.bvh", "Frame Time"),
    _c("BVH frames count too high", _text_edit(lambda s: s.replace("Frames: 31", "Frames: 40")), MotionFileError,
       "clip.bvh", "truncated"),
    _c("BVH one frame", _text_edit(_one_frame_bvh), MotionFileError, "clip.bvh", "frames"),
    _c("BVH unknown channel", _text_edit(lambda s: s.replace("Xrotation", "Wrotation", 1)), MotionFileError,
       "clip.bvh", "unknown channels"),
    _c("BVH unbalanced braces", _text_edit(lambda s: s.replace("}", "", 1)), MotionFileError, "clip.bvh", "braces"),
    _c("BVH binary file", lambda t: (t / "clip.bvh").write_bytes(b"\xff\xfe\x00\x81" * 64) and
       importlib.import_module("sim.motions.io").load_motion(t / "clip.bvh"), MotionFileError, "clip.bvh", "text"),
    _c("BVH unknown units", lambda t: _bvh(t, _bvh_text(t), units="furlong"), ConfigError, "units", "furlong"),
    _c("BVH unknown up axis", lambda t: _bvh(t, _bvh_text(t), up_axis="x"), ConfigError, "up_axis"),
    _c("motion file of unknown type", lambda t: importlib.import_module("sim.motions.io").load_motion(t / "clip.fbx"), MotionFileError,
       "clip.fbx", "unknown motion file type"),
    _c("BVH duplicate joint names", _text_edit(_duplicate_joint_bvh), MotionFileError, "clip.bvh", "not unique"),
    _c("BVH without Frames line", _text_edit(_no_frames_line), MotionFileError, "clip.bvh", "Frames:"),
    _c("BVH not starting with HIERARCHY", _text_edit(lambda s: "HIERARCHY2" + s[9:]), MotionFileError, "clip.bvh",
       "HIERARCHY"),
    # --- rig maps
    _c("rig map missing", lambda t: _rig(t, None), MotionFileError, "rig.json", "no such"),
    _c("rig map not JSON", lambda t: _rig(t, "{joints: pelvis}"), MotionFileError, "rig.json", "JSON"),
    _c("rig map without joints", lambda t: _rig(t, '{"name": "x"}'), MotionFileError, "joints"),
    _c("rig map of non-SMPL names", lambda t: _rig(t, '{"name": "x", "joints": {"hips": "pelvis"}}'), MotionFileError,
       "hips", "SMPL"),
    _c("rig map is a list", lambda t: _rig(t, '["pelvis"]'), MotionFileError, "rig.json", "joints"),
    _c("rig map empty file", lambda t: _rig(t, ""), MotionFileError, "rig.json", "JSON"),
    _c("rig map names joints the file lacks", _rig_lacking_joint, MotionFileError, "renamed", "Hips", "lacks"),
    _c("rig unknown built-in", lambda t: _rig(t, None, rig="mixamo"), MotionFileError, "mixamo", "unknown rig"),
    # --- motion files: AMASS
    _c("AMASS rate empty array", lambda t: _amass(t, mocap_framerate=np.zeros(0)), MotionFileError, "clip.npz",
       "frame rate"),
    _c("AMASS rate as text", lambda t: _amass(t, mocap_framerate=np.array("fast")), MotionFileError, "clip.npz",
       "frame rate"),
    _c("AMASS rate missing", lambda t: _amass(t, mocap_framerate=None), MotionFileError, "clip.npz", "frame rate"),
    _c("AMASS rate 0", lambda t: _amass(t, mocap_framerate=np.array(0.0)), MotionFileError, "clip.npz", "frame rate"),
    _c("AMASS without poses", lambda t: _amass(t, poses=None), MotionFileError, "clip.npz", "poses"),
    _c("AMASS poses of width 70", lambda t: _amass(t, poses=np.zeros((31, 70))), MotionFileError, "clip.npz", "poses"),
    _c("AMASS trans wrong length", lambda t: _amass(t, trans=np.zeros((5, 3))), MotionFileError, "clip.npz", "trans"),
    _c("AMASS without trans", lambda t: _amass(t, trans=None), MotionFileError, "clip.npz", "trans"),
    _c("AMASS poses as text", lambda t: _amass(t, poses=np.full((31, 156), "x")), MotionFileError, "clip.npz", "poses",
       "number"),
    _c("AMASS NaN pose", lambda t: _amass(t, poses=np.full((31, 156), np.nan)), MotionFileError, "clip.npz", "NaN"),
    _c("AMASS one frame", lambda t: _amass(t, poses=np.zeros((1, 156)), trans=np.zeros((1, 3))), MotionFileError,
       "clip.npz", "frames"),
    _c("AMASS not a zip", lambda t: (t / "clip.npz").write_text("hello") and importlib.import_module("sim.motions.io").load_motion(t / "clip.npz"),
       MotionFileError, "clip.npz", "npz"),
    _c("AMASS empty file", lambda t: (t / "clip.npz").write_bytes(b"") or importlib.import_module("sim.motions.io").load_motion(t / "clip.npz"),
       MotionFileError, "clip.npz", "empty"),
    # --- body shapes
    _c("body 2.5 m tall", lambda t: _shape(height_m=2.5), ConfigError, "height_m", "range"),
    _c("body leg ratio NaN", lambda t: _shape(leg_ratio=float("nan")), ConfigError, "leg_ratio"),
    _c("body height as text", lambda t: _shape(height_m="1.7"), ConfigError, "height_m"),
    _c("body width ratio 2", lambda t: _shape(width_ratio=2.0), ConfigError, "width_ratio"),
    _c("body mass 10 kg", lambda t: _shape(mass_kg=10.0), ConfigError, "mass_kg"),
    # --- recordings (Recording.load: I7a's)
    _c("recording missing", lambda t: importlib.import_module("sim.recordings.recording").Recording.load(t / "none.npz"),
       RecordingError, "none.npz", "no such"),
    _c("recording not a zip", lambda t: _recording(t, raw=b"garbage" * 10), RecordingError, "rec.npz", "readable"),
    _c("recording meta is a JSON list", lambda t: _recording(t, lambda s, m: [1, 2]), RecordingError, "rec.npz",
       "metadata"),
    _c("recording time not increasing", lambda t: _recording(t, _drop_time_monotonic), RecordingError, "rec.npz",
       "time_s"),
    _c("recording label out of range", lambda t: _recording(t, _status_out_of_range), RecordingError, "rec.npz",
       "cam_landmark_status"),
    _c("recording of 0 frames", lambda t: _recording(t, _zero_frames), RecordingError, "rec.npz", "frames"),
    _c("recording stream missing", lambda t: _recording(t, _drop_stream), RecordingError,
       "rec.npz", "time_s"),
    # --- command line (in-process main(); the same checks as a subprocess, without the start-up)
    _c("CLI --seed -1", lambda t: cli(t, "--motion", "idle", "--seed", "-1"), CLI, "--seed", ">= 0"),
    _c("CLI --seed abc", lambda t: cli(t, "--motion", "idle", "--seed", "abc"), CLI, "--seed", "invalid int"),
    _c("CLI --out in a file", lambda t: (t / "afile").write_text("x") and cli(t, "--motion", "idle 2 s", "--out", "{tmp}/afile/rec.npz"),
       CLI, "--out", "afile"),
    _c("CLI --out is a folder", lambda t: (t / "out" / "x.npz").mkdir(parents=True) or cli(t, "--motion", "idle 2 s", "--out", "{tmp}/out/x.npz"),
       CLI, "--out", "folder"),
    _c("CLI --out not .npz", lambda t: cli(t, "--motion", "idle", "--out", "{tmp}/out/rec.csv"), CLI, "--out", ".npz"),
    _c("CLI --video in a file", lambda t: (t / "afile").write_text("x") and cli(t, "--motion", "idle 2 s", "--sensors", "--video", "{tmp}/afile/v.mp4"),
       CLI, "--video", "afile"),
    _c("CLI --video not .mp4", lambda t: cli(t, "--motion", "idle", "--sensors", "--video", "{tmp}/out/v.avi"), CLI,
       "--video", ".mp4"),
    _c("CLI --imu-rate 5", lambda t: cli(t, "--motion", "idle", "--imu-rate", "5"), CLI, "--imu-rate", "[10, 1000]"),
    _c("CLI --imu-rate nan", lambda t: cli(t, "--motion", "idle", "--imu-rate", "nan"), CLI, "--imu-rate"),
    _c("CLI --height 3", lambda t: cli(t, "--motion", "idle", "--height", "3"), CLI, "height_m", "range"),
    _c("CLI --motion 'walk 4'", lambda t: cli(t, "--motion", "walk 4"), CLI, "walk 4", "unit"),
    _c("CLI missing BVH", lambda t: cli(t, "--motion", "{tmp}/none.bvh"), CLI, "none.bvh", "no such"),
    _c("CLI empty --motion", lambda t: cli(t, "--motion", "  "), CLI, "motion", "empty"),
    _c("CLI --height abc", lambda t: cli(t, "--motion", "idle", "--height", "abc"), CLI, "--height", "invalid float"),
    _c("CLI --imu-profile without --sensors", lambda t: cli(t, "--motion", "idle", "--imu-profile", "consumer"), CLI,
       "--imu-profile", "--sensors"),
    _c("CLI --detector without --sensors", lambda t: cli(t, "--motion", "idle", "--detector", "poor"), CLI,
       "--detector", "--sensors"),
    _c("CLI --rig on a clip", lambda t: cli(t, "--motion", "idle", "--rig", "cmu"), CLI, "--rig", "BVH"),
    _c("CLI --straps without --sensors", lambda t: cli(t, "--motion", "idle", "--straps", "random"), CLI, "--straps"),
    _c("CLI unknown IMU profile", lambda t: cli(t, "--motion", "idle", "--sensors", "--imu-profile", "military"), CLI,
       "military", "unknown IMU profile"),
    _c("CLI --lowpass-hz on a clip", lambda t: cli(t, "--motion", "idle", "--lowpass-hz", "4"), CLI, "--lowpass-hz"),
    _c("CLI --lowpass-hz negative", lambda t: cli(t, "--motion", "{tmp}/x.bvh", "--lowpass-hz", "-3"), CLI,
       "--lowpass-hz"),
    # --- writers interrupted
    _c("video writer interrupted", _video_writer_interrupted, KeyboardInterrupt),
    _c("video writer given broken frames", _video_frames_broken, ConfigError, "video.mp4", "frame"),
    # --- dataset specs
    _c("dataset spec unknown key", lambda t: _dataset_spec(t, "cameras: {zoom: 2}\n"), ConfigError, "data.yaml",
       "cameras.zoom", "unknown key"),
    _c("dataset spec reversed range", lambda t: _dataset_spec(t, "cameras: {distance_m: [8, 3]}\n"), ConfigError,
       "data.yaml", "cameras.distance_m", "reversed range"),
    _c("dataset spec camera inside the person", lambda t: _dataset_spec(t, "cameras: {distance_m: [0.1, 2]}\n"),
       ConfigError, "data.yaml", "cameras.distance_m", "below"),
    _c("dataset spec camera below the floor", lambda t: _dataset_spec(t, "cameras: {pitch_deg: [-80, -60]}\n"),
       ConfigError, "data.yaml", "cameras.pitch_deg", "min_height_m"),
    _c("dataset spec weights sum to 0", lambda t: _dataset_spec(t, "sensors: {imu: {profile: {xsens: 0}}}\n"),
       ConfigError, "data.yaml", "sensors.imu.profile", "sum to 0"),
    _c("dataset spec missing motion folder", lambda t: _dataset_spec(t, "motions: {sources: [{files: gone}]}\n"),
       ConfigError, "data.yaml", "motions.sources[0].files", "does not exist"),
    _c("dataset spec CC BY-NC clip in train", _noncommercial_clips, ConfigError, "data.yaml", "a.bvh",
       "non-commercial", "train"),
]


def outcome(case: Case, tmp: Path) -> Outcome:
    """Run one case in scratch folder `tmp` and say how it was answered."""
    tmp.mkdir(parents=True, exist_ok=True)
    try:
        case.action(tmp)
    except CliAnswer as exc:
        message = exc.stderr
        if "Traceback" in message:
            kind = "raw"
        elif case.error == CLI and exc.rc == 2 and all(w.lower() in message.lower() for w in case.words):
            kind = "clear"
        else:
            kind = "vague"
    except ImportError as exc:  # the feature is not in this tree (counting an older tree)
        message, kind = f"{type(exc).__name__}: {exc}", "n/a"
    except BaseException as exc:  # noqa: BLE001 - the corpus classifies whatever comes out
        if isinstance(exc, (SystemExit, GeneratorExit)):
            raise
        message = f"{type(exc).__name__}: {exc}"
        expected = case.error if isinstance(case.error, type) else TestbedError
        if isinstance(exc, expected) and all(w.lower() in str(exc).lower() for w in case.words):
            kind = "clear"
        elif isinstance(exc, TestbedError):
            kind = "vague"
        else:
            kind = "raw"
    else:
        message, kind = "accepted", "silent"
    out = tmp / "out"
    partial = sorted(str(p.relative_to(tmp)) for p in out.rglob("*") if p.is_file()) if out.is_dir() else []
    return Outcome(kind, message.strip().splitlines()[-1] if message.strip() else "", partial)
