"""Public entry points of the procedural library: one clip by name, or a sequence of clips.

    make_clip("walk", seed=3, speed_mps=1.2)
    sequence("walk 4 s, sit down, sit still 10 s, stand up, walk off", seed=7)
    sequence("walk 4 s (speed_mps=1.3, turn_rate_dps=10), sit down", seed=7)   # with clip parameters
"""

from __future__ import annotations

import inspect
import re

import numpy as np

from sim.errors import ConfigError
from sim.frames import heading_of, quat_multiply, quat_rotate, yaw_quat
from sim.motions.motion import Motion
from sim.motions.procedural.body_plan import solve
from sim.motions.procedural.clips import CLIPS
from sim.body.skeleton import BodyShape, Skeleton

ALIASES = {"walk_off": "walk", "walk_back": "walk_backward", "walk_backwards": "walk_backward",
           "sidestep": "side_step", "pick_up": "bend_pick_up", "bend": "bend_pick_up",
           "sit": "sit_still", "stand": "idle", "jump_vertical": "jump"}
MAX_DURATION_S = 600.0
# Every clip is planned on one fixed time grid and then sampled at the requested rate, so a clip is
# one function of time whatever the rate: all draws and timings are made on this grid (120 Hz keeps
# a 40-60 ms contact pulse at 5-7 samples and divides 60, 30, 24 and 20 Hz exactly).
PLAN_FPS = 120.0


def clip_names() -> list[str]:
    return sorted(CLIPS)


def _canonical(name: str) -> str:
    key = re.sub(r"[\s\-]+", "_", name.strip().lower())
    key = ALIASES.get(key, key)
    if key not in CLIPS:
        raise ConfigError(f"unknown clip '{name}'; known clips: {', '.join(clip_names())}")
    return key


