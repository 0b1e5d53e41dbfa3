"""`DatasetSpec`: a versioned, declarative description of a synthetic dataset (motions, subjects,
cameras, scenes, sensors, faults, splits, seed), read from YAML or JSON, in which settings are
distributions to draw from, not lists of sessions. `sim.datasets.sampling.session_spec(spec, split,
index)` turns it into one `SessionSpec` per session. The file format is in docs/DATASET.md
("Dataset specs").

A distribution (`Dist`) is written as
  a constant         60, "xsens", true
  a range            [lo, hi]: uniform between lo and hi (whole numbers lo..hi inclusive for counts)
  a choice           {"choice": [a, b, c], "weights": [3, 1, 1]} (weights optional: equal), or the
                     short form {a: 3, b: 1, c: 1} (a weight per value)

Every value is checked when the file is read; a bad file gets one ConfigError naming the file, the
key path (e.g. `cameras.distance_m`) and the problem. Motion files are listed, assigned to splits
(a stable hash of each file's path relative to its source folder) and their licences checked here:
a file under a non-commercial licence (CC BY-NC) in the training split is refused unless the source
or the spec says `allow_noncommercial_training: true`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import typing
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from sim.body.anatomy import IMU_NAMES
from sim.body.skeleton import BodyShape
from sim.capture.faults import KINDS as FAULT_KINDS
from sim.capture.spec import OCCLUDER_TYPES, _describe, _fail, from_jsonable, read_settings_file, to_jsonable
from sim.errors import ConfigError, TestbedError
from sim.sensors.detector import DETECTOR_PROFILES
from sim.sensors.imu_errors import PROFILES as IMU_PROFILES
from sim.world.scene import CAMERA_CLEARANCE_M

DATASET_SPEC_VERSION = 1
SPLITS = ("train", "val", "test")
MOTION_SUFFIXES = (".bvh", ".npz")
# A camera nearer than this to the point it aims at (the subject's path centre) would be inside the
# person: half a body width plus the clearance a camera keeps from any surface.
MIN_CAMERA_DISTANCE_M = 0.5 + CAMERA_CLEARANCE_M
FOV_LIMITS_DEG = (10.0, 150.0)  # sim.world.camera.PinholeCamera's horizontal field of view range
NONCOMMERCIAL_MARKS = ("noncommercial", "non-commercial", "by-nc")
LICENCE_FILES = ("LICENSE", "LICENCE", "LICENSE.txt", "LICENCE.txt", "LICENSE.md", "LICENCE.md")
# Fault-episode keys of the spec: the sim.capture.faults kinds, "darkness" for the "light" kind, and
# leaving the view (a matter of where the camera aims, see `LeaveViewSpec`).
FAULT_KEYS = {"camera_off": "camera_off", "frame_drops": "frame_drops", "detection_loss": "detection_loss",
              "darkness": "light", "occluder": "occluder", "imu_dropout": "imu_dropout",
              "bias_step": "bias_step", "magnetic": "magnetic"}
assert set(FAULT_KEYS.values()) == set(FAULT_KINDS)


# ---- distributions ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Dist:
    """A value drawn per session: `kind` "const" (values = (v,)), "range" (values = (lo, hi), uniform;
    whole numbers lo..hi inclusive when `integer`) or "choice" (values with `weights`)."""

    kind: str
    values: tuple
    weights: tuple = ()
    integer: bool = False

    @staticmethod
    def const(value, integer: bool = False) -> "Dist":
        return Dist("const", (value,), (), integer)

    @staticmethod
    def range(lo, hi, integer: bool = False) -> "Dist":
        return Dist("range", (lo, hi), (), integer)

    @staticmethod
    def choice(values, weights=None) -> "Dist":
        values = tuple(values)
        return Dist("choice", values, tuple(float(w) for w in (weights or [1.0] * len(values))))

    def draw(self, rng: np.random.Generator):
        if self.kind == "const":
            return self.values[0]
        if self.kind == "range":
            lo, hi = self.values
            if self.integer:
                return int(rng.integers(lo, hi + 1))
            return float(lo + (hi - lo) * rng.random())
        p = np.asarray(self.weights, float)
        return self.values[int(rng.choice(len(self.values), p=p / p.sum()))]

    def options(self) -> tuple:
        """Every value a constant or choice can take (ranges: their two ends)."""
        if self.kind == "choice":
            return tuple(v for v, w in zip(self.values, self.weights) if w > 0)
        return self.values

    @property
    def low(self):
        return min(self.options())

    @property
    def high(self):
        return max(self.options())

    def to_jsonable(self):
        if self.kind == "const":
            return self.values[0]
        if self.kind == "range":
            return list(self.values)
        return {"choice": list(self.values), "weights": list(self.weights)}


def _convert(value, kind: str, where: str, path: str):
    """One value of a distribution as `kind` ("number", "int", "str", "bool"), or a ConfigError."""
    if kind == "number":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _fail(where, path, f"expected a number, got {_describe(value)}")
        if not math.isfinite(value):
            raise _fail(where, path, f"{value!r} is not finite")
        return float(value)
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise _fail(where, path, f"expected a whole number, got {_describe(value)}")
        return int(value)
    if kind == "str":
        if not isinstance(value, str):
            raise _fail(where, path, f"expected a word, got {_describe(value)}")
        return value
    if not isinstance(value, bool):
        raise _fail(where, path, f"expected true or false, got {_describe(value)}")
    return value


def _key_value(key, kind: str, where: str, path: str):
    """A value written as a key of the short choice form ({30: 3, 60: 1}; JSON keys are strings)."""
    if kind in ("number", "int") and isinstance(key, str):
        try:
            number = float(key)
        except ValueError:
            raise _fail(where, path, f"choice value {_describe(key)} is not a number") from None
        key = int(number) if kind == "int" and number.is_integer() else number
    return _convert(key, kind, where, path)


def read_dist(value, where: str, path: str, kind: str = "number", lo: float | None = None,
              hi: float | None = None, lo_open: bool = False, hi_open: bool = False,
              options: tuple | None = None) -> Dist:
    """A distribution of `kind` values (grammar in the module docstring), every value it can take
    inside [lo, hi] (open ends if asked) or among `options`."""
    integer = kind == "int"
    if isinstance(value, list):
        if kind not in ("number", "int"):
            raise _fail(where, path, f"a range [lo, hi] needs numbers; for a choice of {kind} values write "
                                     "{\"choice\": [...]}")
        if len(value) == 0:
            raise _fail(where, path, "empty range []; write [lo, hi]")
        if len(value) != 2:
            raise _fail(where, path, f"a range is [lo, hi], got {len(value)} values")
        a, b = (_convert(v, kind, where, f"{path}[{i}]") for i, v in enumerate(value))
        if a > b:
            raise _fail(where, path, f"reversed range [{a:g}, {b:g}]: lo > hi")
        dist = Dist.range(a, b, integer)
    elif isinstance(value, dict):
        if "choice" in value:
            unknown = sorted(set(value) - {"choice", "weights"})
            if unknown:
                raise _fail(where, f"{path}.{unknown[0]}", "unknown key; a choice takes choice, weights")
            choices = value["choice"]
            if not isinstance(choices, list) or not choices:
                raise _fail(where, f"{path}.choice", "expected a non-empty list of values")
            values = [_convert(v, kind, where, f"{path}.choice[{i}]") for i, v in enumerate(choices)]
            weights = value.get("weights", [1.0] * len(values))
            if not isinstance(weights, list) or len(weights) != len(values):
                raise _fail(where, f"{path}.weights", f"expected a list of {len(values)} weights, one per choice")
            weights = [_convert(w, "number", where, f"{path}.weights[{i}]") for i, w in enumerate(weights)]
            wpath = f"{path}.weights"
        else:
            if not value:
                raise _fail(where, path, "empty choice {}; give at least one value and its weight")
            values = [_key_value(k, kind, where, f"{path}.{k}") for k in value]
            weights = [_convert(w, "number", where, f"{path}.{k}") for k, w in value.items()]
            wpath = path
        if any(w < 0 for w in weights):
            raise _fail(where, wpath, f"weights {weights} must be >= 0")
        if sum(weights) <= 0:
            raise _fail(where, wpath, f"weights {weights} sum to 0; give at least one a positive weight")
        dist = Dist.choice(values, weights)
    else:
        dist = Dist.const(_convert(value, kind, where, path), integer)
    if options is not None:
        for v in dist.options():
            if v not in options:
                raise _fail(where, path, f"{_describe(v)} is not one of {', '.join(map(str, options))}")
    if kind in ("number", "int"):
        low, high = dist.low, dist.high
        if lo is not None and (low < lo or (lo_open and low <= lo)):
            raise _fail(where, path, f"{low:g} is below the allowed {'(' if lo_open else '['}{lo:g}, "
                                     f"{'inf' if hi is None else format(hi, 'g')}"
                                     f"{')' if hi_open or hi is None else ']'}")
        if hi is not None and (high > hi or (hi_open and high >= hi)):
            raise _fail(where, path, f"{high:g} is above the allowed {'(' if lo_open else '['}"
                                     f"{'-inf' if lo is None else format(lo, 'g')}, {hi:g}{')' if hi_open else ']'}")
    return dist


def _d(kind: str = "number", **bounds) -> dict:
    """Field metadata: the field is a distribution of `kind` values within `bounds`."""
    return {"dist": dict(kind=kind, **bounds)}


def _n(lo: float | None = None, hi: float | None = None, lo_open: bool = False) -> dict:
    """Field metadata: the field is one number within [lo, hi]."""
    return {"bounds": (lo, hi, lo_open)}


PROBABILITY = _n(0.0, 1.0)
WEIGHT = _n(0.0)


# ---- sections -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class ProceduralSource:
    """Procedural motions: `clips_per_session` families drawn by weight and chained; a family is a
    library clip ("walk") or a fixed chain of clips joined by "+" ("sit_down+sit_still+stand_up")
    that starts and ends standing, so any families chain. The session length (motions.session_s)
    is shared among the clips that take a duration (all but sit_down, stand_up and the jumps, which
    keep their natural length), in proportions drawn per clip; the motion seed comes from the
    split's own set (disjoint across splits). `params`: per family, ranges of its clips' parameters
    (sim.motions.procedural.library.clip_params, e.g. {"walk": {"speed_mps": [0.9, 1.6]}}), drawn
    each time the family is used and written into the sequence text ("walk 4 s (speed_mps=1.2)");
    in a chain each parameter goes to the clips of the chain that take it."""

    families: Dist = field(default=Dist.const("walk"), metadata=_d("str"))
    clips_per_session: Dist = field(default=Dist.const(1, True), metadata=_d("int", lo=1, hi=20))
    weight: float = field(default=1.0, metadata=WEIGHT)
    params: dict = field(default_factory=dict)


@dataclass(frozen=True)
class FileSource:
    """Motion files: one .bvh/.npz file or a folder of them (searched recursively, read in place:
    paths are recorded, files never copied). `rig`: the BVH rig map (None: detected); `optional`:
    a missing folder contributes no clips instead of an error (e.g. ../shared/motions on a user's
    machine). `split`: every file goes to that split; None: each file to one split by a stable hash
    of its path relative to `files` (motions.split_fractions). `licence`: the files' licence if no
    LICENSE file says it; non-commercial files in the train split need `allow_noncommercial_training`."""

    files: str = ""
    rig: str | None = None
    lowpass_hz: float | None = field(default=None, metadata=_n(0.0))
    optional: bool = False
    split: str | None = None
    licence: str | None = None
    allow_noncommercial_training: bool = False
    weight: float = field(default=1.0, metadata=WEIGHT)
    # `files` made absolute (against DatasetSpec.base_dir, else the working directory) when the
    # spec is read; `files` itself stays as written, so to_dict and the hash do not depend on where
    # the spec lives.
    resolved: str = field(default="", metadata={"internal": True})


MotionSource = typing.Union[ProceduralSource, FileSource]


def _read_sources(value, where: str, path: str) -> tuple:
    if not isinstance(value, list) or not value:
        raise _fail(where, path, "expected a non-empty list of motion sources "
                                 "({procedural: {...}, weight: ...} or {files: ..., ...})")
    out = []
    for i, item in enumerate(value):
        p = f"{path}[{i}]"
        if not isinstance(item, dict):
            raise _fail(where, p, f"expected an object, got {_describe(item)}")
        if ("procedural" in item) == ("files" in item):
            raise _fail(where, p, "give exactly one of 'procedural' (an object) or 'files' (a file or folder)")
        if "procedural" in item:
            unknown = sorted(set(item) - {"procedural", "weight"})
            if unknown:
                raise _fail(where, f"{p}.{unknown[0]}", "unknown key; a procedural source takes procedural, weight")
            body = item["procedural"]
            if not isinstance(body, dict):
                raise _fail(where, f"{p}.procedural", f"expected an object, got {_describe(body)}")
            data = dict(body, **({"weight": item["weight"]} if "weight" in item else {}))
            if "weight" in body and "weight" in item:
                raise _fail(where, f"{p}.weight", "given twice (inside and beside 'procedural')")
            data, params_in = _split_family_params(data, where, f"{p}.procedural")
            source = read_section(ProceduralSource, data, where, f"{p}.procedural")
            for family in source.families.options():
                _check_family(family, where, f"{p}.procedural.families")
            params = _read_family_params(params_in, source.families, where, f"{p}.procedural")
            out.append(dataclasses.replace(source, params=params))
        else:
            source = read_section(FileSource, item, where, p)
            if not source.files:
                raise _fail(where, f"{p}.files", "empty path")
            if source.split is not None and source.split not in SPLITS:
                raise _fail(where, f"{p}.split", f"{_describe(source.split)} is not a split; use one of "
                                                 f"{', '.join(SPLITS)}")
            out.append(source)
    return tuple(out)


def _split_family_params(data: dict, where: str, path: str) -> tuple[dict, dict]:
    """The procedural object with its family parameters taken out: from the long form of
    `families` ({walk: {weight: 3, params: {speed_mps: [0.9, 1.6]}}, jog: 1}) and from `params`
    ({walk: {speed_mps: [0.9, 1.6]}}, the canonical form to_dict writes). Returns (data, params)."""
    data = dict(data)
    params_in = data.pop("params", {})
    if not isinstance(params_in, dict):
        raise _fail(where, f"{path}.params", f"expected an object of families, got {_describe(params_in)}")
    params_in = dict(params_in)
    families = data.get("families")
    if isinstance(families, dict) and "choice" not in families \
            and any(isinstance(v, dict) for v in families.values()):
        short = {}
        for family, value in families.items():
            fpath = f"{path}.families.{family}"
            if isinstance(value, dict):
                unknown = sorted(set(value) - {"weight", "params"})
                if unknown:
                    raise _fail(where, f"{fpath}.{unknown[0]}", "unknown key; a family takes weight, params")
                short[family] = value.get("weight", 1.0)
                if "params" in value:
                    if family in params_in:
                        raise _fail(where, f"{fpath}.params", f"given twice (here and in {path}.params)")
                    params_in[str(family)] = value["params"]
            else:
                short[family] = value
        data["families"] = short
    return data, params_in


def _read_family_params(value: dict, families: Dist, where: str, path: str) -> dict:
    """{family: {parameter: Dist}} checked against the families and their clips' parameters: a
    parameter no clip of the family takes is refused, naming those they take; the ends of each
    numeric range are tried on the clips so a value the clip refuses is reported now."""
    from sim.motions.procedural.library import clip_params, make_clip

    out = {}
    for family, params in value.items():
        fpath = f"{path}.params.{family}"
        if family not in families.options():
            raise _fail(where, fpath, f"'{family}' is not one of the families "
                                      f"({', '.join(map(str, families.options()))})")
        if not isinstance(params, dict):
            raise _fail(where, fpath, f"expected an object of parameters, got {_describe(params)}")
        clips = family_clips(family)
        accepted = {}
        for clip in clips:
            for name, default in clip_params(clip).items():
                accepted.setdefault(name, default)
        dists = {}
        for name, v in params.items():
            if name not in accepted:
                raise _fail(where, f"{fpath}.{name}", f"unknown parameter; family '{family}' takes "
                                                      f"{', '.join(sorted(accepted)) or 'none'}")
            kind = "str" if isinstance(accepted[name], str) else "number"
            dists[name] = read_dist(v, where, f"{fpath}.{name}", kind)
        numeric = [n for n, d in dists.items() if not isinstance(accepted[n], str)]
        words = [n for n in dists if n not in numeric]
        # the ends of every range at once, then each word of a choice, on each clip that takes them
        trials = [{n: getattr(dists[n], end) for n in numeric} for end in ("low", "high")]
        trials += [{n: w} for n in words for w in dists[n].options()]
        for trial in trials:
            for clip in clips:
                taken = clip_params(clip)
                values = {n: v for n, v in trial.items() if n in taken}
                if not values:
                    continue
                try:
                    make_clip(clip, duration_s=4.0, **values)
                except ConfigError as exc:
                    raise _fail(where, fpath, f"at {values}: {exc}") from None
        out[str(family)] = dists
    return out


def family_clips(family: str) -> list[str]:
    """The library clip names of a family ("sit_down+sit_still+stand_up" -> three names)."""
    from sim.motions.procedural.library import parse_sequence

    return [parse_sequence(part)[0][0] for part in family.split("+")]


def _check_family(family: str, where: str, path: str) -> None:
    from sim.motions.procedural.clips import CLIPS

    try:
        names = family_clips(family)
    except ConfigError as exc:
        raise _fail(where, path, f"family '{family}': {exc}") from None
    state = "standing"
    for name in names:
        if CLIPS[name].start != state:
            raise _fail(where, path, f"family '{family}': '{name}' starts {CLIPS[name].start} but the family is "
                                     f"{state} there (a family starts and ends standing, e.g. "
                                     "sit_down+sit_still+stand_up)")
        state = CLIPS[name].end
    if state != "standing":
        raise _fail(where, path, f"family '{family}' ends {state}; a family must end standing (add +stand_up)")


def _read_fractions(value, where: str, path: str) -> dict:
    fractions = from_jsonable(dict[str, float], value, where, path)
    for k, v in fractions.items():
        if k not in SPLITS:
            raise _fail(where, f"{path}.{k}", f"unknown split; splits are {', '.join(SPLITS)}")
        if v < 0:
            raise _fail(where, f"{path}.{k}", f"fraction {v:g} must be >= 0")
    if sum(fractions.values()) <= 0:
        raise _fail(where, path, "fractions sum to 0")
    return {k: fractions.get(k, 0.0) for k in SPLITS}


@dataclass(frozen=True)
class MotionsSpec:
    """Where motions come from (each session draws one source by weight), the session length and
    frame rate. File clips longer than the session are cut at a random start; shorter clips are used
    whole (not looped, which would put a jump in the motion)."""

    sources: tuple = field(default=(ProceduralSource(),), metadata={"read": _read_sources})
    session_s: Dist = field(default=Dist.range(8.0, 20.0), metadata=_d(lo=1.0, hi=600.0))
    fps: Dist = field(default=Dist.const(60.0), metadata=_d(lo=10.0, hi=1000.0))
    split_fractions: dict = field(default_factory=lambda: {"train": 0.8, "val": 0.1, "test": 0.1},
                                  metadata={"read": _read_fractions})


_BODY_FIELDS = tuple(f.name for f in dataclasses.fields(BodyShape))


@dataclass(frozen=True)
class SubjectsSpec:
    """Ranges of the sim.body.skeleton.BodyShape fields (each within the range BodyShape supports)."""

    height_m: Dist = field(default=Dist.const(1.70), metadata=_d())
    leg_ratio: Dist = field(default=Dist.const(1.0), metadata=_d())
    arm_ratio: Dist = field(default=Dist.const(1.0), metadata=_d())
    torso_ratio: Dist = field(default=Dist.const(1.0), metadata=_d())
    width_ratio: Dist = field(default=Dist.const(1.0), metadata=_d())
    mass_kg: Dist = field(default=Dist.const(73.0), metadata=_d())


@dataclass(frozen=True)
class DistortionSpec:
    """OpenCV lens coefficients, each drawn (keep them moderate: a lens that does not invert over the
    image is refused when the session is simulated)."""

    k1: Dist = field(default=Dist.const(0.0), metadata=_d(lo=-1.0, hi=1.0))
    k2: Dist = field(default=Dist.const(0.0), metadata=_d(lo=-1.0, hi=1.0))
    p1: Dist = field(default=Dist.const(0.0), metadata=_d(lo=-0.1, hi=0.1))
    p2: Dist = field(default=Dist.const(0.0), metadata=_d(lo=-0.1, hi=0.1))
    k3: Dist = field(default=Dist.const(0.0), metadata=_d(lo=-1.0, hi=1.0))


def _read_distortion(value, where: str, path: str):
    return None if value is None else read_section(DistortionSpec, value, where, path)


def _read_resolution(value, where: str, path: str) -> Dist:
    dist = read_dist(value, where, path, "str")
    for v in dist.options():
        parse_resolution(v, where, path)
    return dist


def parse_resolution(text: str, where: str = "resolution", path: str = "") -> tuple[int, int]:
    """"640x480" -> (640, 480)."""
    parts = text.lower().split("x")
    try:
        w, h = int(parts[0]), int(parts[1])
        if len(parts) != 2:
            raise ValueError
    except (ValueError, IndexError):
        raise _fail(where, path, f"resolution {_describe(text)}: write width x height, e.g. \"640x480\"") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise _fail(where, path, f"resolution {text} is outside 16..4096 pixels")
    return w, h


def _read_fov(value, where: str, path: str) -> Dist | None:
    if value is None:
        return None
    return read_dist(value, where, path, lo=FOV_LIMITS_DEG[0], hi=FOV_LIMITS_DEG[1])


def _read_focal(value, where: str, path: str) -> Dist | None:
    return None if value is None else read_dist(value, where, path, lo=1.0, hi=100000.0)


def widest_fov_deg(cams: "CamerasSpec", width: int) -> tuple[float, float]:
    """(narrowest, widest) horizontal field of view (deg) the camera draws give at `width` pixels."""
    if cams.focal_px is None:
        return cams.fov_deg.low, cams.fov_deg.high
    return tuple(math.degrees(2 * math.atan(width / (2 * f))) for f in (cams.focal_px.high, cams.focal_px.low))


@dataclass(frozen=True)
class CamerasSpec:
    """One static camera per session, placed around the subject as RobustCap's training does
    (FACTS.md section 1): it aims at `aim_height_m` above the point of the subject's path nearest the
    middle of its extent (so the subject passes through the middle of the view), from
    `distance_m` away, at `yaw_deg` around the subject (0: in front of the subject's first heading,
    counter-clockwise seen from above), `pitch_deg` above the horizontal (+: looking down) and
    turned by `roll_deg` about its axis. Pitches that would put the camera below `min_height_m` are
    left out of the draw; yaws that put it within `path_clearance_m` of the path are redrawn.
    Intrinsics: the horizontal field of view `fov_deg` (square pixels), or instead `focal_px` (fx
    in pixels) with fy = fx * `aspect_ratio`; the principal point is the image centre moved by
    `principal_offset_px` (drawn for x and y each)."""

    yaw_deg: Dist = field(default=Dist.range(-180.0, 180.0), metadata=_d(lo=-360.0, hi=360.0))
    pitch_deg: Dist = field(default=Dist.range(-30.0, 30.0), metadata=_d(lo=-90.0, hi=90.0, lo_open=True, hi_open=True))
    roll_deg: Dist = field(default=Dist.range(-5.0, 5.0), metadata=_d(lo=-180.0, hi=180.0))
    distance_m: Dist = field(default=Dist.range(3.0, 8.0), metadata=_d(lo=MIN_CAMERA_DISTANCE_M, hi=100.0))
    aim_height_m: Dist = field(default=Dist.const(0.9), metadata=_d(lo=0.0, hi=3.0))
    min_height_m: float = field(default=0.2, metadata=_n(0.0, 10.0))
    path_clearance_m: float = field(default=1.0, metadata=_n(0.0, 10.0))
    resolution: Dist = field(default=Dist.const("640x480"), metadata={"read": _read_resolution})
    fov_deg: Dist | None = field(default=Dist.range(55.0, 75.0), metadata={"read": _read_fov})
    focal_px: Dist | None = field(default=None, metadata={"read": _read_focal})
    aspect_ratio: Dist = field(default=Dist.const(1.0), metadata=_d(lo=0.5, hi=2.0))
    principal_offset_px: Dist = field(default=Dist.const(0.0), metadata=_d(lo=-1000.0, hi=1000.0))
    distortion: DistortionSpec | None = field(default=None, metadata={"read": _read_distortion})
    fps: Dist = field(default=Dist.const(30.0), metadata=_d(lo=1.0, hi=240.0))
    latency_s: Dist = field(default=Dist.const(0.0), metadata=_d(lo=0.0, hi=1.0))


def _read_types(value, where: str, path: str) -> Dist:
    return read_dist(value, where, path, "str", options=tuple(OCCLUDER_TYPES))


@dataclass(frozen=True)
class OccludersSpec:
    """`count` objects of `types`; with probability `between_probability` each stands on the line of
    sight from the camera to a random point of the subject's path (part way, `between_fraction` of
    the way from the camera, shifted across the line by `lateral_offset_m`, so that it hides all
    of the subject, part of it or nothing, as the subject moves), otherwise somewhere around the
    path; never within `clearance_m` of the path itself (the subject does not walk through it) nor
    around the camera (an occluder not placed so in 8 tries is left out). Moving panels slide
    across the line of sight once during the session."""

    count: Dist = field(default=Dist.const(0, True), metadata=_d("int", lo=0, hi=20))
    types: Dist = field(default=Dist.choice(tuple(OCCLUDER_TYPES)), metadata={"read": _read_types})
    between_probability: float = field(default=0.6, metadata=PROBABILITY)
    between_fraction: Dist = field(default=Dist.range(0.3, 0.8), metadata=_d(lo=0.05, hi=0.95))
    lateral_offset_m: Dist = field(default=Dist.range(-0.6, 0.6), metadata=_d(lo=-20.0, hi=20.0))
    width_m: Dist = field(default=Dist.range(0.3, 1.2), metadata=_d(lo=0.0, lo_open=True, hi=20.0))
    depth_m: Dist = field(default=Dist.range(0.2, 0.6), metadata=_d(lo=0.0, lo_open=True, hi=20.0))
    height_m: Dist = field(default=Dist.range(0.6, 2.0), metadata=_d(lo=0.0, lo_open=True, hi=10.0))
    pillar_radius_m: Dist = field(default=Dist.range(0.1, 0.35), metadata=_d(lo=0.0, lo_open=True, hi=5.0))
    clearance_m: float = field(default=0.4, metadata=_n(0.0, 10.0))


@dataclass(frozen=True)
class LightsSpec:
    """The scene's light, held at `level` (0..1 of full) for the session (darkness: see faults)."""

    level: Dist = field(default=Dist.const(1.0), metadata=_d(lo=0.0, hi=1.0))


