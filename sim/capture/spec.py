"""`SessionSpec`: a serialisable, versioned description of a whole simulated session (motion, body,
scene, sensor profiles with every parameter, faults, seed), so that a recording says how to make
it again: `simulate(SessionSpec.from_dict(recording.meta["spec"]))` rebuilds the same bytes.

    spec = load_spec("examples/specs/occlusion_walk.json")   # or .yaml
    recording = sim.capture.session.simulate(spec)

One generic serialiser covers every part: a dataclass becomes a JSON object of its fields, tuples
become lists, and on the way back each value is checked against the field's type hint, so a bad
file gets one ConfigError naming the file, the key path (e.g. `scene.occluders[1].size_m`) and the
problem. Occluders carry a `"type"` tag (box, wall, pillar, moving_panel). The components'
own checks (`__post_init__`, `Fault.validate`) run as the objects are built.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sim.body.anatomy import StrapPlacement
from sim.atomic import write_text_atomic
from sim.world.camera import PinholeCamera
from sim.sensors.detector import DetectorProfile, detector_profile
from sim.errors import ConfigError, TestbedError
from sim.capture.faults import Fault
from sim.sensors.imu_errors import ImuProfile, profile
from sim.world.magnetic import MagneticZone
from sim.motions.motion import Motion
from sim.world.scene import Box, Light, MovingPanel, Pillar, Scene, Wall
from sim.body.skeleton import BodyShape

SPEC_VERSION = 1

OCCLUDER_TYPES: dict[str, type] = {"box": Box, "wall": Wall, "pillar": Pillar, "moving_panel": MovingPanel}
_TAG_OF = {cls: tag for tag, cls in OCCLUDER_TYPES.items()}


class _Occluder:
    """Type marker: one of OCCLUDER_TYPES, chosen by the object's "type" key."""


# Fields whose annotation is too loose for the serialiser (a bare `tuple`).
_FIELD_TYPES: dict[tuple[type, str], object] = {(Scene, "occluders"): tuple[_Occluder, ...]}


@dataclass(frozen=True)
class MotionSpec:
    """The motion of a session: a procedural composition (`"walk 4 s, sit down"`, drawn from `seed`
    at `fps`) or a motion file (.bvh/.npz, with its `rig` map and low-pass `lowpass_hz`: None for the
    loader's default, 0 for off; resampled to `fps`), then cut to [start_s, end_s] (end None: to the
    end of the motion). A relative `file` is relative to the working directory (in a spec file
    read by `load_spec`: to that file's folder)."""

    procedural: str | None = None
    file: str | None = None
    seed: int = 0
    fps: float = 60.0
    rig: str | None = None
    lowpass_hz: float | None = None
    start_s: float = 0.0
    end_s: float | None = None

    def __post_init__(self) -> None:
        if (self.procedural is None) == (self.file is None):
            raise ConfigError("motion: give exactly one of 'procedural' (e.g. \"walk 4 s, sit down\") or 'file'")
        if self.procedural is not None and (self.rig is not None or self.lowpass_hz is not None):
            raise ConfigError("motion: 'rig' and 'lowpass_hz' apply to motion files only")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ConfigError(f"motion: seed={self.seed!r} must be a whole number >= 0")
        for name in ("fps", "start_s", "end_s", "lowpass_hz"):
            value = getattr(self, name)
            if value is not None and not np.isfinite(value):
                raise ConfigError(f"motion: {name}={value!r} must be finite")
        if not 10.0 <= self.fps <= 1000.0:
            raise ConfigError(f"motion: fps={self.fps!r} must be in [10, 1000] Hz")
        if self.start_s < 0 or (self.end_s is not None and self.end_s <= self.start_s):
            raise ConfigError(f"motion: start_s={self.start_s}, end_s={self.end_s}: need 0 <= start_s < end_s")
        if self.procedural is not None:  # a misspelt clip or duration is reported now, not at build time
            from sim.motions.procedural.library import parse_sequence

            try:
                parse_sequence(self.procedural)
            except ConfigError as exc:
                raise ConfigError(f"motion: procedural: {exc}") from None

    def build(self, shape: BodyShape) -> Motion:
        """The Motion this describes, on a subject of `shape`."""
        from sim.motions.naming import motion_from_spec

        if self.procedural is not None:
            motion = motion_from_spec(self.procedural, seed=self.seed, fps=self.fps, shape=shape)
        else:
            motion = motion_from_spec(self.file, shape=shape, rig=self.rig, lowpass_hz=self.lowpass_hz)
            if abs(motion.fps - self.fps) > 1e-9:
                motion = motion.resample(self.fps)
        if self.start_s > 0 or self.end_s is not None:
            motion = motion.trim(self.start_s, self.end_s)
        return motion


