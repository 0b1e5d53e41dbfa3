"""Which of the 33 landmarks a camera sees, decided two ways.

- Rendering (the reference): MuJoCo's segmentation buffer, off-screen; a landmark counts as seen
  where the pixel it projects to shows its own body part (its body or the parent body it is
  jointed to, since joint landmarks sit inside both).
- Ray casting (the fast path): `mj_multiRay` from the camera centre to each landmark; seen if the
  first geom hit belongs to its own body part, or nothing is hit before the landmark.

Landmarks projecting outside the image, or behind the camera, are out of view. Face landmarks on
the far side of the head (the camera sees the back of the head, or its other side) are occluded by
the person's own head, although the pixel/ray does hit their own body part; both methods apply the
same back-facing test so they agree on it. Each method also says which occluded landmarks are
hidden by the scene (the first thing hit is not the person): the detector treats self-occlusion
and occlusion by an object differently (FACTS.md section 6: BlazePose flags self-occlusion poorly,
but reports nothing when the head is not visible).
"""

from __future__ import annotations

import cv2
import mujoco
import numpy as np

from sim.body import anatomy
from sim.world.camera import PinholeCamera
from sim.body.humanoid import qpos_from_pose
from sim.sensors.labels import FACE, OCCLUDED, OUT_OF_VIEW, PHASES, VISIBLE  # noqa: F401 (re-exported)
from sim.world.scene import SceneModel
from sim.body.skeleton import JOINT_INDEX, PARENTS


def owner_bodies(scene_model: SceneModel) -> np.ndarray:
    """(33, 2) MuJoCo body ids of each landmark's body and its parent."""
    h = scene_model.humanoid
    skel = h.skeleton
    out = []
    for site in anatomy.landmark_sites(skel):
        j = JOINT_INDEX[site.body]
        out.append([h.body_ids[j], h.body_ids[max(PARENTS[j], 0)]])
    return np.array(out)


class _Person:
    """What both methods need to tell self-occlusion from occlusion by the scene."""

    def __init__(self, scene_model: SceneModel, camera: PinholeCamera):
        h, model = scene_model.humanoid, scene_model.model
        self.owners = owner_bodies(scene_model)
        self.is_person = np.zeros(model.nbody + 1, bool)  # by body id; the last entry stands for -1 (none)
        self.is_person[np.asarray(h.body_ids)] = True
        self.geom_body = model.geom_bodyid
        self.head_geom = int(np.flatnonzero(model.geom_bodyid == h.body_ids[JOINT_INDEX["head"]])[0])
        self.eye = np.asarray(camera.position_m, float)

    def face_turned_away(self, data: mujoco.MjData, landmarks_w: np.ndarray) -> np.ndarray:
        """(33,) True for face landmarks on the far side of the head from the camera: the outward
        direction (head geom centre -> landmark) points away from the camera (a back-face test,
        exact for a convex head)."""
        return self.face_turned_away_at(data.geom_xpos[self.head_geom], landmarks_w)

    def face_turned_away_at(self, head_w: np.ndarray, landmarks_w: np.ndarray) -> np.ndarray:
        """`face_turned_away` from the head geom's centre (..., 3) and landmarks (..., 33, 3)."""
        out = np.zeros(landmarks_w.shape[:-1], bool)
        normal = landmarks_w[..., FACE, :] - head_w[..., None, :]
        out[..., FACE] = np.einsum("...ij,...ij->...i", normal, self.eye - landmarks_w[..., FACE, :]) < 0
        return out