@dataclass(frozen=True)
class MagneticZonesSpec:
    """`count` disturbance zones (sim.world.magnetic.MagneticZone), each centred within
    `offset_m` of a random point of the path, at a random direction."""

    count: Dist = field(default=Dist.const(0, True), metadata=_d("int", lo=0, hi=20))
    radius_m: Dist = field(default=Dist.range(0.5, 1.5), metadata=_d(lo=0.0, lo_open=True, hi=20.0))
    strength_ut: Dist = field(default=Dist.range(5.0, 20.0), metadata=_d(lo=0.0, hi=1000.0))
    offset_m: Dist = field(default=Dist.range(0.0, 1.5), metadata=_d(lo=0.0, hi=20.0))


@dataclass(frozen=True)
class ScenesSpec:
    occluders: OccludersSpec = field(default_factory=OccludersSpec)
    lights: LightsSpec = field(default_factory=LightsSpec)
    magnetic_zones: MagneticZonesSpec = field(default_factory=MagneticZonesSpec)


def _read_imu_profiles(value, where: str, path: str) -> Dist:
    return read_dist(value, where, path, "str", options=tuple(IMU_PROFILES.names()))


def _read_detector_profiles(value, where: str, path: str) -> Dist:
    return read_dist(value, where, path, "str", options=tuple(DETECTOR_PROFILES.names()))