@dataclass(frozen=True)
class SessionSpec:
    """Everything a session is made from. `imu` and `detector` may be given by profile name; they
    are kept (and serialised) as full profiles, every parameter written out. `scene` None: the
    motion's default side-on scene (the recording stores the scene actually used). `straps`: None
    (nominal sites), "random" (drawn from the seed), one StrapPlacement per IMU (IMU_NAMES order) or
    a dict of them by IMU name.
    `seed` is the session seed every sensor-side random draw derives from (sim.capture.seeds)."""

    motion: MotionSpec
    body: BodyShape = field(default_factory=BodyShape)
    scene: Scene | None = None
    imu: ImuProfile | str = "xsens"
    imu_mode: str = "filter"
    use_magnetometer: bool = True
    detector: DetectorProfile | str = "mediapipe"
    visibility: str = "ray"
    faults: tuple[Fault, ...] = ()
    straps: tuple[StrapPlacement, ...] | dict[str, StrapPlacement] | str | None = None
    seed: int = 0
    version: int = SPEC_VERSION

    def __post_init__(self) -> None:
        if self.version != SPEC_VERSION:
            raise ConfigError(f"version={self.version!r}: this testbed reads session specs of version {SPEC_VERSION}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ConfigError(f"seed={self.seed!r}: give a whole number >= 0")
        for name, resolve in (("imu", profile), ("detector", detector_profile)):
            try:
                object.__setattr__(self, name, resolve(getattr(self, name)))
            except ConfigError as exc:
                raise ConfigError(f"{name}: {exc}") from None
        object.__setattr__(self, "faults", tuple(self.faults))
        if isinstance(self.straps, list):
            object.__setattr__(self, "straps", tuple(self.straps))
        if isinstance(self.straps, str) and self.straps != "random":
            raise ConfigError(f"straps='{self.straps}': use 'random', null or one placement per IMU")
        n_panels = sum(isinstance(o, MovingPanel) for o in self.scene.occluders) if self.scene else 0
        n_zones = len(self.scene.magnetic_zones) if self.scene else 0
        for k, fault in enumerate(self.faults):
            try:
                fault.validate(n_panels=n_panels, n_zones=n_zones)
            except ConfigError as exc:
                raise ConfigError(f"faults[{k}]: {exc}") from None

    def to_dict(self) -> dict:
        """Plain JSON-ready data (every parameter written out)."""
        return to_jsonable(self)

    @staticmethod
    def from_dict(data: dict, where: str = "session spec") -> "SessionSpec":
        """Build from `to_dict` output (or a hand-written file's contents); `where` names the
        source in errors."""
        if isinstance(data, dict) and "version" not in data:
            raise ConfigError(f"{where}: version: missing; give \"version\": {SPEC_VERSION}")
        return from_jsonable(SessionSpec, data, where, "")

    def with_seed(self, seed: int) -> "SessionSpec":
        return dataclasses.replace(self, seed=seed)


def read_settings_file(path: Path, where: str) -> dict:
    """The top-level object of a .json, .yaml or .yml settings file (session and dataset specs);
    one ConfigError starting with `where` for a missing, unreadable or malformed file."""
    if path.suffix.lower() not in (".json", ".yaml", ".yml"):
        raise ConfigError(f"{where}: unknown file type '{path.suffix}' (use .json, .yaml or .yml)")
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{where}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{where}: cannot be read ({exc})") from None
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{where}: not valid JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}") from None
    else:
        import yaml  # PyYAML (a declared dependency)

        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ConfigError(f"{where}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: the top level must be an object of settings, not {type(data).__name__}")
    return data


def load_spec(path: str | Path) -> SessionSpec:
    """A SessionSpec from a .json, .yaml or .yml file; errors name the file, the key and the problem."""
    path = Path(path)
    where = f"spec file '{path}'"
    data = read_settings_file(path, where)
    motion = data.get("motion")
    if isinstance(motion, dict) and isinstance(motion.get("file"), str) and not Path(motion["file"]).is_absolute():
        # a motion file named in a spec file is found next to it, wherever the spec is run from
        data = {**data, "motion": {**motion, "file": str((path.parent / motion["file"]).resolve())}}
    return SessionSpec.from_dict(data, where)


def save_spec(spec: SessionSpec, path: str | Path) -> Path:
    """Write `spec` as indented JSON, atomically (a crash never leaves half a spec)."""
    return write_text_atomic(path, json.dumps(spec.to_dict(), indent=2) + "\n")


# ---- the generic serialiser ---------------------------------------------------------------------

