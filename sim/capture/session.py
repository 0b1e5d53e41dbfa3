"""A simulated capture session: a motion in a scene, watched by a camera and felt by six IMUs, with
the sensors' errors and a fault schedule applied. Produces one Recording.

    setup = SensorSetup(scene=Scene(...), imu="xsens", detector="mediapipe")
    recording = simulate(make_clip("walk", seed=1), setup, seed=1)

Data flows one way: motion -> kinematic replay (ideal signals, ground truth) -> IMU error model
-> camera frames (visibility by ray casting or rendering) -> detector model -> Recording.

The camera runs on its own clock: exposures at k / fps exactly, whatever the IMU rate, with the pose
interpolated between simulation frames (slerp of joint rotations, linear root).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from sim.body.anatomy import (IMU_NAMES, NUM_LANDMARKS, StrapPlacement, check_straps, imu_sites, place_straps,
                         random_straps)
from sim.world.camera import PinholeCamera
from sim.sensors.detector import DetectorProfile, detect, detector_profile
from sim.errors import ConfigError
from sim.capture.faults import Fault, activity, envelope
from sim.frames import quat_rotate, quat_to_matrix
from sim.body.humanoid import qpos_from_pose
from sim.sensors.imu_errors import ImuProfile, apply_imu_errors, profile
from sim.motions.motion import Motion
from sim.recordings.recording import Recording
from sim.recordings.writer import MemorySink, NpzWriter
from sim.capture.replay import CHUNK_FRAMES, Replayer
from sim.capture.seeds import component_seed, component_sequence
from sim.capture.spec import SessionSpec
from sim.world.scene import (CAMERA_CLEARANCE_M, MovingPanel, RayShading, Scene, SceneModel, build_scene,
                       build_scene_cached, occluder_around)
from sim.body.skeleton import Skeleton
from sim.sensors.labels import DARK_BELOW, FACE, OUT_OF_VIEW, PHASES, VISIBLE, head_in_sight
from sim.sensors.visibility import RayVisibility, RenderVisibility, brightness

# Long sessions run in pieces so that memory does not grow with their length (docs/RECORDING.md,
# "Long sessions"): the replay's ground truth REPLAY_CHUNK_FRAMES frames at a time (20 s at 60 Hz,
# about 100 MB of working arrays), the camera's poses CAMERA_CHUNK_FRAMES exposures at a time, each
# interpolated on a window of the motion POSE_MARGIN_FRAMES beyond the chunk.
REPLAY_CHUNK_FRAMES = CHUNK_FRAMES  # sim.capture.replay.CHUNK_FRAMES
CAMERA_CHUNK_FRAMES = 900
POSE_MARGIN_FRAMES = 40




@dataclass(frozen=True)
class SensorSetup:
    scene: Scene | None = None  # None: `default_scene` of the motion (a side-on camera)
    imu: str | ImuProfile = "xsens"
    imu_mode: str = "filter"  # or "parametric"
    use_magnetometer: bool = True
    detector: str | DetectorProfile = "mediapipe"
    visibility: str = "ray"  # or "render"
    faults: tuple[Fault, ...] = ()
    # Where the six sensors are strapped (IMU_NAMES order, or a dict by name); None: the nominal
    # sites; "random": drawn from the session seed by `sim.body.anatomy.random_straps`, the way real
    # users strap sensors.
    straps: tuple[StrapPlacement, ...] | dict[str, StrapPlacement] | str | None = None


def default_scene(motion: Motion, distance_m: float = 5.0) -> Scene:
    """A side-on camera looking at the middle of the motion's path, from `distance_m` away."""
    path = motion.root_pos_m[:, :2]
    middle = 0.5 * (path.min(axis=0) + path.max(axis=0))
    spread = path.max(axis=0) - path.min(axis=0)
    side = np.array([0.0, 1.0]) if spread[0] >= spread[1] else np.array([1.0, 0.0])
    eye = middle + side * (distance_m + 0.5 * float(spread @ side))
    camera = PinholeCamera(width=640, height=480, fov_deg=70.0, position_m=(float(eye[0]), float(eye[1]), 1.3),
                           look_at_m=(float(middle[0]), float(middle[1]), 0.9))
    return Scene(cameras=(camera,), name="side_view")