@dataclass(frozen=True)
class ImuSpec:
    """A stock IMU profile (sim.sensors.imu_errors) with its white-noise densities scaled by
    `noise_scale` and its biases (turn-on, random walks) by `bias_scale` (`scaled_imu_profile`)."""

    profile: Dist = field(default=Dist.const("xsens"), metadata={"read": _read_imu_profiles})
    noise_scale: Dist = field(default=Dist.const(1.0), metadata=_d(lo=0.0, hi=100.0))
    bias_scale: Dist = field(default=Dist.const(1.0), metadata=_d(lo=0.0, hi=100.0))


@dataclass(frozen=True)
class DetectorSpec:
    """A stock detector profile (sim.sensors.detector) with its keypoint jitter scaled by `jitter_scale`."""

    profile: Dist = field(default=Dist.const("mediapipe"), metadata={"read": _read_detector_profiles})
    jitter_scale: Dist = field(default=Dist.const(1.0), metadata=_d(lo=0.0, hi=100.0))


@dataclass(frozen=True)
class SensorsSpec:
    imu: ImuSpec = field(default_factory=ImuSpec)
    imu_mode: Dist = field(default=Dist.const("filter"), metadata=_d("str", options=("filter", "parametric")))
    magnetometer_probability: float = field(default=1.0, metadata=PROBABILITY)
    detector: DetectorSpec = field(default_factory=DetectorSpec)
    visibility: Dist = field(default=Dist.const("ray"), metadata=_d("str", options=("ray", "render")))
    random_straps_probability: float = field(default=0.0, metadata=PROBABILITY)