def to_jsonable(obj):
    """Dataclasses -> dicts of their fields (occluders tagged with "type"), tuples -> lists, numpy
    scalars and arrays -> Python numbers and lists."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {"type": _TAG_OF[type(obj)]} if type(obj) in _TAG_OF else {}
        out.update({f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)})
        return out
    if isinstance(obj, (tuple, list)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if obj is None or isinstance(obj, (bool, int, float, str)):
        return obj
    raise ConfigError(f"cannot serialise {obj!r} ({type(obj).__name__}) in a session spec")


def _fail(where: str, path: str, problem: str) -> ConfigError:
    return ConfigError(f"{where}: {path}: {problem}" if path else f"{where}: {problem}")


def _describe(value) -> str:
    text = json.dumps(value) if isinstance(value, (str, int, float, bool, type(None))) else type(value).__name__
    return text if len(text) <= 60 else text[:57] + "..."


_KIND_NAMES = {float: "a number", int: "a whole number", str: "a string", bool: "true or false",
               type(None): "null"}


def _type_name(tp) -> str:
    if tp in _KIND_NAMES:
        return _KIND_NAMES[tp]
    origin = typing.get_origin(tp)
    if origin is tuple or tp is tuple:
        return "a list"
    if origin is dict or tp is dict:
        return "an object"
    if tp is _Occluder:
        return f"an occluder object ({', '.join(OCCLUDER_TYPES)})"
    if dataclasses.is_dataclass(tp):
        return f"an object ({tp.__name__})"
    return str(tp)


def _matches(tp, value) -> bool:
    """Whether a JSON value is of the kind `tp` reads (used to pick a member of a union)."""
    if tp is type(None):
        return value is None
    if tp is bool:
        return isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if tp is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if tp is str:
        return isinstance(value, str)
    if typing.get_origin(tp) is tuple or tp is tuple:
        return isinstance(value, (list, tuple))
    return isinstance(value, dict)  # dataclasses, dicts, occluders


def from_jsonable(tp, value, where: str, path: str):
    """`value` (parsed JSON) as an instance of type hint `tp`, or a ConfigError naming `where`,
    the key `path` and the problem."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(tp)
        for option in options:
            if _matches(option, value):
                return from_jsonable(option, value, where, path)
        raise _fail(where, path, f"expected {' or '.join(_type_name(o) for o in options)}, got {_describe(value)}")
    if tp is typing.Any:
        return value
    if not _matches(tp, value):
        raise _fail(where, path, f"expected {_type_name(tp)}, got {_describe(value)}")
    if tp is float:
        if not np.isfinite(value):
            raise _fail(where, path, f"{value!r} is not finite")
        return float(value)
    if tp in (int, str, bool, type(None)):
        return value
    if origin is tuple or tp is tuple:
        args = typing.get_args(tp)
        if not args:
            return tuple(value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(from_jsonable(args[0], v, where, f"{path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise _fail(where, path, f"expected a list of {len(args)} values, got {len(value)}")
        return tuple(from_jsonable(a, v, where, f"{path}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
    if origin is dict or tp is dict:
        args = typing.get_args(tp)
        if not args:
            return {k: _plain(v) for k, v in value.items()}
        return {k: from_jsonable(args[1], v, where, f"{path}.{k}") for k, v in value.items()}
    if tp is _Occluder:
        tag = value.get("type")
        if tag not in OCCLUDER_TYPES:
            raise _fail(where, f"{path}.type", f"{_describe(tag)} is not an occluder type; use one of "
                                              f"{', '.join(OCCLUDER_TYPES)}")
        return _dataclass(OCCLUDER_TYPES[tag], {k: v for k, v in value.items() if k != "type"}, where, path)
    if dataclasses.is_dataclass(tp):
        return _dataclass(tp, value, where, path)
    raise _fail(where, path, f"cannot read a value of type {tp}")


def _plain(value):
    """Free-form JSON (a fault's params): lists become tuples (as written in Python), numbers and
    strings stay as they are."""
    if isinstance(value, list):
        return tuple(_plain(v) for v in value)
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _dataclass(cls: type, value: dict, where: str, path: str):
    hints = typing.get_type_hints(cls)
    known = [f.name for f in dataclasses.fields(cls) if f.init]
    prefix = f"{path}." if path else ""
    for key in value:
        if key not in known:
            raise _fail(where, f"{prefix}{key}", f"unknown key; {cls.__name__} takes {', '.join(known)}")
    kwargs = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        if f.name not in value:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise _fail(where, f"{prefix}{f.name}", f"missing (required by {cls.__name__})")
            continue
        tp = _FIELD_TYPES.get((cls, f.name), hints[f.name])
        kwargs[f.name] = from_jsonable(tp, value[f.name], where, f"{prefix}{f.name}")
    try:
        return cls(**kwargs)
    except TestbedError as exc:
        message = str(exc)
        if path and message.startswith(f"{path}: "):  # the component named itself already
            message = message[len(path) + 2:]
        raise _fail(where, path, message) from None
    except (TypeError, ValueError) as exc:  # a component without its own check of this value
        raise _fail(where, path, f"{cls.__name__}: {exc}") from None
