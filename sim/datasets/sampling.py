"""The pure sampler: (DatasetSpec, split, index) -> the SessionSpec of that session.

    session, motion = sample_session(spec, "train", 3)   # motion == session.motion.build(session.body)
    rec = sim.capture.session.simulate(session)

Every draw comes from its own `numpy.random.SeedSequence(spec.seed, spawn_key=(split, index,
component))`, so a session depends on nothing but (spec, split, index): not on global state, the
process, the order sessions are made in, or on other sessions; adding a component never changes
another's draws. Splits never share a motion clip: files are assigned to one split each
(sim.datasets.spec.split_of), procedural motion seeds are drawn from a set per split (seed = 3 k +
the split's number).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from sim.body.anatomy import landmark_sites
from sim.body.kinematics import forward_kinematics
from sim.body.skeleton import JOINT_INDEX, BodyShape
from sim.capture.faults import Fault
from sim.capture.spec import MotionSpec, SessionSpec
from sim.datasets.spec import (FAULT_KEYS, SPLITS, DatasetSpec, FileSource, ProceduralSource, family_clips,
                               parse_resolution, scaled_imu_profile, source_clips,
                               source_folder, source_label)
from sim.errors import ConfigError
from sim.frames import heading_of, look_at_rotation, quat_rotate
from sim.motions.motion import Motion
from sim.sensors.detector import detector_profile
from sim.world.camera import WORLD_UP, PinholeCamera
from sim.world.magnetic import MagneticZone
from sim.world.scene import Box, Light, MovingPanel, Pillar, Scene, Wall, occluder_around

# Fixed component numbers of the per-session seed tree (new components take the next number; old
# ones are never renumbered, so adding one changes no other draws).
COMPONENTS = {"motion": 0, "frame_range": 1, "body": 2, "camera": 3, "scene": 4, "sensors": 5, "faults": 6,
              "session_seed": 7, "leave_view": 8, "leave_camera": 9,
              "leave_motion": 10}
MIN_CLIP_S = 3.0  # shortest share of the session a clip that takes a duration gets (a gait needs two steps)
# Clips whose length is their own (transitions and jumps): they keep it.
NATURAL_LENGTH = ("sit_down", "stand_up", "jump", "jump_forward")
_CAMERA_TRIES = 20
_OCCLUDER_TRIES = 8
_PATH_POINTS = 64
# Leaving the view: the walk out and back of an episode (walk, a U-turn of ~180 deg in 5 s, walk
# back; measured 140-146 deg at 60 deg/s, so 75 deg/s). Each walk lasts half the episode plus
# EXCURSION_EXTRA_S: a walk's start and stop cost ~2.9 s of its length (a 5 s walk covers 2.9 m,
# 10 s 9.1 m), the rest lets the person get past the edge of a wide view. The camera search:
# candidate yaws x aim points x distances, the person's landmarks sampled at 10 Hz.
EXCURSION_TURN_S, EXCURSION_TURN_DPS, EXCURSION_EXTRA_S = 5.0, 75.0, 4.5
MAX_LEAVE_FRACTION = 0.8  # at most this share of a session out of the picture
EXIT_COST_S = 1.0
_LEAVE_YAWS, _LEAVE_AIMS, _LEAVE_DISTANCES, _LEAVE_FPS, _LEAVE_FINALISTS = 16, 16, 3, 10.0, 16
# BlazePose nose, shoulders, elbows, wrists, hips, ankles (sim.body.anatomy.LANDMARK_NAMES order)
_COARSE_LANDMARKS = np.array([0, 11, 12, 13, 14, 15, 16, 23, 24, 27, 28])


def _rng(spec: DatasetSpec, split: str, index: int, component: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(
        spec.seed, spawn_key=(SPLITS.index(split), int(index), COMPONENTS[component])))


def _check_index(spec: DatasetSpec, split: str, index: int) -> None:
    if split not in SPLITS:
        raise ConfigError(f"dataset '{spec.name}': unknown split '{split}'; splits are {', '.join(SPLITS)}")
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < spec.sessions(split):
        raise ConfigError(f"dataset '{spec.name}': session index {index!r} is outside the {split} split's "
                          f"0..{spec.sessions(split) - 1}")


# ---- motion -------------------------------------------------------------------------------------

def _motion_plan(spec: DatasetSpec, split: str, index: int) -> dict:
    """The motion's draws that need no built motion: source, clip, seed, fps, session length."""
    rng = _rng(spec, split, index, "motion")
    m = spec.motions
    candidates = [(k, s) for k, s in enumerate(m.sources) if s.weight > 0
                  and (isinstance(s, ProceduralSource) or source_clips(s, split, m.split_fractions))]
    if not candidates:
        raise ConfigError(f"dataset '{spec.name}': no motion source has clips for the {split} split")
    weights = np.array([s.weight for _, s in candidates], float)
    k, source = candidates[int(rng.choice(len(candidates), p=weights / weights.sum()))]
    fps = float(m.fps.draw(rng))
    session_s = float(m.session_s.draw(rng))
    leave = leave_view_request(spec, split, index, session_s)
    if isinstance(source, FileSource):
        clips = source_clips(source, split, m.split_fractions)
        rel = clips[int(rng.integers(len(clips)))]
        folder = source_folder(source)
        return {"source": k, "kind": "file", "file": str(folder / rel),
                "clip_id": f"file:{source_label(source)}/{rel}", "fps": fps,
                "session_s": session_s, "rig": source.rig, "lowpass_hz": source.lowpass_hz, "leave": leave}
    n = int(source.clips_per_session.draw(rng))
    families = [source.families.draw(rng) for _ in range(n)]
    names = [name for family in families for name in family_clips(family)]
    clip_params = [params for family in families for params in _family_params(source, family, rng)]
    shares = rng.uniform(0.5, 1.5, len(names))
    free = [i for i, name in enumerate(names) if name not in NATURAL_LENGTH]
    fixed_s = sum(_natural_s(name) for name in names if name in NATURAL_LENGTH)
    excursions = _excursions(spec, split, index, leave, len(families)) if leave else {}
    excursion_s = sum(2 * (d / 2 + EXCURSION_EXTRA_S) + EXCURSION_TURN_S for d in leave) if excursions else 0.0
    left = max(session_s - fixed_s, MIN_CLIP_S * len(free))
    parts = []
    for i, name in enumerate(names):
        if i in free:
            duration = max(MIN_CLIP_S, left * shares[i] / shares[free].sum())
            parts.append(f"{name} {duration:.3f} s")
        else:
            parts.append(name)
        if clip_params[i]:
            parts[-1] += " (" + ", ".join(f"{k}={v}" for k, v in clip_params[i].items()) + ")"
    if excursions:  # inserted between families (each starts and ends standing), last first
        starts = np.cumsum([0] + [len(family_clips(f)) for f in families])
        for at, text in sorted(excursions.items(), key=lambda kv: -kv[0]):
            parts.insert(int(starts[at]), text)
    seed = 3 * int(rng.integers(0, 2 ** 29)) + SPLITS.index(split)  # disjoint seed sets per split
    text = ", ".join(parts)
    return {"source": k, "kind": "procedural", "procedural": text, "seed": seed, "fps": fps,
            "session_s": session_s + excursion_s, "clip_id": f"procedural:{'+'.join(families)}:{seed}",
            "leave": leave}