# Parameters of each fault kind that a spec draws (panel and zone indices are drawn among the
# session's own moving panels and magnetic zones), with their kinds and bounds.
_EPISODE_PARAMS = {
    "frame_drops": {"probability": _d(lo=0.0, hi=1.0, hi_open=True)},
    "light": {"level": _d(lo=0.0, hi=1.0), "fade_s": _d(lo=0.0, lo_open=True, hi=60.0)},
    "occluder": {"slide_s": _d(lo=0.0, lo_open=True, hi=60.0)},
    "imu_dropout": {"sensor": _d("str", options=IMU_NAMES)},
    "bias_step": {"sensor": _d("str", options=IMU_NAMES), "gyro_dps": _d(lo=-100.0, hi=100.0)},
}
_EPISODE_DEFAULTS = {"frame_drops": {"probability": Dist.range(0.2, 0.6)},
                     "light": {"level": Dist.range(0.0, 0.03), "fade_s": Dist.range(0.2, 1.0)},
                     "imu_dropout": {"sensor": Dist.choice(IMU_NAMES)},
                     "bias_step": {"sensor": Dist.choice(IMU_NAMES), "gyro_dps": Dist.range(-1.0, 1.0)}}


@dataclass(frozen=True)
class EpisodeSpec:
    """Fault episodes of one kind: a Poisson number at `rate_per_min` over the session, each
    starting at a uniform time and lasting `duration_s`; `params` the kind's parameters, drawn
    (bias_step's gyro_dps: each axis drawn from the one distribution)."""

    rate_per_min: float = field(default=0.0, metadata=_n(0.0, 600.0))
    duration_s: Dist = field(default=Dist.range(0.5, 3.0), metadata=_d(lo=0.0, lo_open=True, hi=600.0))
    params: dict = field(default_factory=dict)