def _check(setup: SensorSetup, motion: Motion, seed: int = 0) -> None:
    """Everything that can be checked before anything is simulated."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed={seed!r}: give a whole number >= 0 (every random draw derives from it)")
    if not isinstance(setup.faults, (tuple, list)) or not all(isinstance(f, Fault) for f in setup.faults):
        raise ConfigError(f"faults={setup.faults!r}: give a tuple of sim.capture.faults.Fault")
    if not isinstance(setup.scene, Scene):
        raise ConfigError(f"scene={setup.scene!r}: give a sim.world.scene.Scene")
    profile(setup.imu)
    detector_profile(setup.detector)
    imu_sites(Skeleton(motion.shape), setup.straps)  # straps well formed and on their segments
    if setup.imu_mode not in ("filter", "parametric"):
        raise ConfigError(f"imu_mode '{setup.imu_mode}': use 'filter' or 'parametric'")
    if setup.visibility not in ("ray", "render"):
        raise ConfigError(f"visibility '{setup.visibility}': use 'ray' or 'render'")
    if not setup.scene.cameras:
        raise ConfigError(f"scene '{setup.scene.name}' has no camera")
    if len(setup.scene.cameras) > 1:  # one camera stream set per recording; never drop one silently
        raise ConfigError(f"scene '{setup.scene.name}': camera '{setup.scene.cameras[1].name}' is a second camera "
                          f"(cameras: {', '.join(c.name for c in setup.scene.cameras)}); a session records one "
                          f"camera: simulate each camera as its own session (same motion and seed)")
    panels = [o for o in setup.scene.occluders if isinstance(o, MovingPanel)]
    for fault in setup.faults:
        fault.validate(n_panels=len(panels), n_zones=len(setup.scene.magnetic_zones))
    for cam in setup.scene.cameras:  # a camera inside an occluder would record its inside only
        inside = occluder_around(setup.scene, cam.position_m)
        if inside is not None:
            raise ConfigError(f"camera '{cam.name}' at {cam.position_m} is inside occluder '{inside}' "
                              f"(or within {CAMERA_CLEARANCE_M} m of it, or on a panel's path)")
    cam = setup.scene.cameras[0]
    uv, depth = cam.project(motion.root_pos_m)
    if not cam.in_image(uv, depth).any():
        raise ConfigError(f"camera '{cam.name}' never sees the person: the pelvis is outside its view "
                          f"for the whole clip (position {cam.position_m}, looking at {cam.look_at_m})")


def simulate(motion: Motion | SessionSpec, setup: SensorSetup = SensorSetup(), seed: int = 0,
             video_path: str | None = None, out_path: str | os.PathLike | None = None,
             spec_motion: Motion | None = None) -> Recording:
    """One session: `simulate(motion, setup, seed)`, or `simulate(spec)` with a SessionSpec (which
    gives the sensors and the seed itself, and is stored in meta["spec"]; see `simulate_spec`,
    which `spec_motion` is passed to as its `motion`).

    Held in memory by default. With `out_path` (.npz) the session is streamed to that file as it is
    simulated (ground truth in chunks of `REPLAY_CHUNK_FRAMES`, the video frame by frame), so its
    memory does not grow with its length, and the Recording returned maps the file
    (`sim.recordings.writer.open_recording`). Same streams either way."""
    if isinstance(motion, SessionSpec):
        if setup != SensorSetup() or seed != 0:
            raise ConfigError("simulate(spec): a SessionSpec gives the sensors and the seed itself; "
                              "pass no setup or seed with it")
        return simulate_spec(motion, video_path, out_path, motion=spec_motion)
    if spec_motion is not None:
        raise ConfigError("simulate(motion, ...): spec_motion goes with a SessionSpec only")
    return _session(motion, setup, seed, video_path, out_path)


def _session(motion: Motion, setup: SensorSetup, seed: int, video_path: str | None,
             out_path: str | os.PathLike | None, extra_meta: dict | None = None) -> Recording:
    if setup.scene is None:
        setup = replace(setup, scene=default_scene(motion))
    if isinstance(setup.straps, str):
        if setup.straps != "random":
            raise ConfigError(f"straps '{setup.straps}': use 'random', None or StrapPlacement per IMU")
        setup = replace(setup, straps=random_straps(component_seed(seed, "straps")))
    _check(setup, motion, seed)
    scene = setup.scene
    camera = scene.cameras[0]
    sm = build_scene_cached(scene, Skeleton(motion.shape), build_scene)  # a copy: straps and lights change it
    straps = check_straps(setup.straps)
    place_straps(sm.model, sm.humanoid.imu_site_ids, sm.humanoid.skeleton, straps)
    replayer = Replayer(sm.humanoid)
    motion = replayer.prepare(motion)
    with (MemorySink() if out_path is None else NpzWriter(out_path)) as sink:
        # Ground truth and ideal signals, a chunk at a time; what the later stages need is small.
        needed = ("time_s", "imu_accel_ideal_mps2", "imu_gyro_ideal_radps", "imu_quat_ideal", "gt_imu_pos_m",
                  "gt_root_pos_m", "gt_root_quat")
        kept: dict[str, list[np.ndarray]] = {k: [] for k in needed}
        for _, _, chunk in replayer.replay_chunks(motion, REPLAY_CHUNK_FRAMES):
            for name, values in chunk.items():
                if name not in ("imu_orientation", "imu_free_accel_mps2"):  # the session reports its own
                    sink.put(name, values)
                if name in kept:
                    kept[name].append(values)
            del chunk
        ideal = {k: np.concatenate(v) for k, v in kept.items()}
        del kept
        meta = _imu_stage(sm, scene, setup, seed, motion, ideal, sink)
        for name, values in _camera(sm, camera, motion, ideal, setup, seed, video_path).items():
            sink.put(name, values)
        meta = dict(replayer.meta(motion), **meta)
        meta["seeds"] = dict(meta.get("seeds", {}), sensors=int(seed))
        meta["configuration"] = dict(
            meta["configuration"], imu_model=profile(setup.imu).name, imu_mode=setup.imu_mode,
            use_magnetometer=setup.use_magnetometer, detector=detector_profile(setup.detector).name,
            visibility=setup.visibility, scene=scene.name)
        meta["camera"] = camera.describe()
        meta["strap_placements"] = {n: s.describe() for n, s in zip(IMU_NAMES, straps)}
        meta["faults"] = [{"kind": f.kind, "start_s": f.start_s, "event": list(f.event) if f.event else None,
                           "duration_s": f.duration_s,
                           "params": {k: (list(v) if isinstance(v, (list, tuple, np.ndarray)) else v)
                                      for k, v in f.params.items()}}
                          for f in setup.faults]
        meta["phases"] = list(PHASES)
        meta.update(extra_meta or {})
        return sink.finish(meta)


def _imu_stage(sm: SceneModel, scene: Scene, setup: SensorSetup, seed: int, motion: Motion, ideal: dict,
               sink) -> dict:
    """The IMU error model over the whole session (its arrays are small: 6 sensors), with the
    scheduled faults on the IMUs and the magnetic field; its streams go to `sink`, its metadata is
    returned."""
    t_imu = ideal["time_s"]
    active_imu = activity(setup.faults, t_imu, t_imu, ideal["gt_root_pos_m"])
    T, S = len(t_imu), len(IMU_NAMES)
    dropout = np.zeros((T, S), bool)
    bias_steps = np.zeros((T, S, 3))
    zone_active = np.zeros((T, len(scene.magnetic_zones)))
    zone_faulted = np.zeros(len(scene.magnetic_zones), bool)
    for k, fault in enumerate(setup.faults):
        if fault.kind == "imu_dropout":
            dropout[:, IMU_NAMES.index(fault.params["sensor"])] |= active_imu[:, k]
        elif fault.kind == "bias_step":
            s = IMU_NAMES.index(fault.params["sensor"])
            bias_steps[:, s] += active_imu[:, k, None] * np.radians(np.asarray(fault.params["gyro_dps"], float))
        elif fault.kind == "magnetic":
            zone_active[:, fault.params["zone"]] = np.maximum(zone_active[:, fault.params["zone"]], active_imu[:, k])
            zone_faulted[fault.params["zone"]] = True
    zone_active[:, ~zone_faulted] = 1.0  # zones without a fault are always there
    imu = apply_imu_errors(ideal["imu_accel_ideal_mps2"], ideal["imu_gyro_ideal_radps"], ideal["imu_quat_ideal"],
                           ideal["gt_imu_pos_m"], motion.fps, setup.imu, setup.imu_mode,
                           seed=component_seed(seed, "imu"), use_magnetometer=setup.use_magnetometer,
                           magnetic_field_ut=sm.model.opt.magnetic.copy(), zones=scene.magnetic_zones,
                           zone_active=zone_active, gyro_bias_steps=bias_steps, dropout=dropout)
    for name, values in (("imu_accel_mps2", imu.accel_mps2), ("imu_gyro_radps", imu.gyro_radps),
                         ("imu_mag_ut", imu.mag_ut), ("imu_valid", imu.valid),
                         ("imu_gyro_bias_radps", imu.gyro_bias_radps), ("imu_orientation", imu.orientation),
                         ("imu_free_accel_mps2", imu.free_accel_mps2), ("fault_active", active_imu)):
        sink.put(name, values)
    return {"imu_global_to_world": imu.global_to_world.tolist(),
            "imu_misalignment": imu.misalignment.tolist(),
            "imu_time_offset_s": imu.time_offset_s.tolist(),  # each sensor's stream lags the truth by this
            "calibration_imu_global_to_camera": _calibration(setup.scene.cameras[0], imu).tolist(),
            "calibration_error_quat": imu.calibration_error.tolist()}  # ground truth of the calibration's error


def simulate_spec(spec: SessionSpec, video_path: str | None = None,
                  out_path: str | os.PathLike | None = None, motion: Motion | None = None) -> Recording:
    """The session `spec` describes, with the spec stored in meta["spec"] (its scene resolved, every
    parameter written out), so that `simulate(SessionSpec.from_dict(rec.meta["spec"]))` makes the
    same recording again. It runs from the spec's JSON form, so numbers have their field types
    whether the spec was built in Python or read from a file. `out_path`: see `simulate`.

    `motion`: the spec's motion, already built by the caller (a dataset sampler builds it to aim
    its camera), so it is not built twice. It must be `spec.motion.build(spec.body)` exactly; what
    can be checked without building it again is (`_check_spec_motion`): rate, body shape, where
    it came from (clip sequence and seed, or file) and, for a cut motion, its length; a motion
    that fails is refused with a ConfigError."""
    if not isinstance(spec, SessionSpec):
        raise ConfigError(f"simulate_spec: give a sim.capture.spec.SessionSpec, not {type(spec).__name__}")
    spec = SessionSpec.from_dict(spec.to_dict())
    if motion is None:
        motion = spec.motion.build(spec.body)
    else:
        _check_spec_motion(spec, motion)
    if spec.scene is None:
        spec = SessionSpec.from_dict(replace(spec, scene=default_scene(motion)).to_dict())
    setup = SensorSetup(scene=spec.scene, imu=spec.imu, imu_mode=spec.imu_mode, use_magnetometer=spec.use_magnetometer,
                        detector=spec.detector, visibility=spec.visibility, faults=spec.faults, straps=spec.straps)
    return _session(motion, setup, spec.seed, video_path, out_path, {"spec": spec.to_dict()})


def _check_spec_motion(spec: SessionSpec, motion: Motion) -> None:
    """Refuse a `motion` given to `simulate_spec` that is not its spec's motion, as far as that is
    seen without building it: its rate, body, provenance (`Motion.source`: the procedural
    sequence and seed, or the file) and, for a motion cut at end_s, its length."""
    want = spec.motion
    where = "simulate_spec(motion=...)"
    if not isinstance(motion, Motion):
        raise ConfigError(f"{where}: give a sim.motions.motion.Motion, not {type(motion).__name__}")
    if abs(motion.fps - want.fps) > 1e-9:
        raise ConfigError(f"{where}: motion '{motion.name}' is at {motion.fps} Hz, spec motion.fps is {want.fps}; "
                          f"give spec.motion.build(spec.body)")
    if motion.shape != spec.body:
        raise ConfigError(f"{where}: motion '{motion.name}' was made for {motion.shape}, spec body is {spec.body}")
    source = motion.source or {}
    if want.procedural is not None:
        from sim.motions.procedural.library import parse_sequence_items

        items = parse_sequence_items(want.procedural)
        plan = [{"clip": n, "duration_s": d} for n, d, _ in items]
        params = [{k: (v if isinstance(v, str) else float(v)) for k, v in p.items()} for _, _, p in items]
        same_params = source.get("params", [{}] * len(items)) == params
        if (source.get("kind") != "procedural" or source.get("sequence") != plan or source.get("seed") != want.seed
                or not same_params):
            raise ConfigError(f"{where}: motion '{motion.name}' (source {source.get('kind')}, seed "
                              f"{source.get('seed')}) is not the spec's motion (procedural '{want.procedural}', "
                              f"seed {want.seed}); give spec.motion.build(spec.body)")
    elif source.get("kind") == "procedural" or ("file" in source
                                                 and os.path.abspath(str(source["file"])) != os.path.abspath(want.file)):
        raise ConfigError(f"{where}: motion '{motion.name}' comes from file '{source.get('file')}', the spec's "
                          f"motion.file is '{want.file}'; give spec.motion.build(spec.body)")
    if want.end_s is not None:
        span_s = (motion.num_frames - 1) / motion.fps
        if span_s > want.end_s - want.start_s + 1.5 / want.fps:
            raise ConfigError(f"{where}: motion '{motion.name}' lasts {span_s:.3f} s, longer than the spec's cut "
                              f"[{want.start_s}, {want.end_s}] s; give spec.motion.build(spec.body)")


def _calibration(camera: PinholeCamera, imu) -> np.ndarray:
    """The rotation an estimator is given from the IMU global frame to the camera frame: the true
    one (world -> camera after the heading reset) with the calibration error applied. 3x3."""
    true = camera.rotation_cam_to_world.T @ quat_to_matrix(imu.global_to_world)
    return true @ quat_to_matrix(imu.calibration_error)


def _camera(sm: SceneModel, camera: PinholeCamera, motion: Motion, ideal: dict, setup: SensorSetup,
            seed: int, video_path: str | None) -> dict:
    """The camera streams. Frames are posed a chunk at a time (`_exposure_qpos`); the detector runs
    over the whole session (its arrays are small); the overlay video is a second pass that renders
    and encodes each frame as it goes, once the detections are known."""
    t_imu = ideal["time_s"]
    duration = float(t_imu[-1])
    # Exposures on the camera's own clock; the pose is interpolated between simulation frames.
    exposure = np.arange(0.0, duration + 1e-9, 1.0 / camera.fps)
    frame_of = np.clip(np.rint(exposure * motion.fps).astype(int), 0, len(t_imu) - 1)  # nearest IMU frame
    F = len(exposure)
    active = activity(setup.faults, exposure, t_imu, ideal["gt_root_pos_m"])
    rng = np.random.default_rng(component_sequence(seed, "frame_drops"))
    valid = np.ones(F, bool)
    forced_loss = np.zeros(F, bool)
    dropped = np.zeros(F, bool)  # frame_drops: missing frames; the detector's tracker is not reset
    for k, fault in enumerate(setup.faults):
        on = active[:, k]
        if fault.kind == "camera_off":
            valid &= ~on
        elif fault.kind == "frame_drops":
            dropped |= on & (rng.random(F) < fault.params["probability"])
            valid &= ~dropped
        elif fault.kind == "detection_loss":
            forced_loss |= on
    h = sm.humanoid
    data = mujoco.MjData(sm.model)
    mocap_pos, light_levels = scene_schedule(sm, setup.faults, exposure, t_imu, ideal["gt_root_pos_m"])

    def pose(i: int, qpos: np.ndarray, lights: bool = True) -> None:
        sm.pose_scheduled(data, qpos, mocap_pos[i], light_levels[i] if lights else None)

    ray = RayVisibility(sm, camera) if setup.visibility == "ray" else None
    shading = RayShading(sm, camera) if setup.visibility == "ray" else None
    renderer = RenderVisibility(sm, camera) if (setup.visibility == "render" or video_path) else None
    status = np.full((F, NUM_LANDMARKS), OUT_OF_VIEW, np.int8)
    scene_occluded = np.zeros((F, NUM_LANDMARKS), bool)  # occluded by the scene, not the person
    true_px = np.zeros((F, NUM_LANDMARKS, 2))
    bright = np.zeros(F)
    try:
        for i0, qpos in _exposure_qpos(h, motion, exposure):
            if ray is not None:
                _ray_chunk(sm, camera, ray, shading, pose, i0, qpos, light_levels, data,
                           true_px, status, scene_occluded, bright)
                continue
            for j in range(len(qpos)):
                i = i0 + j
                pose(i, qpos[j])
                lm = data.site_xpos[h.landmark_site_ids].copy()
                uv, _ = camera.project(lm)
                true_px[i] = uv
                status[i], scene_occluded[i] = renderer.classify(data, lm)
                inside = status[i] != OUT_OF_VIEW
                bright[i] = brightness(renderer.rgb(data), uv[inside] if inside.any() else None)
        facing_away = _facing_away(camera, ideal, frame_of)
        det = detect(true_px, status, facing_away, bright, camera.fps, (camera.width, camera.height),
                     setup.detector, seed=component_seed(seed, "detector"),
                     forced_loss=forced_loss | (~valid & ~dropped),  # camera_off restarts tracking
                     scene_occluded=scene_occluded, delivered=~dropped)
        phase = _phases(status, bright, head_in_sight(status, scene_occluded))
        keypoints = np.where(valid[:, None, None], det.keypoints_px, 0.0)
        conf = np.where(valid[:, None], det.confidence, 0.0)
        if video_path:  # rendered again and encoded frame by frame: no frame is kept
            from sim.capture.overlay import OverlayVideo

            with OverlayVideo(video_path, camera.fps, (camera.width, camera.height)) as video:
                for i0, qpos in _exposure_qpos(h, motion, exposure):
                    for j in range(len(qpos)):
                        pose(i0 + j, qpos[j])
                        video.add(renderer.rgb(data), keypoints[i0 + j], conf[i0 + j], phase[i0 + j], valid[i0 + j])
    finally:
        if renderer is not None:
            renderer.close()
    return {
        "cam_time_s": exposure, "cam_delivered_s": exposure + camera.latency_s, "cam_frame_valid": valid,
        "cam_keypoints_px": keypoints, "cam_confidence": conf, "cam_detected": det.detected & valid,
        "cam_true_px": true_px, "cam_landmark_status": status, "cam_phase": phase, "cam_brightness": bright,
        "cam_swapped": det.swapped & valid,
    }


def scene_schedule(sm: SceneModel, faults, exposure_s: np.ndarray, imu_time_s: np.ndarray,
                   pelvis_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Panel positions and light levels at each exposure: the panels' and lights' own schedules,
    with each `light` fault dimming every light (fading down and back up inside its window) and each
    `occluder` fault sliding its panel from its scheduled place to its end and back, by the fault's
    envelope (events read on the IMU clock). The session and a re-render of it (scenarios.video)
    both take the scene from here."""
    light_scale = np.ones(len(exposure_s))
    panel_shift: dict[int, np.ndarray] = {}
    for fault in faults:
        if fault.kind == "light":
            u = envelope(fault, exposure_s, imu_time_s, pelvis_m, fault.params.get("fade_s", 0.5))
            light_scale = np.minimum(light_scale, 1 - u * (1 - fault.params["level"]))
        elif fault.kind == "occluder":
            u = envelope(fault, exposure_s, imu_time_s, pelvis_m, fault.params.get("slide_s", 0.5))
            p = fault.params["panel"]
            panel_shift[p] = np.maximum(panel_shift.get(p, 0.0), u)
    panels = [o for o in sm.scene.occluders if isinstance(o, MovingPanel)]
    panel_at = {}
    for p, u in panel_shift.items():
        scheduled = panels[p].position_at(exposure_s)
        panel_at[p] = scheduled + u[:, None] * (np.asarray(panels[p].end_m) - scheduled)
    return sm.schedule(exposure_s, panel_at, light_scale)