def leave_view_request(spec: DatasetSpec, split: str, index: int, session_s: float | None = None) -> list[float]:
    """The drawn leaving-the-view episodes of a session: their durations (s) out of the picture
    (none when the spec has no faults.leave_view). `session_s`: the drawn session length (None:
    that of the session's motion plan)."""
    leave = spec.faults.leave_view
    if leave is None:
        return []
    if session_s is None:
        return list(_motion_plan(spec, split, index)["leave"])
    rng = _rng(spec, split, index, "leave_view")
    n = int(rng.poisson(leave.rate_per_min * session_s / 60.0)) + int(rng.random() < leave.probability)
    return [round(float(leave.duration_s.draw(rng)), 3) for _ in range(n)]


def _excursions(spec: DatasetSpec, split: str, index: int, durations: list[float], families: int) -> dict:
    """{slot: text}: per episode a walk out and back (walk, U-turn, walk back) to insert before
    family number `slot` (0..families); the turn's side drawn. Empty unless `excursion`."""
    if not spec.faults.leave_view.excursion:
        return {}
    rng = _rng(spec, split, index, "leave_motion")
    out: dict[int, str] = {}
    for d in durations:
        slot = int(rng.integers(families + 1))
        side = 1.0 if rng.random() < 0.5 else -1.0
        away = d / 2 + EXCURSION_EXTRA_S
        text = (f"walk {away:.3f} s, walk {EXCURSION_TURN_S:g} s (turn_rate_dps={side * EXCURSION_TURN_DPS:g}), "
                f"walk {away:.3f} s")
        out[slot] = out[slot] + ", " + text if slot in out else text
    return out