@dataclass(frozen=True)
class LeaveViewSpec:
    """Leaving the view, a fault episode made honestly with a static camera: the person walks out
    of the picture. Episodes per session: a Poisson number at `rate_per_min` over the session,
    plus one with `probability`; each lasts `duration_s` out of the picture. A procedural session
    gets, per episode, a walk out and back (`excursion`: walk, U-turn, walk back, inserted between
    its clips); then the camera's yaw and aim point (its distance, pitch, roll and intrinsics as
    drawn) are chosen among candidates so that the projected body leaves the image for about the
    drawn total (sim.datasets.sampling.leave_view_camera). File clips only leave the view as far
    as they travel."""

    rate_per_min: float = field(default=0.0, metadata=_n(0.0, 60.0))
    probability: float = field(default=0.0, metadata=PROBABILITY)
    duration_s: Dist = field(default=Dist.range(2.0, 6.0), metadata=_d(lo=0.0, lo_open=True, hi=60.0))
    excursion: bool = True


def _read_episode(kind: str):
    def read(value, where: str, path: str):
        if value is None:
            return None
        if not isinstance(value, dict):
            raise _fail(where, path, f"expected an object (rate_per_min, duration_s, params), got {_describe(value)}")
        params_in = value.get("params", {})
        episode = read_section(EpisodeSpec, {k: v for k, v in value.items() if k != "params"}, where, path)
        if not isinstance(params_in, dict):
            raise _fail(where, f"{path}.params", f"expected an object, got {_describe(params_in)}")
        allowed = _EPISODE_PARAMS.get(kind, {})
        params = dict(_EPISODE_DEFAULTS.get(kind, {}))
        for name, v in params_in.items():
            if name not in allowed:
                raise _fail(where, f"{path}.params.{name}", f"unknown parameter; this fault takes "
                                                            f"{', '.join(allowed) or 'none'}")
            params[name] = read_dist(v, where, f"{path}.params.{name}", **allowed[name]["dist"])
        return dataclasses.replace(episode, params=params)
    return read


def _read_leave(value, where: str, path: str):
    return None if value is None else read_section(LeaveViewSpec, value, where, path)