def _ray_chunk(sm: SceneModel, camera: PinholeCamera, ray: RayVisibility, shading: RayShading, pose, i0: int,
               qpos: np.ndarray, light_levels: np.ndarray, data: mujoco.MjData, true_px: np.ndarray,
               status: np.ndarray, scene_occluded: np.ndarray, bright: np.ndarray) -> None:
    """The ray-cast camera streams of exposures i0.. (one `_exposure_qpos` chunk), written into
    the session's arrays. Only posing and casting run per exposure (the lights' levels go to the
    shading directly, so the model's lights are left as they are), in two sweeps: the first
    poses each exposure and reads its landmarks, then projections, ray directions and boxes are
    computed for the whole chunk; the second poses again and casts; classification and shading
    run on the whole chunk. The same numbers as `classify` and `cast` one exposure at a time."""
    n = len(qpos)
    at = slice(i0, i0 + n)
    landmark_ids, head_geom = sm.humanoid.landmark_site_ids, ray.person.head_geom
    site_xpos, geom_xpos = data.site_xpos, data.geom_xpos  # MuJoCo's array views are costly to fetch
    landmarks = np.empty((n, NUM_LANDMARKS, 3))
    head = np.empty((n, 3))
    for j in range(n):
        pose(i0 + j, qpos[j], lights=False)
        landmarks[j] = site_xpos[landmark_ids]
        head[j] = geom_xpos[head_geom]
    uv, depth = camera.project(landmarks)
    true_px[at] = uv
    unit, length = ray.rays(landmarks)
    rays = shading.box_rays(uv, camera.in_image(uv, depth))
    ids, dist = np.empty((n, NUM_LANDMARKS), np.int32), np.empty((n, NUM_LANDMARKS))
    shade_ids, shade_dist = np.empty(rays.shape[:2], np.int32), np.empty(rays.shape[:2])
    normal = np.empty((n, rays.shape[1] * 3))
    for j in range(n):
        pose(i0 + j, qpos[j], lights=False)
        ray.cast_into(data, unit[j], length[j], ids[j], dist[j])
        shading.cast_into(data, rays[j], shade_ids[j], shade_dist[j], normal[j])
    status[at], scene_occluded[at] = ray.classify_cast(landmarks, head, uv, depth, length, ids, dist)
    bright[at] = shading.shade_cast(rays, shade_ids, shade_dist, normal.reshape(rays.shape), light_levels[at])