def _family_params(source: ProceduralSource, family: str, rng: np.random.Generator) -> list[dict]:
    """Per clip of `family`, the parameters drawn for it from the source's ranges (numbers rounded
    to 4 decimals, as written into the sequence text). No draw for a family without ranges."""
    from sim.motions.procedural.library import clip_params

    dists = source.params.get(family, {})
    drawn = {}
    for name, dist in dists.items():
        value = dist.draw(rng)
        drawn[name] = value if isinstance(value, str) else round(float(value), 4)
    return [{k: v for k, v in drawn.items() if k in clip_params(clip)} for clip in family_clips(family)]


def _natural_s(name: str) -> float:
    """Rough length of a clip that keeps its own (for sharing the session among the others)."""
    from sim.motions.procedural.clips import CLIPS

    return CLIPS[name].default_duration_s or 2.5


def motion_clip_id(spec: DatasetSpec, split: str, index: int) -> str:
    """The identity of the clip a session uses: "file:<source folder as the spec writes it,
    relative to the spec's folder>/<path relative to it>" or
    "procedural:<families>:<motion seed>". Splits never share one."""
    _check_index(spec, split, index)
    return _motion_plan(spec, split, index)["clip_id"]


def _build_motion(spec: DatasetSpec, split: str, index: int, body: BodyShape) -> tuple[MotionSpec, Motion]:
    plan = _motion_plan(spec, split, index)
    if plan["kind"] == "procedural":
        full_spec = MotionSpec(procedural=plan["procedural"], seed=plan["seed"], fps=plan["fps"])
    else:
        full_spec = MotionSpec(file=plan["file"], fps=plan["fps"], rig=plan["rig"], lowpass_hz=plan["lowpass_hz"])
    full = full_spec.build(body)
    duration = full.duration_s
    session_s = plan["session_s"]
    if duration <= session_s + 0.5 / full.fps:  # short clips are used whole (not looped)
        return full_spec, full
    rng = _rng(spec, split, index, "frame_range")
    start = 0.0 if plan["kind"] == "procedural" else round(float(rng.uniform(0.0, duration - session_s)), 6)
    end = min(round(start + session_s, 6), duration)
    motion_spec = replace(full_spec, start_s=start, end_s=end)
    return motion_spec, full.trim(start, end)  # what MotionSpec.build does after loading


# ---- subject, camera, scene ---------------------------------------------------------------------

def _body(spec: DatasetSpec, split: str, index: int) -> BodyShape:
    rng = _rng(spec, split, index, "body")
    s = spec.subjects
    return BodyShape(**{name: float(getattr(s, name).draw(rng)) for name in
                        ("height_m", "leg_ratio", "arm_ratio", "torso_ratio", "width_ratio", "mass_kg")})


def _path(motion: Motion) -> np.ndarray:
    """(P, 2) pelvis positions on the floor, a subsample of the motion."""
    idx = np.unique(np.linspace(0, motion.num_frames - 1, _PATH_POINTS).round().astype(int))
    return motion.root_pos_m[idx, :2]