@dataclass(frozen=True)
class FaultsSpec:
    """Fault episodes by kind (sim.capture.faults kinds; `darkness` is its "light" kind: the lights
    fade to a level near 0 and back) and leaving the view. Absent: none of that kind."""

    camera_off: EpisodeSpec | None = field(default=None, metadata={"read": _read_episode("camera_off")})
    frame_drops: EpisodeSpec | None = field(default=None, metadata={"read": _read_episode("frame_drops")})
    detection_loss: EpisodeSpec | None = field(default=None, metadata={"read": _read_episode("detection_loss")})
    darkness: EpisodeSpec | None = field(default=None, metadata={"read": _read_episode("light")})
    occluder: EpisodeSpec | None = field(default=None, metadata={"read": _read_episode("occluder")})
    imu_dropout: EpisodeSpec | None = field(default=None, metadata={"read": _read_episode("imu_dropout")})
    bias_step: EpisodeSpec | None = field(default=None, metadata={"read": _read_episode("bias_step")})
    magnetic: EpisodeSpec | None = field(default=None, metadata={"read": _read_episode("magnetic")})
    leave_view: LeaveViewSpec | None = field(default=None, metadata={"read": _read_leave})


def _read_splits(value, where: str, path: str) -> dict:
    counts = from_jsonable(dict[str, int], value, where, path)
    for k, v in counts.items():
        if k not in SPLITS:
            raise _fail(where, f"{path}.{k}", f"unknown split; splits are {', '.join(SPLITS)}")
        if v < 0:
            raise _fail(where, f"{path}.{k}", f"{v} sessions: must be >= 0")
    return {k: counts.get(k, 0) for k in SPLITS}


@dataclass(frozen=True)
class DatasetSpec:
    """A whole dataset: sessions per split, drawn from the sections' distributions, grouped
    `sessions_per_shard` to a shard. `seed` is the root of every draw (sim.datasets.sampling)."""

    name: str = "dataset"
    seed: int = field(default=0, metadata=_n(0))
    sessions_per_shard: int = field(default=8, metadata=_n(1))
    splits: dict = field(default_factory=lambda: {"train": 0, "val": 0, "test": 0}, metadata={"read": _read_splits})
    motions: MotionsSpec = field(default_factory=MotionsSpec)
    subjects: SubjectsSpec = field(default_factory=SubjectsSpec)
    cameras: CamerasSpec = field(default_factory=CamerasSpec)
    scenes: ScenesSpec = field(default_factory=ScenesSpec)
    sensors: SensorsSpec = field(default_factory=SensorsSpec)
    faults: FaultsSpec = field(default_factory=FaultsSpec)
    allow_noncommercial_training: bool = False
    version: int = DATASET_SPEC_VERSION
    # The folder relative motion paths are read from (load_dataset_spec: the spec file's folder;
    # None: the working directory). In to_dict, left out of spec_hash.
    base_dir: str | None = None

    def sessions(self, split: str) -> int:
        """Sessions in `split` (0 for a split the spec leaves out)."""
        if split not in SPLITS:
            raise ConfigError(f"dataset '{self.name}': unknown split '{split}'; splits are {', '.join(SPLITS)}")
        return int(self.splits.get(split, 0))

    def to_dict(self) -> dict:
        """The canonical JSON-able form (every setting written out): from_dict(to_dict()) == self."""
        return _jsonable(self)

    @classmethod
    def from_dict(cls, d: dict, source: str = "<dict>") -> "DatasetSpec":
        """Read and check a spec; errors name `source`, the key path and the problem. Relative file
        paths are read against `base_dir` (the working directory when it is None; load_dataset_spec
        sets it to the spec's folder) and kept as written in to_dict."""
        if isinstance(d, dict) and "version" not in d:
            raise _fail(source, "version", f"missing; give version: {DATASET_SPEC_VERSION}")
        if isinstance(d, dict) and d.get("version") != DATASET_SPEC_VERSION:
            raise _fail(source, "version", f"{_describe(d.get('version'))}: this testbed reads dataset specs "
                                           f"of version {DATASET_SPEC_VERSION}")
        cams = d.get("cameras") if isinstance(d, dict) else None
        if isinstance(cams, dict) and cams.get("focal_px") is not None and "fov_deg" not in cams:
            d = {**d, "cameras": {**cams, "fov_deg": None}}  # focal lengths instead of the default field of view
        spec = read_section(cls, d, source, "")
        base = Path(spec.base_dir) if spec.base_dir is not None else Path.cwd()
        sources = tuple(dataclasses.replace(s, resolved=str((base / s.files).resolve()))
                        if isinstance(s, FileSource) else s for s in spec.motions.sources)
        spec = dataclasses.replace(spec, motions=dataclasses.replace(spec.motions, sources=sources))
        _listing.cache_clear()  # a spec read now sees the motion folders as they are now
        _licence_text.cache_clear()
        _split_clips.cache_clear()
        _check_spec(spec, source)
        return spec


# ---- reading ------------------------------------------------------------------------------------

def read_section(cls: type, value, where: str, path: str):
    """A section dataclass from its JSON object: unknown keys refused, distributions read by
    `read_dist`, plain values by sim.capture.spec.from_jsonable, nested sections recursively."""
    if not isinstance(value, dict):
        raise _fail(where, path, f"expected an object ({cls.__name__}), got {_describe(value)}")
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if not f.metadata.get("internal")]
    prefix = f"{path}." if path else ""
    for key in value:
        if key not in names:
            raise _fail(where, f"{prefix}{key}", f"unknown key; {_section_name(cls, path)} takes {', '.join(names)}")
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in value:
            continue
        p, v = f"{prefix}{f.name}", value[f.name]
        if "dist" in f.metadata:
            kwargs[f.name] = read_dist(v, where, p, **f.metadata["dist"])
        elif "read" in f.metadata:
            kwargs[f.name] = f.metadata["read"](v, where, p)
        elif dataclasses.is_dataclass(hints[f.name]):
            kwargs[f.name] = read_section(hints[f.name], v, where, p)
        else:
            kwargs[f.name] = from_jsonable(hints[f.name], v, where, p)
            if "bounds" in f.metadata and kwargs[f.name] is not None:
                lo, hi, lo_open = f.metadata["bounds"]
                x = kwargs[f.name]
                if (lo is not None and (x < lo or (lo_open and x <= lo))) or (hi is not None and x > hi):
                    raise _fail(where, p, f"{x:g} is outside {'(' if lo_open else '['}"
                                          f"{'-inf' if lo is None else format(lo, 'g')}, "
                                          f"{'inf' if hi is None else format(hi, 'g')}]")
    try:
        return cls(**kwargs)
    except TestbedError as exc:
        raise _fail(where, path, str(exc)) from None


def _section_name(cls: type, path: str) -> str:
    return path.split(".")[-1] if path else "a dataset spec"


