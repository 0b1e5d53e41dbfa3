"""The built-in scenarios by name (scenarios/builtin/NAME.yaml) and their tags, in the way
dm_control's suite tags its tasks:

    names()            # every built-in scenario, sorted
    names("ci")        # the short ones the regression suite runs in CI
    get("occlusion_walk")  or  get("my/scenario.yaml")
    describe("occlusion_walk")   # "occlusion_walk  [ci]  walking to and fro behind ..."

Tags in use: `ci` (short, run by the CI suite), `stress` (re-entry and long sessions), `real`
(plays clips of ../shared/motions; skipped where they are absent).
"""

from __future__ import annotations

import difflib
from functools import lru_cache
from pathlib import Path

from scenarios.spec import Scenario, load_scenario
from sim.errors import ConfigError

BUILTIN_DIR = Path(__file__).resolve().parent / "builtin"
SUFFIXES = (".yaml", ".yml", ".json")


def _files() -> dict[str, Path]:
    return {p.stem: p for p in sorted(BUILTIN_DIR.glob("*.yaml"))}


@lru_cache(maxsize=256)
def _load(path: str, mtime_ns: int) -> Scenario:
    """One read per file version (the file's mtime is part of the key, so an edited file is read again)."""
    return load_scenario(Path(path))


def _builtin(name: str) -> Scenario:
    path = _files()[name]
    return _load(str(path), path.stat().st_mtime_ns)


def names(tag: str | None = None) -> list[str]:
    """Built-in scenario names (those tagged `tag`, if given), sorted."""
    files = _files()
    if tag is None:
        return sorted(files)
    return sorted(n for n in files if tag in _builtin(n).tags)


def tags() -> list[str]:
    """Every tag a built-in scenario carries, sorted."""
    return sorted({t for n in names() for t in _builtin(n).tags})


def _looks_like_path(text: str) -> bool:
    return Path(text).suffix.lower() in SUFFIXES or "/" in text or "\\" in text


def get(name_or_path: str) -> Scenario:
    """A built-in scenario by name, or the scenario in a file (a path ending .yaml/.yml/.json or
    holding a folder separator). An unknown name: ConfigError with the closest names."""
    if not isinstance(name_or_path, (str, Path)):
        raise ConfigError(f"scenario {name_or_path!r}: give a built-in name or a path to a scenario file")
    text = str(name_or_path)
    if isinstance(name_or_path, Path) or _looks_like_path(text):
        return load_scenario(Path(text))
    files = _files()
    if text in files:
        return _builtin(text)
    close = difflib.get_close_matches(text, list(files), n=3, cutoff=0.5)
    hint = f"; did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    raise ConfigError(f"unknown scenario '{text}'{hint} (built-in: {', '.join(files) or 'none'}; "
                      f"or give a path to a .yaml/.json scenario file)")


def describe(name: str) -> str:
    """One line for --list: "name  [tag, tag]  description"."""
    s = get(name)
    return f"{s.name}  [{', '.join(s.tags)}]  {s.description}"