def camera_placement(spec: DatasetSpec, split: str, index: int, motion: Motion) -> dict:
    """The camera's drawn placement: aim point, yaw/pitch/roll (deg), distance (m), position."""
    rng = _rng(spec, split, index, "camera")
    c = spec.cameras
    path = _path(motion)
    # the point of the path nearest the middle of its extent: the subject passes through the view centre
    middle = 0.5 * (path.min(axis=0) + path.max(axis=0))
    centre = path[int(np.argmin(np.linalg.norm(path - middle, axis=1)))]
    heading = float(heading_of(motion.local_quats[0, 0]))
    aim_z = float(c.aim_height_m.draw(rng))
    distance = float(c.distance_m.draw(rng))
    plo, phi = c.pitch_deg.low, c.pitch_deg.high
    # Pitches that put the camera below min_height_m are left out of the draw (the spec check
    # guarantees some pitch is allowed at the highest distance; at this one take the highest).
    pmin = math.degrees(math.asin(float(np.clip((c.min_height_m - aim_z) / distance, -1.0, 1.0))))
    pitch = float(c.pitch_deg.draw(rng))
    if pitch < pmin:
        pitch = pmin + (phi - pmin) * float(rng.random()) if phi > pmin else phi
    best = None
    for _ in range(_CAMERA_TRIES):
        yaw = float(c.yaw_deg.draw(rng))
        a = math.radians(yaw) + heading
        horizontal = distance * math.cos(math.radians(pitch))
        xy = centre + horizontal * np.array([math.cos(a), math.sin(a)])
        clearance = float(np.min(np.linalg.norm(path - xy, axis=1)))
        if best is None or clearance > best[1]:
            best = (yaw, clearance, xy)
        if clearance >= c.path_clearance_m:
            break
    yaw, _, xy = best
    z = aim_z + distance * math.sin(math.radians(pitch))
    roll = float(c.roll_deg.draw(rng))
    return {"aim_m": (float(centre[0]), float(centre[1]), aim_z), "position_m": (float(xy[0]), float(xy[1]), z),
            "yaw_deg": yaw, "pitch_deg": pitch, "roll_deg": roll, "distance_m": distance, "heading_rad": heading,
            "rng": rng}


def _landmarks(motion: Motion, frames: np.ndarray) -> np.ndarray:
    """(F, 33, 3) world positions of the 33 landmarks (sim.body.anatomy.landmark_sites, the points
    the camera model projects) at `frames`, by forward kinematics of the motion."""
    skel = motion.skeleton
    glob, pos = forward_kinematics(skel, motion.root_pos_m[frames], motion.local_quats[frames])
    sites = landmark_sites(skel)
    body = np.array([JOINT_INDEX[site.body] for site in sites])
    offset = np.stack([np.asarray(site.pos, float) for site in sites])
    return pos[:, body] + quat_rotate(glob[:, body], offset[None])


def _leave_frames(motion: Motion) -> tuple[np.ndarray, float]:
    step = max(1, int(round(motion.fps / _LEAVE_FPS)))
    return np.arange(0, motion.num_frames, step), step / motion.fps


def out_of_view_s(cameras: list[PinholeCamera], motion: Motion) -> np.ndarray:
    """(C,) seconds each camera would see none of the person's landmarks in its image (the
    recording's out_of_view phase, occlusion aside), from the motion sampled at 10 Hz."""
    frames, dt = _leave_frames(motion)
    return _out_of_view(cameras, _landmarks(motion, frames), dt)[0]