def _jsonable(obj):
    if isinstance(obj, Dist):
        return obj.to_jsonable()
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {}
        if isinstance(obj, ProceduralSource):
            body = {"families": _jsonable(obj.families), "clips_per_session": _jsonable(obj.clips_per_session)}
            if obj.params:  # written only when given, so specs without them keep their hash
                body["params"] = {f: {n: d.to_jsonable() for n, d in ps.items()} for f, ps in obj.params.items()}
            return {"procedural": body, "weight": obj.weight}
        for f in dataclasses.fields(obj):
            if not f.metadata.get("internal"):
                out[f.name] = _jsonable(getattr(obj, f.name))
        return out
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (tuple, list)):
        return [_jsonable(v) for v in obj]
    return to_jsonable(obj)


# ---- checks that need more than one value -------------------------------------------------------

def _check_spec(spec: DatasetSpec, where: str) -> None:
    cams = spec.cameras
    if (cams.fov_deg is None) == (cams.focal_px is None):
        raise _fail(where, "cameras.focal_px", "give one of cameras.fov_deg (field of view) or cameras.focal_px "
                                               "(focal length in pixels), not both" if cams.fov_deg is not None
                    else "give cameras.fov_deg or cameras.focal_px")
    for resolution in cams.resolution.options():
        width, height = parse_resolution(resolution)
        narrow, wide = widest_fov_deg(cams, width)
        if cams.focal_px is not None and not (FOV_LIMITS_DEG[0] <= narrow and wide <= FOV_LIMITS_DEG[1]):
            raise _fail(where, "cameras.focal_px", f"at {resolution} focal lengths {cams.focal_px.low:g}.."
                                                   f"{cams.focal_px.high:g} px give a field of view of "
                                                   f"{narrow:.1f}..{wide:.1f} deg, outside the allowed "
                                                   f"[{FOV_LIMITS_DEG[0]:g}, {FOV_LIMITS_DEG[1]:g}]")
        for fx in ((cams.focal_px.low, cams.focal_px.high) if cams.focal_px is not None
                   else (width / (2 * math.tan(math.radians(wide) / 2)),)):
            fy_low = fx * cams.aspect_ratio.low
            fov_y = math.degrees(2 * math.atan(height / (2 * fy_low)))
            if fov_y >= 170.0:
                raise _fail(where, "cameras.aspect_ratio", f"at {resolution}, fx {fx:.0f} px, aspect "
                                                           f"{cams.aspect_ratio.low:g}: vertical field of view "
                                                           f"{fov_y:.0f} deg")
        limit = min(width, height) / 4
        worst = max(abs(cams.principal_offset_px.low), abs(cams.principal_offset_px.high))
        if worst > limit:
            raise _fail(where, "cameras.principal_offset_px", f"an offset of {worst:g} px moves the principal point "
                                                              f"more than a quarter of the {resolution} image "
                                                              f"({limit:g} px)")
    # The highest camera any draw can give: below the floor clearance for every draw is impossible.
    pitch_hi = math.radians(cams.pitch_deg.high)
    d_for_high = cams.distance_m.high if pitch_hi >= 0 else cams.distance_m.low
    highest = cams.aim_height_m.high + d_for_high * math.sin(pitch_hi)
    if highest < cams.min_height_m:
        raise _fail(where, "cameras.pitch_deg", f"every draw puts the camera below "
                                                f"min_height_m={cams.min_height_m:g} m "
                                                f"(highest {highest:.2f} m: aim {cams.aim_height_m.high:g} m, pitch "
                                                f"{cams.pitch_deg.high:g} deg, distance {d_for_high:g} m)")
    for name in _BODY_FIELDS:
        dist = getattr(spec.subjects, name)
        for v in (dist.low, dist.high):
            try:
                BodyShape(**{name: v})
            except ConfigError as exc:
                raise _fail(where, f"subjects.{name}", str(exc)) from None
    if cams.distortion is not None:  # the strongest lens at the widest view must still invert over the image
        from itertools import product

        from sim.world.camera import PinholeCamera

        coeffs = [getattr(cams.distortion, k) for k in ("k1", "k2", "p1", "p2", "k3")]
        tangential_k3 = tuple(max((d.low, d.high), key=abs) for d in coeffs[2:])
        for resolution in cams.resolution.options():
            width, height = parse_resolution(resolution)
            # invertibility depends on the field of view and the aspect only: check a small image
            shrink = min(1.0, 160.0 / max(width, height))
            width, height = max(16, round(width * shrink)), max(16, round(height * shrink))
            wide = widest_fov_deg(cams, parse_resolution(resolution)[0])[1]
            for k1, k2 in product(*[(d.low, d.high) for d in coeffs[:2]]):
                lens = (k1, k2) + tangential_k3
                try:
                    camera = PinholeCamera(width=width, height=height, fov_deg=wide, distortion=lens)
                    _ = camera.render_size  # builds (and checks) the lens map
                except ConfigError as exc:
                    raise _fail(where, "cameras.distortion", f"at {resolution}, fov {wide:.1f} deg, "
                                                             f"coefficients {lens}: {exc}") from None
    imu = spec.sensors.imu
    for name in imu.profile.options():  # the scaled profile must still be a valid one (Allan figures)
        for ns in {imu.noise_scale.low, imu.noise_scale.high}:
            for bs in {imu.bias_scale.low, imu.bias_scale.high}:
                try:
                    scaled_imu_profile(name, ns, bs)
                except ConfigError as exc:
                    raise _fail(where, "sensors.imu", f"profile {name} scaled by noise {ns:g}, bias {bs:g}: "
                                                      f"{exc}") from None
    for i, source in enumerate(spec.motions.sources):
        if isinstance(source, FileSource):
            _check_files(spec, source, where, f"motions.sources[{i}]")
    for split in SPLITS:
        if spec.sessions(split) > 0 and not any(_source_clips(s, split, spec) for s in spec.motions.sources):
            raise _fail(where, "motions.sources", f"no motion source has clips for the {split} split "
                                                  f"({spec.sessions(split)} sessions asked)")


NOISE_FIELDS = ("gyro_noise_dps_rthz", "accel_noise_mps2_rthz", "mag_noise_ut_rthz")
BIAS_FIELDS = ("gyro_bias_dps", "gyro_bias_walk_dps_rts", "accel_bias_mps2", "accel_bias_walk_mps2_rts")


def scaled_imu_profile(name: str, noise_scale: float, bias_scale: float):
    """Stock IMU profile `name` with its noise densities scaled by `noise_scale`, its turn-on biases
    and random walks by `bias_scale`, and its gyro bias instability by the geometric mean of the two:
    the least Allan deviation that white noise N and rate random walk K give grows as sqrt(N K), so
    the profile's figures stay reachable together (sim.sensors.imu_errors.flicker_sigma_dps)."""
    base = IMU_PROFILES.resolve(name)
    changes = {f: getattr(base, f) * noise_scale for f in NOISE_FIELDS}
    changes.update({f: getattr(base, f) * bias_scale for f in BIAS_FIELDS})
    changes["gyro_bias_instability_dph"] = base.gyro_bias_instability_dph * math.sqrt(noise_scale * bias_scale)
    return base.with_(**changes)


