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

from sim.body.skeleton import BodyShape
from sim.capture.faults import Fault
from sim.capture.spec import MotionSpec, SessionSpec
from sim.datasets.spec import (FAULT_KEYS, SPLITS, DatasetSpec, FileSource, ProceduralSource, family_clips,
                               parse_resolution, scaled_imu_profile, source_clips,
                               source_folder)
from sim.errors import ConfigError
from sim.frames import heading_of
from sim.motions.motion import Motion
from sim.sensors.detector import detector_profile
from sim.world.camera import PinholeCamera
from sim.world.magnetic import MagneticZone
from sim.world.scene import Box, Light, MovingPanel, Pillar, Scene, Wall, occluder_around

# Fixed component numbers of the per-session seed tree (new components take the next number; old
# ones are never renumbered, so adding one changes no other draws).
COMPONENTS = {"motion": 0, "frame_range": 1, "body": 2, "camera": 3, "scene": 4, "sensors": 5, "faults": 6,
              "session_seed": 7}
MIN_CLIP_S = 3.0  # shortest share of the session a clip that takes a duration gets (a gait needs two steps)
# Clips whose length is their own (transitions and jumps): they keep it.
NATURAL_LENGTH = ("sit_down", "stand_up", "jump", "jump_forward")
_CAMERA_TRIES = 20
_OCCLUDER_TRIES = 8
_PATH_POINTS = 64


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
    if isinstance(source, FileSource):
        clips = source_clips(source, split, m.split_fractions)
        rel = clips[int(rng.integers(len(clips)))]
        folder = source_folder(source)
        return {"source": k, "kind": "file", "file": str(folder / rel), "clip_id": f"file:{folder.name}/{rel}",
                "fps": fps,
                "session_s": session_s, "rig": source.rig, "lowpass_hz": source.lowpass_hz}
    n = int(source.clips_per_session.draw(rng))
    families = [source.families.draw(rng) for _ in range(n)]
    names = [name for family in families for name in family_clips(family)]
    shares = rng.uniform(0.5, 1.5, len(names))
    free = [i for i, name in enumerate(names) if name not in NATURAL_LENGTH]
    fixed_s = sum(_natural_s(name) for name in names if name in NATURAL_LENGTH)
    left = max(session_s - fixed_s, MIN_CLIP_S * len(free))
    parts = []
    for i, name in enumerate(names):
        if i in free:
            duration = max(MIN_CLIP_S, left * shares[i] / shares[free].sum())
            parts.append(f"{name} {duration:.3f} s")
        else:
            parts.append(name)
    seed = 3 * int(rng.integers(0, 2 ** 29)) + SPLITS.index(split)  # disjoint seed sets per split
    text = ", ".join(parts)
    return {"source": k, "kind": "procedural", "procedural": text, "seed": seed, "fps": fps,
            "session_s": session_s, "clip_id": f"procedural:{'+'.join(families)}:{seed}"}


def _natural_s(name: str) -> float:
    """Rough length of a clip that keeps its own (for sharing the session among the others)."""
    from sim.motions.procedural.clips import CLIPS

    return CLIPS[name].default_duration_s or 2.5


def motion_clip_id(spec: DatasetSpec, split: str, index: int) -> str:
    """The identity of the clip a session uses: "file:<folder>/<path relative to it>" or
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
    leave = spec.faults.leave_view
    leaving = leave is not None and rng.random() < leave.probability
    if leaving:  # aim at where the subject is early on; a subject who travels walks out of the view
        u = float(leave.aim_fraction.draw(rng))
        centre = motion.root_pos_m[int(round(u * (motion.num_frames - 1))), :2]
    else:  # the point of the path nearest the middle of its extent: the subject passes through the view centre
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
            "leave_view": leaving, "rng": rng}


def _camera(spec: DatasetSpec, placement: dict) -> PinholeCamera:
    rng = placement.pop("rng")
    c = spec.cameras
    width, height = parse_resolution(c.resolution.draw(rng))
    fov = float(c.fov_deg.draw(rng))
    distortion = ()
    if c.distortion is not None:
        distortion = tuple(float(getattr(c.distortion, k).draw(rng)) for k in ("k1", "k2", "p1", "p2", "k3"))
    return PinholeCamera(width=width, height=height, fov_deg=fov, position_m=placement["position_m"],
                         look_at_m=placement["aim_m"], distortion=distortion, fps=float(c.fps.draw(rng)),
                         latency_s=float(c.latency_s.draw(rng)), name="camera", roll_deg=placement["roll_deg"])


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
    scene = _scene(spec, split, index, motion, camera)
    sensors = _sensors(spec, split, index)
    faults = _faults(spec, split, index, motion.duration_s, scene)
    seed = int(_rng(spec, split, index, "session_seed").integers(0, 2 ** 31 - 1))
    session = SessionSpec(motion=motion_spec, body=body, scene=scene, faults=faults, seed=seed, **sensors)
    return session, motion


def session_spec(spec: DatasetSpec, split: str, index: int) -> SessionSpec:
    """The SessionSpec of session `index` of `split`: a pure function of (spec, split, index)."""
    return sample_session(spec, split, index)[0]