def _exposure_qpos(h, motion: Motion, exposure: np.ndarray) -> Iterator[tuple[int, np.ndarray]]:
    """(first frame, qpos (n, nq)) of the humanoid at the exposure times, `CAMERA_CHUNK_FRAMES` at
    a time. Each chunk is interpolated (`Motion.pose_at`) on a window of the motion reaching
    `POSE_MARGIN_FRAMES` beyond it, not on the whole clip, so that a long session never fits a
    spline to all its frames at once; a cubic spline's dependence on a frame k knots away falls as
    0.27^k (2 - sqrt 3), so the margin leaves differences from a whole-clip fit at round-off. The
    windows depend only on the clip and the camera, so every run and storage mode gets the same
    poses."""
    T = motion.num_frames
    for i0 in range(0, len(exposure), CAMERA_CHUNK_FRAMES):
        times = exposure[i0:i0 + CAMERA_CHUNK_FRAMES]
        lo = max(int(np.floor(times[0] * motion.fps)) - POSE_MARGIN_FRAMES, 0)
        hi = min(int(np.ceil(times[-1] * motion.fps)) + POSE_MARGIN_FRAMES + 1, T)
        if lo == 0 and hi == T:
            root_pos, local_quats = motion.pose_at(times)
        else:
            window = motion.with_(local_quats=motion.local_quats[lo:hi], root_pos_m=motion.root_pos_m[lo:hi])
            root_pos, local_quats = window.pose_at(times - lo / motion.fps)
        yield i0, qpos_from_pose(h, root_pos, local_quats[:, 0], local_quats)