def _check_seed(seed, where: str) -> None:
    """Seeds feed numpy's SeedSequence, which takes whole numbers >= 0 only."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"{where}: seed={seed!r} must be a whole number >= 0")


def make_clip(name: str, seed: int = 0, fps: float = 60.0, duration_s: float | None = None,
              shape: BodyShape | None = None, **params) -> Motion:
    """One clip of the library, for a subject of `shape`, reproducible from `seed`."""
    key = _canonical(name)
    spec = CLIPS[key]
    shape = shape or BodyShape()
    _check_seed(seed, f"clip '{key}'")
    if not (np.isfinite(fps) and 10.0 <= fps <= 1000.0):
        raise ConfigError(f"fps={fps!r} is outside [10, 1000] Hz")
    duration = spec.default_duration_s if duration_s is None else float(duration_s)
    if not (np.isfinite(duration) and 0.0 <= duration <= MAX_DURATION_S) or (duration_s is not None and duration <= 0):
        raise ConfigError(f"clip '{key}': duration_s={duration_s!r} must be in (0, {MAX_DURATION_S}] s")
    check_params(key, params)
    skel = Skeleton(shape)
    rng = np.random.default_rng(seed)
    plan = spec.make(skel, rng, PLAN_FPS, duration, **params)
    local, root = solve(plan, skel)
    if spec.reverse:
        local, root = local[::-1].copy(), root[::-1].copy()
    local, root = sample_at(local, root, float(fps))
    natural = (local.shape[0] - 1) / fps
    if duration_s is not None and duration > natural + 0.5 / fps:  # hold the final pose
        extra = int(round((duration - natural) * fps))
        local = np.concatenate([local, np.repeat(local[-1:], extra, axis=0)])
        root = np.concatenate([root, np.repeat(root[-1:], extra, axis=0)])
    source = {"kind": "procedural", "clip": key, "seed": int(seed),
              "params": {k: (v if isinstance(v, (str, bool)) else float(v)) for k, v in params.items()}}
    return Motion(fps=float(fps), local_quats=local, root_pos_m=root, name=key, shape=shape, source=source)


def clip_params(name: str) -> dict:
    """The parameters clip `name` accepts, with their defaults (None: drawn from the seed)."""
    key = _canonical(name)
    return {n: p.default for n, p in inspect.signature(CLIPS[key].make).parameters.items()
            if n not in ("skel", "rng", "fps", "duration_s")}


def check_params(name: str, params: dict) -> None:
    """ConfigError unless every one of `params` is a parameter of clip `name` of the right kind
    (a word where the default is a word, such as side="right"; a finite number otherwise)."""
    key = _canonical(name)
    defaults = clip_params(key)
    unknown = set(params) - set(defaults)
    if unknown:
        raise ConfigError(f"clip '{key}' has no parameter {', '.join(sorted(unknown))}; "
                          f"it accepts: {', '.join(sorted(defaults)) or 'none'}")
    for param, value in params.items():
        if isinstance(defaults[param], str):  # a choice such as side="right"
            if not isinstance(value, str):
                raise ConfigError(f"clip '{key}': {param}={value!r} must be a word (default '{defaults[param]}')")
        elif value is not None and (isinstance(value, bool) or not isinstance(value, (int, float, np.number))
                                    or not np.isfinite(value)):
            raise ConfigError(f"clip '{key}': {param}={value!r} must be a finite number")


def sample_at(local_quats: np.ndarray, root_pos_m: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """A clip planned at PLAN_FPS, at `fps`: rates that divide the plan's take its frames as they
    are; others sample the C2 cubic spline of `Motion.pose_at` through them, so replay at any rate
    sees the same smooth accelerations."""
    n_plan = root_pos_m.shape[0]
    duration = (n_plan - 1) / PLAN_FPS
    n = int(np.floor(duration * fps + 1e-6)) + 1
    step = PLAN_FPS / fps
    if abs(step - round(step)) < 1e-9:
        idx = np.minimum(np.arange(n) * int(round(step)), n_plan - 1)
        return local_quats[idx].copy(), root_pos_m[idx].copy()
    root, q = Motion(fps=PLAN_FPS, local_quats=local_quats, root_pos_m=root_pos_m).pose_at(np.arange(n) / fps)
    return q, root


def parse_sequence(text: str) -> list[tuple[str, float | None]]:
    """'walk 4 s, sit down, sit still 10 s' -> [("walk", 4.0), ("sit_down", None), ...] (clip
    parameters, if any, are checked and left out: `parse_sequence_items` returns them)."""
    return [(name, duration) for name, duration, _ in parse_sequence_items(text)]


def _split_items(text: str) -> list[str]:
    """The items of a sequence: split at the commas outside parentheses (parameters have their own)."""
    items, depth, start = [], 0, 0
    for k, ch in enumerate(text):
        if ch == "(":
            depth += 1
            if depth > 1:
                raise ConfigError(f"sequence '{text}': nested parentheses")
        elif ch == ")":
            depth -= 1
            if depth < 0:
                raise ConfigError(f"sequence '{text}': ')' without '('")
        elif ch == "," and depth == 0:
            items.append(text[start:k])
            start = k + 1
    if depth:
        raise ConfigError(f"sequence '{text}': '(' without ')'")
    return items + [text[start:]]


def _parse_params(part: str, body: str) -> dict:
    """'speed_mps=1.3, side=left' -> {"speed_mps": 1.3, "side": "left"} (numbers as floats, else words)."""
    params: dict = {}
    for entry in body.split(","):
        entry = entry.strip()
        if not entry:
            continue
        m = re.fullmatch(r"([A-Za-z_]\w*)\s*=\s*(\S+)", entry)
        if m is None:
            raise ConfigError(f"sequence item '{part}': parameter '{entry}' is not name=value "
                              f"(write e.g. 'walk 4 s (speed_mps=1.3)')")
        name, text = m.group(1), m.group(2)
        if name in params:
            raise ConfigError(f"sequence item '{part}': parameter '{name}' given twice")
        try:
            value: float | str = float(text)
        except ValueError:
            value = text
        if isinstance(value, float) and not np.isfinite(value):
            raise ConfigError(f"sequence item '{part}': {name}={text} must be finite")
        params[name] = value
    return params


def parse_sequence_items(text: str) -> list[tuple[str, float | None, dict]]:
    """'walk 4 s (speed_mps=1.3, turn_rate_dps=10), sit down' ->
    [("walk", 4.0, {"speed_mps": 1.3, "turn_rate_dps": 10.0}), ("sit_down", None, {})]: each item
    a clip name, an optional duration and optional parameters of that clip in parentheses
    (`make_clip`'s keyword arguments; unknown ones are refused, naming those the clip accepts)."""
    items = []
    for part in _split_items(text):
        part = part.strip()
        if not part:
            continue
        params: dict = {}
        pm = re.fullmatch(r"([^()]*?)\s*\(([^()]*)\)", part)
        if pm is not None:
            head = pm.group(1)
            params = _parse_params(part, pm.group(2))
        elif "(" in part or ")" in part:
            raise ConfigError(f"sequence item '{part}': parameters go last, in one pair of parentheses "
                              f"(write e.g. 'walk 4 s (speed_mps=1.3)')")
        else:
            head = part
        if not head:
            raise ConfigError(f"sequence item '{part}': no clip name")
        m = re.fullmatch(r"(.+?)(?:\s+(\S*\d\S*?)\s*(s|secs?|seconds?)?)?", head)
        name, secs, unit = m.group(1), m.group(2), m.group(3)
        if secs is not None:
            try:
                duration = float(secs)
            except ValueError:
                raise ConfigError(f"sequence item '{part}': duration '{secs}' is not a number "
                                  f"(write e.g. '{name} 4 s')") from None
            if unit is None:
                raise ConfigError(f"sequence item '{part}': duration '{secs}' has no unit (write '{name} {secs} s')")
            if not (np.isfinite(duration) and 0.0 < duration <= MAX_DURATION_S):
                raise ConfigError(f"sequence item '{part}': duration {secs} s must be in (0, {MAX_DURATION_S:g}] s")
        else:
            duration = None
            if re.search(r"\d", name):
                raise ConfigError(f"sequence item '{part}': cannot read its duration (write e.g. 'walk 4 s')")
        key = _canonical(name)
        try:
            check_params(key, params)
        except ConfigError as exc:
            raise ConfigError(f"sequence item '{part}': {exc}") from None
        items.append((key, duration, params))
    if not items:
        raise ConfigError(f"sequence '{text}' names no clips")
    return items


def _align(motion: Motion, root_xy: np.ndarray, heading: float) -> Motion:
    """Move a clip on the floor so its first frame stands at `root_xy` facing `heading`."""
    dyaw = heading - float(heading_of(motion.local_quats[0, 0]))
    q = yaw_quat(np.array(dyaw))
    local = motion.local_quats.copy()
    local[:, 0] = quat_multiply(q, local[:, 0])
    root = quat_rotate(q, motion.root_pos_m - motion.root_pos_m[0] * np.array([1, 1, 0]))
    root[:, :2] += root_xy
    return motion.with_(local_quats=local, root_pos_m=root)


def sequence(items: str | list[tuple], seed: int = 0, fps: float = 60.0,
             shape: BodyShape | None = None) -> Motion:
    """Clips chained end to start: each continues from where and how the previous one ended.
    `items`: the sequence text, or (name, duration_s[, params]) tuples."""
    if isinstance(items, str):
        plan = parse_sequence_items(items)
    else:
        plan = [(_canonical(item[0]), item[1], dict(item[2]) if len(item) > 2 else {}) for item in items]
    if not plan:
        raise ConfigError("sequence names no clips")
    _check_seed(seed, "sequence")
    children = np.random.SeedSequence(seed).spawn(len(plan))
    state = CLIPS[plan[0][0]].start
    pieces: list[Motion] = []
    for (name, duration, params), child in zip(plan, children):
        spec = CLIPS[name]
        if spec.start != state:
            raise ConfigError(f"sequence: '{name}' starts {spec.start} but the previous clip ends {state}")
        clip = make_clip(name, seed=int(child.generate_state(1)[0]), fps=fps, duration_s=duration,
                         shape=shape, **params)
        if pieces:
            last = pieces[-1]
            clip = _align(clip, last.root_pos_m[-1, :2], float(heading_of(last.local_quats[-1, 0])))
        pieces.append(clip)
        state = spec.end
    local = np.concatenate([pieces[0].local_quats] + [p.local_quats[1:] for p in pieces[1:]])
    root = np.concatenate([pieces[0].root_pos_m] + [p.root_pos_m[1:] for p in pieces[1:]])
    name = " + ".join(n for n, _, _ in plan)
    source = {"kind": "procedural", "sequence": [{"clip": n, "duration_s": d} for n, d, _ in plan],
              "seed": int(seed)}
    if any(params for _, _, params in plan):  # beside "sequence", whose form callers compare
        source["params"] = [{k: (v if isinstance(v, str) else float(v)) for k, v in params.items()}
                            for _, _, params in plan]
    return Motion(fps=float(fps), local_quats=local, root_pos_m=root, name=name,
                  shape=shape or BodyShape(), source=source)
