"""The fast paths of the session pipeline give the same numbers as the straightforward ones they
replace: the replay's sensor pass against `mj_inverse`, the camera's batched ray casting against
classifying and shading one exposure at a time, and the compiled-scene cache against compiling."""

from __future__ import annotations

import mujoco
import numpy as np

from sim.body.anatomy import NUM_LANDMARKS
from sim.body.humanoid import qpos_from_pose
from sim.body.skeleton import BodyShape, Skeleton
from sim.capture import replay
from sim.capture.replay import Replayer
from sim.capture.session import _ray_chunk
from sim.motions.procedural.library import make_clip
from sim.sensors.labels import OUT_OF_VIEW, VISIBLE
from sim.sensors.visibility import RayVisibility
from sim.world.camera import PinholeCamera
from sim.world.scene import (Box, Light, MovingPanel, RayShading, Scene, build_scene, build_scene_cached,
                             clear_model_cache)

CAMERA = PinholeCamera(position_m=(0.5, -4.0, 1.4), look_at_m=(0.5, 0.0, 0.9), name="cam")
SCENE = Scene(occluders=(Box(center_m=(0.3, -1.5, 0.4), size_m=(0.5, 0.4, 0.8), name="crate"),
                         MovingPanel(size_m=(0.8, 0.05, 1.8), start_m=(-2.0, -1.0, 0.9), end_m=(1.0, -1.0, 0.9),
                                     t_start_s=0.2, t_end_s=1.0, name="door")),
              lights=(Light(schedule=((0.0, 1.0), (0.6, 0.2), (1.2, 1.0))),
                      Light(position_m=(2.0, -2.0, 2.5), directional=False, name="lamp")),
              cameras=(CAMERA,), name="speed_paths")


def test_sensor_pass_matches_mj_inverse(monkeypatch):
    motion = make_clip("jog", seed=1, duration_s=2.0)
    fast = Replayer(skeleton=Skeleton(motion.shape)).replay(motion)
    monkeypatch.setattr(replay, "_sensors_only", lambda model: False)  # mj_inverse for everything
    slow = Replayer(skeleton=Skeleton(motion.shape)).replay(motion)
    for name in slow.streams:
        assert np.asarray(fast.streams[name]).tobytes() == np.asarray(slow.streams[name]).tobytes(), name


def test_batched_ray_camera_matches_one_exposure_at_a_time():
    motion = make_clip("walk", seed=2, duration_s=2.0)
    sm = build_scene(SCENE, Skeleton(motion.shape))
    h = sm.humanoid
    qpos = qpos_from_pose(h, motion.root_pos_m, motion.local_quats[:, 0], motion.local_quats)
    times = np.arange(motion.num_frames) / motion.fps
    data = mujoco.MjData(sm.model)
    ray, shading = RayVisibility(sm, CAMERA), RayShading(sm, CAMERA)
    want_status, want_scene = [], []
    for k, t in enumerate(times):  # the plain path: pose, classify, cast, one exposure at a time
        sm.pose(data, qpos[k], t, light_scale=np.float64(1.0))  # a numpy float, as the session gives it
        lm = data.site_xpos[h.landmark_site_ids].copy()
        status, by_scene = ray.classify(data, lm)
        want_status.append(status)
        want_scene.append(by_scene)
        inside = status != OUT_OF_VIEW
        shading.cast(data, CAMERA.project(lm)[0][inside] if inside.any() else None)
    want_bright = shading.shade()
    mocap, levels = sm.schedule(times)
    F = len(times)
    px, status = np.zeros((F, NUM_LANDMARKS, 2)), np.zeros((F, NUM_LANDMARKS), np.int8)
    by_scene, bright = np.zeros((F, NUM_LANDMARKS), bool), np.zeros(F)
    _ray_chunk(sm, CAMERA, RayVisibility(sm, CAMERA), RayShading(sm, CAMERA),
               lambda i, q, lights=True: sm.pose_scheduled(data, q, mocap[i], levels[i] if lights else None),
               0, qpos, levels, data, px, status, by_scene, bright)
    assert np.array_equal(status, np.array(want_status)) and np.array_equal(by_scene, np.array(want_scene))
    assert (status == VISIBLE).any() and by_scene.any()  # the crate and the door hide something
    assert np.array_equal(bright, want_bright) and np.ptp(bright) > 0.05  # the light dims


def test_cached_scene_is_a_private_copy():
    clear_model_cache()
    shape = BodyShape(height_m=1.65)
    first, second = build_scene_cached(SCENE, Skeleton(shape)), build_scene_cached(SCENE, Skeleton(shape))
    assert first.model is not second.model
    first.model.site_pos[:] += 1.0  # a session moves sites and dims lights on its own copy
    fresh = build_scene(SCENE, Skeleton(shape))
    assert np.array_equal(second.model.site_pos, fresh.model.site_pos)
    assert np.array_equal(build_scene_cached(SCENE, Skeleton(shape)).model.site_pos, fresh.model.site_pos)
    assert second.model.nbody == fresh.model.nbody and np.array_equal(second.model.geom_size, fresh.model.geom_size)
    clear_model_cache()