def _facing_away(camera: PinholeCamera, ideal: dict, frame_of: np.ndarray) -> np.ndarray:
    fwd = quat_rotate(ideal["gt_root_quat"][frame_of], np.array([1.0, 0.0, 0.0]))
    to_cam = np.asarray(camera.position_m) - ideal["gt_root_pos_m"][frame_of]
    return np.sum(fwd[:, :2] * to_cam[:, :2], axis=1) < 0


def _phases(status: np.ndarray, bright: np.ndarray, head_seen: np.ndarray) -> np.ndarray:
    """Per-frame phase (sim.sensors.labels.PHASES). The 11 face landmarks count as one part, the head, seen
    when `head_seen` (its face, or its back or side, sim.sensors.labels.head_in_sight): the far eye of a person
    seen side-on is hidden, but the person is in plain view."""
    body = status[:, FACE[-1] + 1:]
    head_in_view = (status[:, FACE] != OUT_OF_VIEW).any(axis=1)
    parts_in_view = (body != OUT_OF_VIEW).sum(axis=1) + head_in_view
    seen = ((body == VISIBLE).sum(axis=1) + (head_seen & head_in_view)) / np.maximum(parts_in_view, 1)
    phase = np.where(seen >= 0.9, 0, np.where(seen >= 0.3, 1, 2))
    phase = np.where(parts_in_view == 0, 3, phase)
    phase = np.where((bright < DARK_BELOW) & (phase != 3), 4, phase)
    return phase.astype(np.int8)