class RayVisibility:
    """Visibility by ray casting; reuse one per scene and camera."""

    def __init__(self, scene_model: SceneModel, camera: PinholeCamera):
        self.sm, self.camera = scene_model, camera
        self.person = _Person(scene_model, camera)
        self.owners = self.person.owners
        self._geom_body = scene_model.model.geom_bodyid
        self._ids = np.full(anatomy.NUM_LANDMARKS, -1, dtype=np.int32)
        self._dist = np.zeros(anatomy.NUM_LANDMARKS)

    def status(self, data: mujoco.MjData, landmarks_w: np.ndarray) -> np.ndarray:
        """(33,) status for the current kinematic state (geom poses must be up to date)."""
        return self.classify(data, landmarks_w)[0]

    def classify(self, data: mujoco.MjData, landmarks_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(33,) status and (33,) bool 'occluded by the scene' (the first geom hit before the
        landmark is not the person's)."""
        uv, depth = self.camera.project(landmarks_w)
        inside = self.camera.in_image(uv, depth)
        origin = np.asarray(self.camera.position_m, float)
        vec = landmarks_w - origin
        length = np.linalg.norm(vec, axis=1)
        unit = vec / length[:, None]
        mujoco.mj_multiRay(self.sm.model, data, origin, unit.ravel(), None, 1, -1, self._ids, self._dist,
                           None, len(unit), float(length.max() + 1.0))
        hit_body = np.where(self._ids >= 0, self._geom_body[np.maximum(self._ids, 0)], -1)
        own = (hit_body[:, None] == self.owners).any(axis=1)
        clear = (self._ids < 0) | (self._dist >= length - 1e-3)
        seen = (own | clear) & ~self.person.face_turned_away(data, landmarks_w)
        status = np.where(inside, np.where(seen, VISIBLE, OCCLUDED), OUT_OF_VIEW).astype(np.int8)
        by_scene = inside & ~clear & (hit_body >= 0) & ~self.person.is_person[hit_body]
        return status, by_scene


    def rays(self, landmarks_w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(unit directions (..., 33, 3), distances (..., 33)) from the camera to landmarks, for
        `cast_into` (frames batched; `classify` computes the same one frame at a time)."""
        vec = landmarks_w - np.asarray(self.camera.position_m, float)
        length = np.linalg.norm(vec, axis=-1)
        return vec / length[..., None], length

    def cast_into(self, data: mujoco.MjData, unit: np.ndarray, length: np.ndarray, ids: np.ndarray,
                  dist: np.ndarray) -> None:
        """Cast one frame's landmark rays (`rays`) into the given rows (ids (33,) int32, dist
        (33,)), for `classify_cast`."""
        mujoco.mj_multiRay(self.sm.model, data, np.asarray(self.camera.position_m, float), unit.ravel(), None, 1,
                           -1, ids, dist, None, len(unit), float(length.max() + 1.0))

    def classify_cast(self, landmarks_w: np.ndarray, head_w: np.ndarray, uv: np.ndarray, depth: np.ndarray,
                      length: np.ndarray, ids: np.ndarray, dist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """`classify` of many frames at once from their casts (`cast_into`): landmarks (F, 33, 3),
        the head geom's centre (F, 3), their pixels and depths (`camera.project`), ray lengths,
        hit geoms and distances (F, 33). Same result as `classify` frame by frame."""
        inside = self.camera.in_image(uv, depth)
        hit_body = np.where(ids >= 0, self._geom_body[np.maximum(ids, 0)], -1)
        own = (hit_body[..., None] == self.owners).any(axis=-1)
        clear = (ids < 0) | (dist >= length - 1e-3)
        seen = (own | clear) & ~self.person.face_turned_away_at(head_w, landmarks_w)
        status = np.where(inside, np.where(seen, VISIBLE, OCCLUDED), OUT_OF_VIEW).astype(np.int8)
        by_scene = inside & ~clear & (hit_body >= 0) & ~self.person.is_person[hit_body]
        return status, by_scene


class RenderVisibility:
    """Visibility from the segmentation buffer, plus the RGB frame (for brightness and video)."""

    def __init__(self, scene_model: SceneModel, camera: PinholeCamera):
        self.sm, self.camera = scene_model, camera
        self.person = _Person(scene_model, camera)
        self.owners = self.person.owners
        width, height = camera.render_size  # the pinhole canvas; the lens map makes the camera's image
        self.renderer = mujoco.Renderer(scene_model.model, height, width)
        self._lens = camera.lens_map
        if self._lens is not None:  # nearest-neighbour indices for the segmentation ids
            self._seg_index = (np.clip(np.rint(self._lens[1]), 0, height - 1).astype(np.intp),
                               np.clip(np.rint(self._lens[0]), 0, width - 1).astype(np.intp))
        self.option = mujoco.MjvOption()
        self.option.sitegroup[:] = 0  # sites are markers, not surfaces
        self._geom_body = scene_model.model.geom_bodyid

    def segmentation(self, data: mujoco.MjData) -> np.ndarray:
        self.renderer.enable_segmentation_rendering()
        self.renderer.update_scene(data, camera=self.camera.name, scene_option=self.option)
        seg = self.renderer.render()
        self.renderer.disable_segmentation_rendering()
        return seg if self._lens is None else seg[self._seg_index]

    def rgb(self, data: mujoco.MjData) -> np.ndarray:
        """(H, W, 3) uint8 image as the camera sees it (through its lens, when it has distortion)."""
        self.renderer.update_scene(data, camera=self.camera.name, scene_option=self.option)
        img = self.renderer.render()
        if self._lens is None:
            return img
        return cv2.remap(img, self._lens[0], self._lens[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def status(self, data: mujoco.MjData, landmarks_w: np.ndarray, seg: np.ndarray | None = None) -> np.ndarray:
        return self.classify(data, landmarks_w, seg)[0]

    def classify(self, data: mujoco.MjData, landmarks_w: np.ndarray, seg: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """(33,) status and (33,) bool 'occluded by the scene' (the pixel shows a scene geom)."""
        seg = self.segmentation(data) if seg is None else seg
        uv, depth = self.camera.project(landmarks_w)  # the segmentation went through the same lens
        inside = self.camera.in_image(uv, depth)
        px = np.clip(np.rint(uv).astype(int), 0, [self.camera.width - 1, self.camera.height - 1])
        obj = seg[px[:, 1], px[:, 0], 0]
        kind = seg[px[:, 1], px[:, 0], 1]
        is_geom = (kind == mujoco.mjtObj.mjOBJ_GEOM) & (obj >= 0)
        body = np.where(is_geom, self._geom_body[np.maximum(obj, 0)], -1)
        own = (body[:, None] == self.owners).any(axis=1)
        seen = own & ~self.person.face_turned_away(data, landmarks_w)
        status = np.where(inside, np.where(seen, VISIBLE, OCCLUDED), OUT_OF_VIEW).astype(np.int8)
        by_scene = inside & (body >= 0) & ~self.person.is_person[body]
        return status, by_scene

    def close(self) -> None:
        self.renderer.close()


def brightness(rgb: np.ndarray, uv: np.ndarray | None = None) -> float:
    """Mean luminance 0..1 of the frame, or of the box around the given pixels when there are any."""
    img = rgb
    if uv is not None and len(uv):
        lo = np.clip(np.floor(uv.min(axis=0)).astype(int), 0, [rgb.shape[1] - 1, rgb.shape[0] - 1])
        hi = np.clip(np.ceil(uv.max(axis=0)).astype(int) + 1, 1, [rgb.shape[1], rgb.shape[0]])
        if (hi > lo).all():
            img = rgb[lo[1]:hi[1], lo[0]:hi[0]]
    lum = 0.299 * img[..., 0] + 0.587 * img[..., 1] + 0.114 * img[..., 2]
    return float(lum.mean() / 255.0)


def both_methods(scene_model: SceneModel, camera: PinholeCamera, motion, every: int = 1
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Landmark status by ray casting and by rendering over a motion (every n-th frame), for
    comparing the two: returns (ray (N, 33), render (N, 33))."""
    h = scene_model.humanoid
    data = mujoco.MjData(scene_model.model)
    qpos = qpos_from_pose(h, motion.root_pos_m, motion.local_quats[:, 0], motion.local_quats)
    ray, ren = RayVisibility(scene_model, camera), RenderVisibility(scene_model, camera)
    a, b = [], []
    for k in range(0, motion.num_frames, every):
        scene_model.pose(data, qpos[k], k / motion.fps)
        lm = data.site_xpos[h.landmark_site_ids].copy()
        a.append(ray.status(data, lm))
        b.append(ren.status(data, lm))
    ren.close()
    return np.array(a), np.array(b)