def _out_of_view(cameras: list[PinholeCamera], points: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(seconds out of view, number of exits) per camera, lens included, of landmarks (F, 33, 3)."""
    out = np.empty((len(cameras), points.shape[0]), bool)
    for k, camera in enumerate(cameras):  # one projection of all frames per candidate camera
        uv, depth = camera.project(points)
        out[k] = ~camera.in_image(uv, depth).any(axis=1)
    return out.sum(axis=1) * dt, _exits(out)


def _exits(out: np.ndarray) -> np.ndarray:
    """(C,) runs of True along the last axis (separate spells out of view)."""
    start = out[:, :1].astype(int)
    return start[:, 0] + np.count_nonzero(out[:, 1:] & ~out[:, :-1], axis=1)


def _pinhole_out_of_view_s(camera: PinholeCamera, positions: np.ndarray, aims: np.ndarray, points: np.ndarray,
                           dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(C,) about `out_of_view_s` of `camera` moved to each of `positions` looking at `aims`: the
    coarse pass of the search, one vectorised pinhole projection (no lens) of `points` for all."""
    roll = math.radians(camera.roll_deg)
    turn = np.array([[math.cos(roll), -math.sin(roll), 0.0], [math.sin(roll), math.cos(roll), 0.0], [0.0, 0.0, 1.0]])
    R = np.stack([look_at_rotation(q - p, WORLD_UP) @ turn for p, q in zip(positions, aims)])  # (C, 3, 3)
    flat = points.reshape(-1, 3)
    local = (flat[None] - positions[:, None]) @ R  # camera frame, (C, F*P, 3)
    z = local[..., 2]
    safe = np.where(z > 0.05, z, 1.0)
    K = camera.K
    u = K[0, 0] * local[..., 0] / safe + K[0, 2]
    v = K[1, 1] * local[..., 1] / safe + K[1, 2]
    inside = (z > 0.05) & (u >= -0.5) & (u <= camera.width - 0.5) & (v >= -0.5) & (v <= camera.height - 0.5)
    out = ~inside.reshape(len(positions), points.shape[0], -1).any(axis=2)
    return out.sum(axis=1) * dt, _exits(out)


def leave_view_camera(spec: DatasetSpec, split: str, index: int, motion: Motion, camera: PinholeCamera,
                      placement: dict, want_s: float, episodes: int = 1) -> tuple[PinholeCamera, float]:
    """The camera re-aimed so that the person is out of its picture for about `want_s` seconds:
    among candidate yaws and distances (drawn from cameras.yaw_deg and distance_m; the session's
    own distance among them) and aim points along the path, at the drawn pitch, roll and
    intrinsics, the one whose projected landmarks (lens included) leave the image for the time
    nearest `want_s` in about `episodes` separate spells (one spell too many or too few costs as
    much as EXIT_COST_S of time; cameras within path_clearance_m of the path or below min_height_m left out
    unless none is left). Returns (camera, its predicted seconds out of view)."""
    rng = _rng(spec, split, index, "leave_camera")
    c = spec.cameras
    path = _path(motion)
    yaws = np.array([float(c.yaw_deg.draw(rng)) for _ in range(_LEAVE_YAWS)])
    distances = np.array([placement["distance_m"]] + [float(c.distance_m.draw(rng))
                                                      for _ in range(_LEAVE_DISTANCES - 1)])
    aims = path[np.unique(np.linspace(0, len(path) - 1, _LEAVE_AIMS).round().astype(int))]
    a = np.radians(yaws) + placement["heading_rad"]
    pitch = math.radians(placement["pitch_deg"])
    aim_z = placement["aim_m"][2]
    # every (aim, distance, yaw): the camera position and its height
    grid_aim, grid_d, grid_a = (g.ravel() for g in np.meshgrid(np.arange(len(aims)), distances, a, indexing="ij"))
    centres = aims[grid_aim]
    xy = centres + (grid_d * math.cos(pitch))[:, None] * np.stack([np.cos(grid_a), np.sin(grid_a)], axis=1)
    z = aim_z + grid_d * math.sin(pitch)
    positions = np.concatenate([xy, z[:, None]], axis=1)
    targets = np.concatenate([centres, np.full((len(centres), 1), aim_z)], axis=1)
    frames, dt = _leave_frames(motion)
    points = _landmarks(motion, frames)
    clearance = np.min(np.linalg.norm(xy[:, None] - path[None], axis=2), axis=1)
    penalty = np.where((clearance >= c.path_clearance_m) & (z >= c.min_height_m - 1e-9), 0.0, 1e6 - clearance)
    # coarse: 5 Hz, the landmarks at the body's extremes and joints (a tenth of the work)
    coarse_s, coarse_exits = _pinhole_out_of_view_s(camera, positions, targets, points[::2, _COARSE_LANDMARKS],
                                                    2 * dt)
    coarse = np.abs(coarse_s - want_s) + EXIT_COST_S * np.abs(coarse_exits - episodes) + penalty
    finalists = np.argsort(coarse, kind="stable")[:_LEAVE_FINALISTS]  # then exactly, lens included
    cameras = [replace(camera, position_m=tuple(map(float, positions[k])), look_at_m=tuple(map(float, targets[k])))
               for k in finalists]
    out_s, exits = _out_of_view(cameras, points, dt)
    best = int(np.argmin(np.abs(out_s - want_s) + EXIT_COST_S * np.abs(exits - episodes) + penalty[finalists]))
    return cameras[best], float(out_s[best])


def _camera(spec: DatasetSpec, placement: dict) -> PinholeCamera:
    rng = placement.pop("rng")
    c = spec.cameras
    width, height = parse_resolution(c.resolution.draw(rng))
    fov = float(c.fov_deg.draw(rng)) if c.fov_deg is not None else None
    fx = float(c.focal_px.draw(rng)) if c.focal_px is not None else None
    distortion = ()
    if c.distortion is not None:
        distortion = tuple(float(getattr(c.distortion, k).draw(rng)) for k in ("k1", "k2", "p1", "p2", "k3"))
    fps, latency = float(c.fps.draw(rng)), float(c.latency_s.draw(rng))
    # drawn last (constants draw nothing), so specs without them keep their draws
    aspect = float(c.aspect_ratio.draw(rng))
    offset = (float(c.principal_offset_px.draw(rng)), float(c.principal_offset_px.draw(rng)))
    intrinsics = {"fov_deg": fov}
    if fx is not None or aspect != 1.0 or offset != (0.0, 0.0):
        fx = fx if fx is not None else width / (2 * math.tan(math.radians(fov) / 2))
        intrinsics = {"fov_deg": None, "fx": fx, "fy": fx * aspect,
                      "cx": (width - 1) / 2 + offset[0], "cy": (height - 1) / 2 + offset[1]}
    return PinholeCamera(width=width, height=height, position_m=placement["position_m"],
                         look_at_m=placement["aim_m"], distortion=distortion, fps=fps, latency_s=latency,
                         name="camera", roll_deg=placement["roll_deg"], **intrinsics)


def _footprint_radius(item) -> float:
    if isinstance(item, Pillar):
        return item.radius_m
    if isinstance(item, Wall):
        return 0.5 * float(np.hypot(*(np.subtract(item.end_xy, item.start_xy)))) + item.thickness_m
    return 0.5 * float(np.hypot(item.size_m[0], item.size_m[1]))


def _centres(item) -> np.ndarray:
    """(n, 2) floor centres an occluder occupies (a panel: along its way)."""
    if isinstance(item, Pillar):
        return np.array([item.center_xy])
    if isinstance(item, Wall):
        return np.array([np.add(item.start_xy, item.end_xy) / 2])
    if isinstance(item, Box):
        return np.array([item.center_m[:2]])
    return np.linspace(item.start_m, item.end_m, 9)[:, :2]


def _occluder(kind: str, o, rng, at_xy: np.ndarray, across: float, duration_s: float, k: int):
    """One occluder of `kind` centred at `at_xy`, its width across the direction `across` (rad)."""
    width, depth, height = (float(o.width_m.draw(rng)), float(o.depth_m.draw(rng)), float(o.height_m.draw(rng)))
    yaw = math.degrees(across)
    x, y = float(at_xy[0]), float(at_xy[1])
    if kind == "box":
        return Box(center_m=(x, y, height / 2), size_m=(width, depth, height), yaw_deg=yaw, name=f"box{k}")
    if kind == "wall":
        d = 0.5 * width * np.array([math.cos(across), math.sin(across)])
        return Wall(start_xy=(x - float(d[0]), y - float(d[1])), end_xy=(x + float(d[0]), y + float(d[1])),
                    height_m=height, thickness_m=0.12,
                    name=f"wall{k}")
    if kind == "pillar":
        return Pillar(center_xy=(x, y), radius_m=float(o.pillar_radius_m.draw(rng)), height_m=2.5, name=f"pillar{k}")
    # a panel sliding in across the line of sight, from one side, once in the session
    side = 1.0 if rng.random() < 0.5 else -1.0
    shift = side * (width + 0.8) * np.array([math.cos(across), math.sin(across)])
    t0 = float(rng.uniform(0.0, max(duration_s * 0.7, 1e-3)))
    t1 = min(t0 + float(rng.uniform(0.5, 2.0)), duration_s)
    return MovingPanel(size_m=(width, 0.05, height), start_m=(x + float(shift[0]), y + float(shift[1]), height / 2),
                       end_m=(x, y, height / 2), t_start_s=t0, t_end_s=max(t1, t0), yaw_deg=yaw, name=f"panel{k}")


def _scene(spec: DatasetSpec, split: str, index: int, motion: Motion, camera: PinholeCamera) -> Scene:
    rng = _rng(spec, split, index, "scene")
    s = spec.scenes
    o = s.occluders
    path = _path(motion)
    cam_xy = np.asarray(camera.position_m[:2], float)
    extent = float(np.linalg.norm(path.max(axis=0) - path.min(axis=0))) / 2
    centre = 0.5 * (path.min(axis=0) + path.max(axis=0))
    occluders = []
    for k in range(int(o.count.draw(rng))):
        kind = o.types.draw(rng)
        between = rng.random() < o.between_probability
        for _ in range(_OCCLUDER_TRIES):
            if between:  # on the line of sight to a random point of the path, part way from the camera
                target = path[int(rng.integers(len(path)))]
                f = float(o.between_fraction.draw(rng))
                sight = target - cam_xy
                side = np.array([-sight[1], sight[0]]) / max(float(np.linalg.norm(sight)), 1e-9)
                at = cam_xy + f * sight + float(o.lateral_offset_m.draw(rng)) * side
            else:  # somewhere around the path
                a = float(rng.uniform(0, 2 * np.pi))
                r = extent + float(rng.uniform(1.0, 4.0))
                at = centre + r * np.array([math.cos(a), math.sin(a)])
                sight = at - cam_xy
            across = math.atan2(sight[1], sight[0]) + math.pi / 2
            item = _occluder(kind, o, rng, at, across, motion.duration_s, k)
            centres = _centres(item)
            gap_path = np.min(np.linalg.norm(path[None] - centres[:, None], axis=2)) - _footprint_radius(item)
            gap_cam = np.min(np.linalg.norm(centres - cam_xy, axis=1)) - _footprint_radius(item)
            if gap_path >= o.clearance_m and gap_cam >= 0.3 \
                    and occluder_around(Scene(occluders=(item,), cameras=()), camera.position_m) is None:
                occluders.append(item)
                break
    level = float(s.lights.level.draw(rng))
    lights = (Light(schedule=((0.0, level),)) if level < 1.0 else Light(),)
    zones = []
    z = s.magnetic_zones
    for _ in range(int(z.count.draw(rng))):
        p = path[int(rng.integers(len(path)))]
        a = float(rng.uniform(0, 2 * np.pi))
        off = float(z.offset_m.draw(rng))
        zones.append(MagneticZone(center_m=(float(p[0] + off * math.cos(a)), float(p[1] + off * math.sin(a)),
                                            float(rng.uniform(0.3, 1.5))),
                                  radius_m=float(z.radius_m.draw(rng)), strength_ut=float(z.strength_ut.draw(rng)),
                                  direction_deg=float(rng.uniform(0.0, 360.0))))
    return Scene(occluders=tuple(occluders), lights=lights, magnetic_zones=tuple(zones), cameras=(camera,),
                 name=f"{spec.name}_{split}_{index}")


# ---- sensors and faults -------------------------------------------------------------------------

def _sensors(spec: DatasetSpec, split: str, index: int) -> dict:
    rng = _rng(spec, split, index, "sensors")
    s = spec.sensors
    imu = scaled_imu_profile(s.imu.profile.draw(rng), float(s.imu.noise_scale.draw(rng)),
                             float(s.imu.bias_scale.draw(rng)))
    base = detector_profile(s.detector.profile.draw(rng))
    detector = base.with_(jitter_frac=base.jitter_frac * float(s.detector.jitter_scale.draw(rng)))
    return {"imu": imu, "imu_mode": s.imu_mode.draw(rng),
            "use_magnetometer": bool(rng.random() < s.magnetometer_probability),
            "detector": detector, "visibility": s.visibility.draw(rng),
            "straps": "random" if rng.random() < s.random_straps_probability else None}


def _faults(spec: DatasetSpec, split: str, index: int, duration_s: float, scene: Scene) -> tuple[Fault, ...]:
    rng = _rng(spec, split, index, "faults")
    n_panels = sum(isinstance(o, MovingPanel) for o in scene.occluders)
    n_zones = len(scene.magnetic_zones)
    faults = []
    for key, kind in FAULT_KEYS.items():  # fixed order: each kind's draws come after the last's
        episode = getattr(spec.faults, key)
        if episode is None:
            continue
        n = int(rng.poisson(episode.rate_per_min * duration_s / 60.0))
        for _ in range(n):
            start = round(float(rng.uniform(0.0, duration_s)), 4)
            duration = round(float(episode.duration_s.draw(rng)), 4)
            params = {}
            for name, dist in episode.params.items():
                if name == "gyro_dps":
                    params[name] = tuple(float(dist.draw(rng)) for _ in range(3))
                else:
                    value = dist.draw(rng)
                    params[name] = float(value) if isinstance(value, float) else value
            if kind == "occluder":
                if not n_panels:
                    continue
                params["panel"] = int(rng.integers(n_panels))
            if kind == "magnetic":
                if not n_zones:
                    continue
                params["zone"] = int(rng.integers(n_zones))
            faults.append(Fault(kind=kind, start_s=start, duration_s=duration, params=params))
    return tuple(faults)


# ---- the session --------------------------------------------------------------------------------

def sample_session(spec: DatasetSpec, split: str, index: int) -> tuple[SessionSpec, Motion]:
    """Session `index` of `split`, and its Motion (== session.motion.build(session.body), built
    once here because the camera and the scene are placed around the subject's path)."""
    _check_index(spec, split, index)
    body = _body(spec, split, index)
    motion_spec, motion = _build_motion(spec, split, index, body)
    placement = camera_placement(spec, split, index, motion)
    camera = _camera(spec, placement)
    leave = leave_view_request(spec, split, index)
    if leave:
        want_s = min(sum(leave), MAX_LEAVE_FRACTION * motion.duration_s)
        camera, _ = leave_view_camera(spec, split, index, motion, camera, placement, want_s, len(leave))
    scene = _scene(spec, split, index, motion, camera)
    sensors = _sensors(spec, split, index)
    faults = _faults(spec, split, index, motion.duration_s, scene)
    seed = int(_rng(spec, split, index, "session_seed").integers(0, 2 ** 31 - 1))
    session = SessionSpec(motion=motion_spec, body=body, scene=scene, faults=faults, seed=seed, **sensors)
    return session, motion


def session_spec(spec: DatasetSpec, split: str, index: int) -> SessionSpec:
    """The SessionSpec of session `index` of `split`: a pure function of (spec, split, index)."""
    return sample_session(spec, split, index)[0]
