"""Scenarios: a versioned, declarative file (YAML or JSON) that names a simulated session, the
estimators to run on it and the criteria their scores are judged by (docs/SCENARIOS.md).

    scenario = load_scenario("scenarios/builtin/occlusion_walk.yaml")
    scenario.with_seed(3).with_params({"faults.0.duration_s": 10})

A file holds `name` (its file stem), `version: 1`, `description`, `tags`, `session` (a session
spec, docs/SESSION_SPEC.md, read by `SessionSpec.from_dict`), `estimators`, `criteria` and
`requires`. Every value is checked when the file is read; a bad file gets one ConfigError naming
the file, the key path (e.g. `criteria[2].phase`) and the problem.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
from dataclasses import dataclass
from pathlib import Path

from sim.capture.spec import SPEC_VERSION as SESSION_SPEC_VERSION
from sim.capture.spec import SessionSpec, _describe, _fail, from_jsonable, read_settings_file, to_jsonable
from sim.errors import ConfigError

SCENARIO_VERSION = 1
# Relative `requires` paths are read from the repository root (the folder that holds scenarios/),
# so a scenario can name ../shared/motions/... wherever it is run from.
REPO_ROOT = Path(__file__).resolve().parents[1]
RECOVERY_METRIC = "recovery_s"  # re-entry recovery time, judged on the "overall" phase only
RECOVERY_PHASE = "overall"
DEFAULT_ESTIMATORS = ("robustcap", "imu_only", "vision_only")
SCENARIO_KEYS = ("name", "version", "description", "tags", "session", "estimators", "criteria", "requires")
REQUIRED_KEYS = ("name", "version", "description", "session")
CRITERION_KEYS = ("metric", "phase", "pass", "acceptable", "estimator", "required")
_WORD = re.compile(r"^[a-z][a-z0-9_]*$")
# with_params shorthands: a key that is not a path into the session but sets several of its values.
SHORTHANDS = {"straps_deg": "every strap turned by this many degrees about its limb (straps[i].around_deg)"}


def metric_names() -> tuple[str, ...]:
    """Metrics a criterion may name: scenarios.metrics.METRICS and the re-entry recovery time."""
    from scenarios.metrics import METRICS

    return tuple(METRICS) + (RECOVERY_METRIC,)


def phase_names() -> tuple[str, ...]:
    from scenarios.metrics import ALL_PHASES

    return tuple(ALL_PHASES)


def estimator_names() -> tuple[str, ...]:
    import estimator

    return tuple(estimator.names())


@dataclass(frozen=True)
class Criterion:
    """One threshold on one estimator's metric in one phase: at most `pass_max` passes, at most
    `acceptable_max` is acceptable, more fails. Lower is better for every metric."""

    metric: str
    phase: str
    pass_max: float
    acceptable_max: float
    estimator: str = "robustcap"
    required: bool = True

    def judge(self, value: float | None) -> str:
        """"pass", "acceptable" or "fail"; "n/a" when there is no value (the phase never occurred).
        An infinite value (a re-entry never recovered from) fails."""
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return "n/a"
        if value <= self.pass_max:
            return "pass"
        if value <= self.acceptable_max:
            return "acceptable"
        return "fail"

    @property
    def label(self) -> str:
        """e.g. "robustcap mpjpe_mm@hidden <= 80 (acceptable 120)"."""
        opt = "" if self.required else ", optional"
        return (f"{self.estimator} {self.metric}@{self.phase} <= {self.pass_max:g} "
                f"(acceptable {self.acceptable_max:g}{opt})")

    def to_dict(self) -> dict:
        return {"metric": self.metric, "phase": self.phase, "pass": self.pass_max,
                "acceptable": self.acceptable_max, "estimator": self.estimator, "required": self.required}


@dataclass(frozen=True)
class Scenario:
    """A named, versioned session with its estimators and criteria (module docstring)."""

    name: str
    version: int
    description: str
    tags: tuple[str, ...]
    session: SessionSpec
    estimators: tuple[str, ...]
    criteria: tuple[Criterion, ...]
    source: Path | None = None
    requires: tuple[str, ...] = ()

    @property
    def where(self) -> str:
        return f"scenario file '{self.source}'" if self.source is not None else f"scenario '{self.name}'"

    def with_seed(self, seed: int) -> "Scenario":
        """The same scenario with another session seed (every sensor-side draw; the motion keeps its own)."""
        try:
            return dataclasses.replace(self, session=self.session.with_seed(seed))
        except ConfigError as exc:
            raise ConfigError(f"{self.where}: session.{exc}") from None

    def with_params(self, assignments: dict[str, object]) -> "Scenario":
        """The same scenario with values of its session changed: keys are dotted paths into the
        session spec's `to_dict()` form, list items by index ("faults.0.duration_s",
        "scene.cameras.0.latency_s", "imu.gyro_bias_dps"), or a SHORTHANDS key. A string value
        where the current value is not a string is read as YAML ("0.5", "[1, 0, 0]"), so command-line
        text works. The result is checked again as a whole; a path that does not exist gets a
        ConfigError listing the keys that exist where it stops."""
        if not isinstance(assignments, dict):
            raise ConfigError(f"{self.where}: with_params: give a dict of key path -> value, not "
                              f"{type(assignments).__name__}")
        data = copy.deepcopy(self.session.to_dict())
        for key, value in assignments.items():
            if not isinstance(key, str) or not key:
                raise ConfigError(f"{self.where}: with_params: key {key!r} must be a dotted path such as "
                                  "'imu.gyro_bias_dps'")
            if key == "straps_deg":
                turn = _parse_text(value, 0.0)
                if isinstance(turn, bool) or not isinstance(turn, (int, float)):
                    raise ConfigError(f"{self.where}: with_params: straps_deg={value!r}: give a number of degrees")
                from sim.body.anatomy import IMU_NAMES

                data["straps"] = [{"along_m": 0.0, "around_deg": float(turn), "tilt_deg": 0.0} for _ in IMU_NAMES]
                continue
            _assign(data, key, value, self.where)
        text = ", ".join(f"{k}={_describe(v)}" for k, v in assignments.items())
        session = _read_session(data, f"{self.where}: with_params {text}")
        return dataclasses.replace(self, session=session)

    def available(self) -> bool:
        """Whether every path in `requires` exists (a real_* scenario without its clips is skipped)."""
        return all(resolve_required(p).exists() for p in self.requires)

    def missing(self) -> list[str]:
        """The `requires` paths that do not exist, as written."""
        return [p for p in self.requires if not resolve_required(p).exists()]

    def criteria_for(self, estimator: str) -> tuple[Criterion, ...]:
        return tuple(c for c in self.criteria if c.estimator == estimator)

    def to_dict(self) -> dict:
        """The scenario as file data (motion file paths absolute): load_scenario of it written to
        NAME.yaml or NAME.json gives an equal scenario."""
        return {"name": self.name, "version": self.version, "description": self.description,
                "tags": list(self.tags), "session": self.session.to_dict(), "estimators": list(self.estimators),
                "criteria": [c.to_dict() for c in self.criteria], "requires": list(self.requires)}


def resolve_required(path: str) -> Path:
    p = Path(path)
    return p if p.is_absolute() else REPO_ROOT / p


def _parse_text(value, current):
    """A command-line string as YAML where the current value is not a string."""
    if isinstance(value, str) and not isinstance(current, str):
        import yaml

        try:
            return yaml.safe_load(value)
        except yaml.YAMLError:
            return value
    return value


def _assign(data: dict, key: str, value, where: str) -> None:
    """Set `data` at dotted `key` (list items by index) to `value`, or a ConfigError naming the key
    and the keys that exist where the path stops."""
    parts = key.split(".")
    node = data
    done: list[str] = []
    for i, part in enumerate(parts):
        at = ".".join(done) or "the session"
        if isinstance(node, dict):
            if part not in node:
                raise ConfigError(f"{where}: with_params: {key}: no key '{part}' in {at}; keys there: "
                                  f"{', '.join(map(str, node)) or 'none'}"
                                  + ("; or a shorthand: " + ", ".join(SHORTHANDS) if not done else ""))
            slot = part
        elif isinstance(node, list):
            if not re.fullmatch(r"\d+", part) or int(part) >= len(node):
                span = f"0..{len(node) - 1}" if node else "none (the list is empty)"
                raise ConfigError(f"{where}: with_params: {key}: '{part}' is not an index of {at} "
                                  f"(a list of {len(node)}; indices {span})")
            slot = int(part)
        else:
            kind = "null" if node is None else type(node).__name__
            raise ConfigError(f"{where}: with_params: {key}: {at} is {kind} ({_describe(node)}), not an object "
                              f"or a list; nothing below it to set"
                              + (" (write the scene out in the scenario to set its parts)" if done == ["scene"] else ""))
        if i == len(parts) - 1:
            node[slot] = _parse_text(value, node[slot])
        else:
            node = node[slot]
            done.append(part)


# ---- reading ------------------------------------------------------------------------------------

def _words(value, where: str, path: str, known: tuple[str, ...] | None = None, what: str = "") -> tuple[str, ...]:
    if not isinstance(value, list):
        raise _fail(where, path, f"expected a list of names, got {_describe(value)}")
    out = []
    for i, v in enumerate(value):
        if not isinstance(v, str) or not _WORD.match(v):
            raise _fail(where, f"{path}[{i}]", f"expected a lower-case name (letters, digits, _), got {_describe(v)}")
        if known is not None and v not in known:
            raise _fail(where, f"{path}[{i}]", f"unknown {what} '{v}'{_close(v, known)}; known: {', '.join(known)}")
        if v in out:
            raise _fail(where, f"{path}[{i}]", f"'{v}' is listed twice")
        out.append(v)
    return tuple(out)


def _close(name: str, known) -> str:
    import difflib

    close = difflib.get_close_matches(name, list(known), n=3, cutoff=0.5)
    return f" (did you mean {', '.join(repr(c) for c in close)}?)" if close else ""


def _number(value, where: str, path: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(where, path, f"expected a number, got {_describe(value)}")
    if not math.isfinite(value) or value < 0:
        raise _fail(where, path, f"{value!r} must be a finite number >= 0")
    return float(value)


def _criterion(value, where: str, path: str, estimators: tuple[str, ...]) -> Criterion:
    if not isinstance(value, dict):
        raise _fail(where, path, f"expected an object ({', '.join(CRITERION_KEYS)}), got {_describe(value)}")
    for key in value:
        if key not in CRITERION_KEYS:
            raise _fail(where, f"{path}.{key}", f"unknown key; a criterion takes {', '.join(CRITERION_KEYS)}")
    for key in ("metric", "phase", "pass", "acceptable"):
        if key not in value:
            raise _fail(where, f"{path}.{key}", "missing (a criterion needs metric, phase, pass and acceptable)")
    metric, phase = value["metric"], value["phase"]
    metrics, phases = metric_names(), phase_names()
    if not isinstance(metric, str) or metric not in metrics:
        raise _fail(where, f"{path}.metric", f"unknown metric {_describe(metric)}"
                    f"{_close(metric, metrics) if isinstance(metric, str) else ''}; metrics: {', '.join(metrics)}")
    if not isinstance(phase, str) or phase not in phases:
        raise _fail(where, f"{path}.phase", f"unknown phase {_describe(phase)}"
                    f"{_close(phase, phases) if isinstance(phase, str) else ''}; phases: {', '.join(phases)}")
    if metric == RECOVERY_METRIC and phase != RECOVERY_PHASE:
        raise _fail(where, f"{path}.phase", f"{RECOVERY_METRIC} is judged over the whole session: "
                                            f"write phase: {RECOVERY_PHASE}")
    pass_max = _number(value["pass"], where, f"{path}.pass")
    acceptable_max = _number(value["acceptable"], where, f"{path}.acceptable")
    if acceptable_max < pass_max:
        raise _fail(where, f"{path}.acceptable", f"{acceptable_max:g} is below pass {pass_max:g}; "
                                                 "acceptable must be >= pass (lower is better)")
    name = value.get("estimator", "robustcap")
    known = estimator_names()
    if not isinstance(name, str) or name not in known:
        raise _fail(where, f"{path}.estimator", f"unknown estimator {_describe(name)}"
                    f"{_close(name, known) if isinstance(name, str) else ''}; estimators: {', '.join(known)}")
    if name not in estimators:
        raise _fail(where, f"{path}.estimator", f"'{name}' is not among this scenario's estimators "
                                                f"({', '.join(estimators)}); add it there")
    required = value.get("required", True)
    if not isinstance(required, bool):
        raise _fail(where, f"{path}.required", f"expected true or false, got {_describe(required)}")
    return Criterion(metric, phase, pass_max, acceptable_max, name, required)


def scenario_from_dict(data, where: str = "scenario", source: Path | None = None,
                       base_dir: Path | None = None) -> Scenario:
    """A Scenario from file data; errors start with `where`. A relative motion `file` is read
    against `base_dir` (the scenario file's folder; None: the working directory)."""
    if not isinstance(data, dict):
        raise _fail(where, "", f"the top level must be an object of settings, not {type(data).__name__}")
    for key in data:
        if key not in SCENARIO_KEYS:
            raise _fail(where, str(key), f"unknown key{_close(str(key), SCENARIO_KEYS)}; a scenario takes "
                                         f"{', '.join(SCENARIO_KEYS)}")
    for key in REQUIRED_KEYS:
        if key not in data:
            raise _fail(where, key, f"missing (a scenario needs {', '.join(REQUIRED_KEYS)})")
    version = data["version"]
    if isinstance(version, bool) or version != SCENARIO_VERSION:
        raise _fail(where, "version", f"{_describe(version)}: this testbed reads scenarios of version {SCENARIO_VERSION}")
    name = data["name"]
    if not isinstance(name, str) or not _WORD.match(name):
        raise _fail(where, "name", f"expected a lower-case name (letters, digits, _), got {_describe(name)}")
    if source is not None and name != source.stem:
        raise _fail(where, "name", f"'{name}' differs from the file name '{source.stem}'; "
                                   f"name the file {name}{source.suffix} or the scenario {source.stem}")
    description = data["description"]
    if not isinstance(description, str) or not description.strip() or "\n" in description.strip():
        raise _fail(where, "description", f"expected one line of text, got {_describe(description)}")
    tags = _words(data.get("tags", []), where, "tags")
    estimators = _words(data.get("estimators", list(DEFAULT_ESTIMATORS)), where, "estimators",
                        estimator_names(), "estimator")
    if not estimators:
        raise _fail(where, "estimators", "empty; name at least one estimator")
    criteria_in = data.get("criteria", [])
    if not isinstance(criteria_in, list):
        raise _fail(where, "criteria", f"expected a list of criteria, got {_describe(criteria_in)}")
    criteria = tuple(_criterion(c, where, f"criteria[{i}]", estimators) for i, c in enumerate(criteria_in))
    requires = data.get("requires", [])
    if not isinstance(requires, list) or not all(isinstance(p, str) and p for p in requires):
        raise _fail(where, "requires", f"expected a list of paths (relative to the repository root), "
                                       f"got {_describe(requires)}")
    session = data["session"]
    if not isinstance(session, dict):
        raise _fail(where, "session", f"expected an object (a session spec, docs/SESSION_SPEC.md), "
                                      f"got {_describe(session)}")
    motion = session.get("motion")
    if (base_dir is not None and isinstance(motion, dict) and isinstance(motion.get("file"), str)
            and not Path(motion["file"]).is_absolute()):
        session = {**session, "motion": {**motion, "file": str((base_dir / motion["file"]).resolve())}}
    if "version" not in session:
        raise _fail(where, "session.version", f"missing; give version: {SESSION_SPEC_VERSION} (the session spec's own)")
    spec = _read_session(session, where)
    return Scenario(name=name, version=SCENARIO_VERSION, description=description.strip(), tags=tags, session=spec,
                    estimators=estimators, criteria=criteria, source=source, requires=tuple(requires))


_KEY_PATH = re.compile(r"^[A-Za-z_][\w]*(\[\d+\])*(\.[A-Za-z_][\w]*(\[\d+\])*)*: ")


def _read_session(data: dict, where: str) -> SessionSpec:
    """The session spec at key `session`; a problem the spec's own checks find under a key path
    ("faults[0]: ...") is reported as "session.faults[0]: ...", like a wrong type is."""
    try:
        return from_jsonable(SessionSpec, data, where, "session")
    except ConfigError as exc:
        msg, head = str(exc), f"{where}: session: "
        if msg.startswith(head) and _KEY_PATH.match(msg[len(head):]):
            raise ConfigError(f"{where}: session.{msg[len(head):]}") from None
        raise


def load_scenario(path: str | Path) -> Scenario:
    """A Scenario from a .yaml, .yml or .json file; errors name the file, the key path and the problem."""
    path = Path(path)
    where = f"scenario file '{path}'"
    data = read_settings_file(path, where)
    return scenario_from_dict(data, where, source=path, base_dir=path.parent)


def save_scenario(scenario: Scenario, path: str | Path) -> Path:
    """Write `scenario.to_dict()` as YAML or JSON (by suffix), atomically."""
    import json

    from sim.atomic import write_text_atomic

    path = Path(path)
    data = to_jsonable(scenario.to_dict())
    if path.suffix.lower() == ".json":
        text = json.dumps(data, indent=2) + "\n"
    elif path.suffix.lower() in (".yaml", ".yml"):
        import yaml

        text = yaml.safe_dump(data, sort_keys=False)
    else:
        raise ConfigError(f"scenario file '{path}': unknown file type '{path.suffix}' (use .json, .yaml or .yml)")
    return write_text_atomic(path, text)