# ---- motion files: listing, splits, licences ----------------------------------------------------

def _root(source: FileSource) -> Path:
    return Path(source.resolved or source.files)


@lru_cache(maxsize=64)
def _listing(root: str) -> tuple[str, ...]:
    """Motion files under `root` (a file: itself), as paths relative to the root folder, sorted.
    Cached (sampling asks per session; a large AMASS folder takes a while to walk), cleared when a
    spec is read."""
    path = Path(root)
    if path.is_file():
        return (path.name,)
    return tuple(sorted(p.relative_to(path).as_posix() for p in path.rglob("*")
                        if p.is_file() and p.suffix.lower() in MOTION_SUFFIXES))


def source_folder(source: FileSource) -> Path:
    """The folder clip paths are relative to (a single file's own folder)."""
    root = _root(source)
    return root.parent if root.is_file() else root


def source_label(source: FileSource) -> str:
    """The source's folder as the spec writes it (relative to the spec's folder unless written
    absolute), normalised: the prefix of its clip ids, the same wherever the spec is copied and
    different for two folders that share a name."""
    import posixpath

    written = Path(source.files).as_posix()
    if _root(source).is_file():
        written = posixpath.dirname(written) or "."
    return posixpath.normpath(written)


def split_of(relative_path: str, fractions: dict) -> str:
    """The split a file belongs to: a stable hash of its relative path (sha256, the same in every
    process and on every machine) placed on the cumulative split fractions."""
    u = int.from_bytes(hashlib.sha256(relative_path.encode("utf-8")).digest()[:8], "big") / 2.0 ** 64
    total = sum(fractions[s] for s in SPLITS)
    edge = 0.0
    for split in SPLITS:
        edge += fractions[split] / total
        if u < edge:
            return split
    return [s for s in SPLITS if fractions[s] > 0][-1]


def _source_clips(source, split: str, spec: DatasetSpec) -> tuple[str, ...]:
    """The clips of `source` in `split` (procedural sources: a marker that they have clips)."""
    if source.weight <= 0:
        return ()
    if isinstance(source, ProceduralSource):
        return ("procedural",)
    return source_clips(source, split, spec.motions.split_fractions)


def source_clips(source: FileSource, split: str, fractions: dict) -> tuple[str, ...]:
    """Relative paths of the files of `source` that belong to `split` (none when an optional
    source's folder is absent)."""
    return _split_clips(source, split, tuple(fractions.get(s, 0.0) for s in SPLITS))


@lru_cache(maxsize=256)
def _split_clips(source: FileSource, split: str, fractions: tuple[float, ...]) -> tuple[str, ...]:
    root = _root(source)
    if not root.exists():
        return ()
    files = _listing(str(root))
    if source.split is not None:
        return files if source.split == split else ()
    shares = dict(zip(SPLITS, fractions))
    return tuple(f for f in files if split_of(f, shares) == split)


@lru_cache(maxsize=256)
def _licence_text(folder: str) -> tuple[str, str] | None:
    """(licence file, its text) of the nearest LICENSE/LICENCE file at `folder` or above it."""
    path = Path(folder)
    for candidate in (path, *path.parents):
        for name in LICENCE_FILES:
            f = candidate / name
            if f.is_file():
                try:
                    return str(f), f.read_text(encoding="utf-8", errors="replace")[:20000]
                except OSError:
                    continue
    return None


def is_noncommercial(text: str) -> bool:
    low = text.lower().replace(" ", "")
    return any(mark.replace(" ", "") in low for mark in NONCOMMERCIAL_MARKS)


def clip_licence(source: FileSource, relative_path: str) -> tuple[str, bool]:
    """(where the licence was found, whether it is non-commercial) of one clip: the source's own
    `licence` if given, else the nearest LICENSE/LICENCE file in the clip's folder or above."""
    if source.licence is not None:
        return "licence: " + source.licence, is_noncommercial(source.licence)
    found = _licence_text(str((source_folder(source) / relative_path).parent.resolve()))
    if found is None:
        return "no licence file", False
    return found[0], is_noncommercial(found[1])


def _check_files(spec: DatasetSpec, source: FileSource, where: str, path: str) -> None:
    root = _root(source)
    if not root.exists():
        if source.optional:
            return
        raise _fail(where, f"{path}.files", f"'{root}' does not exist (add optional: true to skip it when absent)")
    if root.is_file() and root.suffix.lower() not in MOTION_SUFFIXES:
        raise _fail(where, f"{path}.files", f"'{root}' is not a motion file (.bvh or .npz)")
    files = _listing(str(root))
    if not files:
        raise _fail(where, f"{path}.files", f"folder '{root}' holds no motion clips (.bvh or .npz)")
    folder = source_folder(source)
    if not any(_looks_readable(folder / rel) for rel in files):
        raise _fail(where, f"{path}.files", f"'{root}' holds no readable motion clip ({len(files)} .bvh/.npz "
                                            f"files, none a readable BVH text or npz archive)")
    if source.allow_noncommercial_training or spec.allow_noncommercial_training:
        return
    for rel in source_clips(source, "train", spec.motions.split_fractions):
        origin, noncommercial = clip_licence(source, rel)
        if noncommercial:
            raise _fail(where, path, f"'{rel}' is under a non-commercial licence ({origin}) and would be in the "
                                     f"train split; use it for val/test only (split: test) or say "
                                     f"allow_noncommercial_training: true explicitly")


def _looks_readable(path: Path) -> bool:
    """Whether a motion file opens and starts as its format does (BVH: "HIERARCHY"; npz: a zip)."""
    try:
        with open(path, "rb") as f:
            head = f.read(64)
    except OSError:
        return False
    if path.suffix.lower() == ".npz":
        return head.startswith(b"PK")
    return head.lstrip(b"\xef\xbb\xbf \t\r\n").upper().startswith(b"HIERARCHY")


def load_dataset_spec(path: str | Path) -> DatasetSpec:
    """A DatasetSpec from a .json, .yaml or .yml file; relative motion paths are resolved against
    the spec file's folder. Errors name the file, the key path and the problem."""
    path = Path(path)
    where = f"dataset spec '{path}'"
    data = read_settings_file(path, where)
    data = {**data, "base_dir": str(path.parent.resolve())}
    return DatasetSpec.from_dict(data, where)


def spec_hash(spec: DatasetSpec) -> str:
    """sha256 hex of the canonical JSON form (sorted keys, no whitespace), without `base_dir`:
    the same spec copied to another folder (its motion paths relative to it) hashes the same."""
    data = spec.to_dict()
    data.pop("base_dir", None)
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
