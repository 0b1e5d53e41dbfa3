"""Scenes around the humanoid: floor, walls, occluders (static, or a panel moving in on a schedule),
lights with an intensity schedule, magnetic disturbance zones, and the cameras that watch.

A `Scene` is a plain description; `build_scene` compiles it with the humanoid into one MuJoCo
model (through `dm_control.mjcf`) and returns the indices that the visibility and rendering code
need. Shadows are off (they dominate software-rendering cost).
"""

from __future__ import annotations

import copy
from collections import OrderedDict
from dataclasses import dataclass, replace

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from sim.world.camera import PinholeCamera
from sim.errors import ConfigError
from sim.frames import yaw_quat
from sim.body.humanoid import Humanoid, build_arena, build_world
from sim.world.magnetic import MagneticZone
from sim.body.skeleton import Skeleton

OCCLUDER_GROUP = 1
_OCCLUDER_RGBA = "0.35 0.45 0.6 1"
CAMERA_CLEARANCE_M = 0.05  # a camera closer than this to an occluder's surface counts as inside it


def _numbers(where: str, name: str, value, n: int | None = None, positive: bool = False) -> np.ndarray:
    """`value` as a finite float array of `n` values (a scalar for n=None), or a ConfigError naming it."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}: {name}={value!r} is not {'a number' if n is None else f'{n} numbers'}") from None
    if (n is None and arr.ndim != 0) or (n is not None and arr.shape != (n,)):
        raise ConfigError(f"{where}: {name}={value!r} needs {'one number' if n is None else f'{n} numbers'}")
    if not np.isfinite(arr).all():
        raise ConfigError(f"{where}: {name}={value!r} must be finite")
    if positive and not (arr > 0).all():
        raise ConfigError(f"{where}: {name}={value!r} must be positive (a size in m)")
    return arr


@dataclass(frozen=True)
class Box:
    """A static box: centre (m), full size (m), yaw (deg)."""

    center_m: tuple[float, float, float]
    size_m: tuple[float, float, float]
    yaw_deg: float = 0.0
    name: str = "box"

    def __post_init__(self) -> None:
        where = f"box '{self.name}'"
        _numbers(where, "center_m", self.center_m, 3)
        _numbers(where, "size_m", self.size_m, 3, positive=True)
        _numbers(where, "yaw_deg", self.yaw_deg)


@dataclass(frozen=True)
class Wall:
    """A wall from `start_xy` to `end_xy` on the floor."""

    start_xy: tuple[float, float]
    end_xy: tuple[float, float]
    height_m: float = 2.5
    thickness_m: float = 0.12
    name: str = "wall"

    def __post_init__(self) -> None:
        where = f"wall '{self.name}'"
        a, b = _numbers(where, "start_xy", self.start_xy, 2), _numbers(where, "end_xy", self.end_xy, 2)
        _numbers(where, "height_m", self.height_m, positive=True)
        _numbers(where, "thickness_m", self.thickness_m, positive=True)
        if np.linalg.norm(b - a) < 1e-3:
            raise ConfigError(f"{where}: start and end coincide ({self.start_xy})")


@dataclass(frozen=True)
class Pillar:
    center_xy: tuple[float, float]
    radius_m: float = 0.2
    height_m: float = 2.5
    name: str = "pillar"

    def __post_init__(self) -> None:
        where = f"pillar '{self.name}'"
        _numbers(where, "center_xy", self.center_xy, 2)
        _numbers(where, "radius_m", self.radius_m, positive=True)
        _numbers(where, "height_m", self.height_m, positive=True)


@dataclass(frozen=True)
class MovingPanel:
    """A panel (full size w x h x thickness, m) sliding from `start_m` to `end_m` between times."""

    size_m: tuple[float, float, float]
    start_m: tuple[float, float, float]
    end_m: tuple[float, float, float]
    t_start_s: float
    t_end_s: float
    yaw_deg: float = 0.0
    name: str = "panel"

    def __post_init__(self) -> None:
        where = f"moving panel '{self.name}'"
        _numbers(where, "size_m", self.size_m, 3, positive=True)
        _numbers(where, "start_m", self.start_m, 3)
        _numbers(where, "end_m", self.end_m, 3)
        t0, t1 = _numbers(where, "t_start_s", self.t_start_s), _numbers(where, "t_end_s", self.t_end_s)
        _numbers(where, "yaw_deg", self.yaw_deg)
        if t0 < 0 or t1 < t0:
            raise ConfigError(f"{where}: t_start_s={self.t_start_s}, t_end_s={self.t_end_s}: need 0 <= start <= end")

    def position_at(self, t_s: np.ndarray) -> np.ndarray:
        u = np.clip((np.asarray(t_s, float) - self.t_start_s) / max(self.t_end_s - self.t_start_s, 1e-9), 0, 1)
        u = u * u * (3 - 2 * u)
        return np.asarray(self.start_m) + u[..., None] * (np.asarray(self.end_m) - np.asarray(self.start_m))


@dataclass(frozen=True)
class Light:
    """A light; `schedule` is ((t_s, level), ...) with level 0 (off) .. 1 (full), linear between."""

    position_m: tuple[float, float, float] = (0.0, 0.0, 4.0)
    direction: tuple[float, float, float] = (0.4, 0.3, -1.0)  # slanted, so vertical faces are lit
    schedule: tuple[tuple[float, float], ...] = ()
    directional: bool = True
    name: str = "light"

    def __post_init__(self) -> None:
        where = f"light '{self.name}'"
        _numbers(where, "position_m", self.position_m, 3)
        if np.linalg.norm(_numbers(where, "direction", self.direction, 3)) < 1e-9:
            raise ConfigError(f"{where}: direction {self.direction} is the zero vector")
        try:
            schedule = np.asarray(self.schedule, dtype=float).reshape(-1, 2) if len(self.schedule) else np.zeros((0, 2))
            if schedule.shape[0] != len(self.schedule):
                raise ValueError
        except (TypeError, ValueError):
            raise ConfigError(f"{where}: schedule {self.schedule!r} must be ((t_s, level), ...) pairs of "
                              "numbers") from None
        if not np.isfinite(schedule).all():
            raise ConfigError(f"{where}: schedule {self.schedule!r} has a value that is not finite")
        for t, level in schedule:
            if not (0.0 <= level <= 1.0):
                raise ConfigError(f"{where}: level {level} at {t} s is outside [0, 1]")
        if np.any(np.diff(schedule[:, 0]) < 0):  # equal times are a step
            raise ConfigError(f"{where}: schedule times {schedule[:, 0].tolist()} must be in increasing order")

    def level_at(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, float)
        if not self.schedule:
            return np.ones_like(t)
        times, levels = zip(*self.schedule)
        return np.interp(t, times, levels)


@dataclass(frozen=True)
class Scene:
    occluders: tuple = ()
    lights: tuple[Light, ...] = (Light(),)
    magnetic_zones: tuple[MagneticZone, ...] = ()
    cameras: tuple[PinholeCamera, ...] = (PinholeCamera(),)
    name: str = "scene"

    def __post_init__(self) -> None:
        where = f"scene '{self.name}'"
        for field_name, kinds, label in (("occluders", (Box, Wall, Pillar, MovingPanel), "occluder"),
                                         ("lights", (Light,), "light"),
                                         ("magnetic_zones", (MagneticZone,), "magnetic zone"),
                                         ("cameras", (PinholeCamera,), "camera")):
            items = getattr(self, field_name)
            if not isinstance(items, (tuple, list)):
                raise ConfigError(f"{where}: {field_name} must be a tuple of {label}s, not {items!r}")
            for item in items:
                if not isinstance(item, kinds):
                    raise ConfigError(f"{where}: unknown {label} {item!r}; use "
                                      f"{', '.join(k.__name__ for k in kinds)}")
        for field_name, items in (("camera", self.cameras), ("light", self.lights)):
            names = [c.name for c in items]
            if len(set(names)) != len(names):
                raise ConfigError(f"{where}: {field_name} names must be unique ({names})")


def _inside_box(point_m: np.ndarray, center_m, size_m, yaw_deg: float, margin_m: float) -> bool:
    """Whether the point is within `margin_m` of the box, or of any of several box centres (N, 3)
    of one size and yaw (a panel along its way)."""
    local = Rotation.from_euler("z", float(yaw_deg), degrees=True).inv().apply(np.asarray(point_m, float)
                                                                                - np.asarray(center_m, float))
    return bool(np.any(np.all(np.abs(local) <= np.asarray(size_m, float) / 2 + margin_m, axis=-1)))


def occluder_around(scene: Scene, point_m, margin_m: float = CAMERA_CLEARANCE_M) -> str | None:
    """The name of the first occluder that encloses `point_m` (within `margin_m` of its surface), a
    moving panel anywhere along its path; None if none does. A camera there would see only the
    inside of the occluder: the recording would be blind."""
    p = np.asarray(point_m, float)
    for item in scene.occluders:
        if isinstance(item, Box):
            hit = _inside_box(p, item.center_m, item.size_m, item.yaw_deg, margin_m)
        elif isinstance(item, Wall):
            a, b = np.asarray(item.start_xy, float), np.asarray(item.end_xy, float)
            c = np.append((a + b) / 2, item.height_m / 2)
            yaw = np.degrees(np.arctan2(*(b - a)[::-1]))
            hit = _inside_box(p, c, (np.linalg.norm(b - a), item.thickness_m, item.height_m), yaw, margin_m)
        elif isinstance(item, Pillar):
            hit = bool(np.linalg.norm(p[:2] - np.asarray(item.center_xy, float)) <= item.radius_m + margin_m
                       and -margin_m <= p[2] <= item.height_m + margin_m)
        else:  # a moving panel: anywhere on its way (its own schedule, or a fault sliding it to its end)
            path = np.linspace(0.0, 1.0, 51)[:, None]
            start, end = np.asarray(item.start_m, float), np.asarray(item.end_m, float)
            centres = start + path * (end - start)
            hit = _inside_box(p, centres, item.size_m, item.yaw_deg, margin_m)
        if hit:
            return item.name
    return None


@dataclass
class SceneModel:
    """A compiled scene: the humanoid world plus the scene's own indices."""

    scene: Scene
    humanoid: Humanoid
    occluder_geom_ids: np.ndarray
    panel_mocap_ids: np.ndarray  # one per MovingPanel, in scene order
    light_ids: np.ndarray
    camera_ids: dict[str, int]
    light_diffuse: np.ndarray  # (L, 3) full-intensity diffuse colour
    light_ambient: np.ndarray  # (L, 3) full-intensity ambient colour (room light bouncing around)

    @property
    def model(self) -> mujoco.MjModel:
        return self.humanoid.model

    def pose(self, data: mujoco.MjData, qpos: np.ndarray, t_s: float,
             panel_positions: dict[int, tuple] | None = None, light_scale: float = 1.0) -> None:
        """Put the world in its state at time t: body pose, panels (on their schedules unless
        `panel_positions` places some, by panel index), lights (their schedules times
        `light_scale`), then kinematics (mj_camlight too: cameras and lights are placed there,
        not in mj_kinematics)."""
        data.qpos[:] = qpos
        panels = [o for o in self.scene.occluders if isinstance(o, MovingPanel)]
        placed = panel_positions or {}
        for k, (panel, mocap) in enumerate(zip(panels, self.panel_mocap_ids)):
            data.mocap_pos[mocap] = placed[k] if k in placed else panel.position_at(np.array(t_s))
        for k, light in enumerate(self.scene.lights):
            self.dim_light(k, float(light.level_at(np.array(t_s))) * light_scale)
        mujoco.mj_kinematics(self.model, data)
        mujoco.mj_camlight(self.model, data)

    def schedule(self, times_s: np.ndarray, panel_positions: dict[int, np.ndarray] | None = None,
                 light_scale: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """What `pose` sets besides the body, at many times at once: (mocap positions (F, panels,
        3), light levels (F, lights)); `panel_positions` by panel index (F, 3) and `light_scale`
        (F,) as in `pose`. Same numbers as `pose` computes one time at a time."""
        t = np.asarray(times_s, float)
        panels = [o for o in self.scene.occluders if isinstance(o, MovingPanel)]
        placed = panel_positions or {}
        mocap = np.empty((len(t), len(panels), 3))
        for k, panel in enumerate(panels):
            mocap[:, k] = placed[k] if k in placed else panel.position_at(t)
        levels = np.empty((len(t), len(self.scene.lights)))
        for k, light in enumerate(self.scene.lights):
            levels[:, k] = light.level_at(t) * (1.0 if light_scale is None else light_scale)
        return mocap, levels

    def pose_scheduled(self, data: mujoco.MjData, qpos: np.ndarray, mocap_pos: np.ndarray,
                       light_levels: np.ndarray | None) -> None:
        """`pose` from one row of `schedule`: the per-frame path of long camera loops.
        `light_levels` None leaves the lights' intensities as they are (ray casting does not see
        them; `RayShading.shade_cast` takes the levels itself)."""
        model = self.humanoid.model
        data.qpos[:] = qpos
        if len(self.panel_mocap_ids):
            data.mocap_pos[self.panel_mocap_ids] = mocap_pos
        if light_levels is not None and len(self.light_ids):
            model.light_diffuse[self.light_ids] = self.light_diffuse * light_levels[:, None]
            model.light_ambient[self.light_ids] = self.light_ambient * light_levels[:, None]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)

    def dim_light(self, k: int, level: float) -> None:
        """Set light k to `level` (0..1) of its full intensity."""
        lid = self.light_ids[k]
        self.model.light_diffuse[lid] = self.light_diffuse[k] * level
        self.model.light_ambient[lid] = self.light_ambient[k] * level


class RayShading:
    """The camera image's mean luminance (0..1) over a pixel box, found by casting rays instead of
    rendering: the fast path's brightness, on the same scale as the rendered one.

    Each ray's pixel gets the renderer's lighting (MuJoCo's OpenGL model with shadows off):
    clamp(colour * sum over lights of (ambient + diffuse * max(0, n . l)), 0, 1) * texture, with the
    geom's colour (or its material's), its texture's mean colour, and the lights as `SceneModel.pose`
    left them (schedules and faults included); rays that hit nothing are black. Specular highlights
    are left out (under 1% of the luminance here)."""

    def __init__(self, scene_model: "SceneModel", camera: PinholeCamera, grid: int = 8):
        m = scene_model.model
        self.sm, self.camera, self.grid = scene_model, camera, grid
        colour = m.geom_rgba[:, :3].copy()
        texture = np.ones((m.ngeom, 3))
        default = np.all(np.isclose(m.geom_rgba, [0.5, 0.5, 0.5, 1.0]), axis=1)
        for g in np.flatnonzero(m.geom_matid >= 0):
            mat = m.geom_matid[g]
            if default[g]:  # MuJoCo: a geom's own rgba wins over its material's unless left at default
                colour[g] = m.mat_rgba[mat, :3]
            tex = m.mat_texid[mat, mujoco.mjtTextureRole.mjTEXROLE_RGB]
            if tex >= 0:
                n = m.tex_width[tex] * m.tex_height[tex] * m.tex_nchannel[tex]
                pixels = m.tex_data[m.tex_adr[tex]:m.tex_adr[tex] + n].reshape(-1, m.tex_nchannel[tex])
                texture[g] = pixels[:, :3].mean(axis=0) / 255.0
        self._colour, self._texture = colour, texture
        self._ids = np.zeros(grid * grid, np.int32)
        self._dist = np.zeros(grid * grid)
        self._normal = np.zeros(grid * grid * 3)
        self._luma = np.array([0.299, 0.587, 0.114])  # the weights of `sim.sensors.visibility.brightness`
        steps = (np.arange(grid) + 0.5) / grid  # sample points: the centres of a grid x grid tiling of the box
        self._unit_grid = np.stack(np.meshgrid(steps, steps), axis=-1).reshape(-1, 2)
        self._size = np.array([camera.width, camera.height], float)
        self._origin = np.asarray(camera.position_m, float)
        lights = np.asarray(scene_model.light_ids, int)
        self._lights = lights[m.light_active[lights] > 0]
        is_dir = m.light_type[self._lights] == mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        self._directional, self._local = self._lights[is_dir], self._lights[~is_dir]
        self._ambient, self._diffuse = m.light_ambient, m.light_diffuse  # views: dimming shows through
        self._data = self._xdir = self._xpos = None
        self._kept: list = []

    def cast(self, data: mujoco.MjData, uv: np.ndarray | None = None) -> None:
        """Cast the rays of one frame, over the box around pixels `uv` (N, 2) or the whole image,
        and keep what they hit and the lights' levels now; `shade` turns the frames kept into
        brightness (the lighting arithmetic runs once for all of them)."""
        if uv is not None and len(uv):  # the box of `sim.sensors.visibility.brightness`
            lo = np.minimum(np.maximum(np.floor(uv.min(axis=0)), 0), self._size - 1)
            hi = np.maximum(lo + 1, np.minimum(np.ceil(uv.max(axis=0)) + 1, self._size))
        else:
            lo, hi = np.zeros(2), self._size
        rays = self.camera.pixel_rays_w(lo - 0.5 + self._unit_grid * (hi - lo))
        mujoco.mj_multiRay(self.sm.model, data, self._origin, rays.ravel(), None, 1, -1, self._ids, self._dist,
                           self._normal, len(rays), 1e3)
        if data is not self._data:  # MuJoCo's array views are costly to fetch: keep them
            self._data, self._xdir, self._xpos = data, data.light_xdir, data.light_xpos
        self._kept.append((self._ids.copy(), self._normal.reshape(-1, 3).copy(),
                           self._origin + rays * self._dist[:, None] if len(self._local) else None,
                           self._ambient[self._lights].copy(), self._diffuse[self._lights].copy()))

    def box_rays(self, uv: np.ndarray, inside: np.ndarray) -> np.ndarray:
        """(F, R, 3) the rays `cast` sends for F frames at once: over the box around the pixels
        `uv` (F, N, 2) that are `inside` (F, N) the image, or the whole image where none is."""
        seen = inside.any(axis=1)
        umin = np.where(inside[..., None], uv, np.inf).min(axis=1)
        umax = np.where(inside[..., None], uv, -np.inf).max(axis=1)
        lo = np.minimum(np.maximum(np.floor(umin), 0), self._size - 1)
        hi = np.maximum(lo + 1, np.minimum(np.ceil(umax) + 1, self._size))
        lo[~seen], hi[~seen] = 0.0, self._size
        pixels = lo[:, None] - 0.5 + self._unit_grid[None] * (hi - lo)[:, None]
        return self.camera.pixel_rays_w(pixels.reshape(-1, 2)).reshape(len(uv), -1, 3)

    def cast_into(self, data: mujoco.MjData, rays: np.ndarray, ids: np.ndarray, dist: np.ndarray,
                  normal: np.ndarray) -> None:
        """Cast one frame's `rays` (R, 3) into the given rows (ids (R,) int32, dist (R,), normal
        (3R,)), for `shade_cast`; the batched form of `cast`."""
        mujoco.mj_multiRay(self.sm.model, data, self._origin, rays.ravel(), None, 1, -1, ids, dist, normal,
                           len(rays), 1e3)
        if data is not self._data:
            self._data, self._xdir, self._xpos = data, data.light_xdir, data.light_xpos

    def shade_cast(self, rays: np.ndarray, ids: np.ndarray, dist: np.ndarray, normal: np.ndarray,
                   light_levels: np.ndarray) -> np.ndarray:
        """(F,) mean luminance of frames cast by `cast_into` (rays (F, R, 3), ids (F, R), dist
        (F, R), normal (F, R, 3)), the scene's lights at `light_levels` (F, lights) of full (the
        levels `SceneModel.schedule` gives)."""
        active = np.array([int(np.flatnonzero(self.sm.light_ids == lid)[0]) for lid in self._lights], int)
        levels = light_levels[:, active, None]
        # as the session's `SceneModel.pose` dimmed them (a float64 level times the float32 colour,
        # stored in the model's float32)
        ambient = (self.sm.light_ambient[active] * levels).astype(self._ambient.dtype)
        diffuse = (self.sm.light_diffuse[active] * levels).astype(self._diffuse.dtype)
        points = self._origin + rays * dist[..., None] if len(self._local) else None
        return self._shade(ids, normal, points, ambient, diffuse)

    def shade(self) -> np.ndarray:
        """(frames,) mean luminance 0..1 of the frames cast since the last call."""
        if not self._kept:
            return np.zeros(0)
        ids, normal, points, ambient, diffuse = zip(*self._kept)
        self._kept = []
        ids, normal = np.stack(ids), np.stack(normal)  # (F, R), (F, R, 3)
        ambient, diffuse = np.stack(ambient), np.stack(diffuse)  # (F, L, 3) as dimmed at each frame
        return self._shade(ids, normal, None if points[0] is None else np.stack(points), ambient, diffuse)

    def _shade(self, ids: np.ndarray, normal: np.ndarray, points: np.ndarray | None, ambient: np.ndarray,
               diffuse: np.ndarray) -> np.ndarray:
        lights = self._lights
        light = np.zeros(normal.shape)
        for k, lid in enumerate(lights):
            if lid in self._directional:
                to_light = -self._xdir[lid]
                spot = np.ones(ids.shape)
            else:  # point and spot lights: attenuated with distance, spots within their cone
                m = self.sm.model
                to_light = self._xpos[lid] - points
                dist = np.linalg.norm(to_light, axis=-1)
                to_light = to_light / dist[..., None]
                a = m.light_attenuation[lid]
                spot = 1.0 / (a[0] + a[1] * dist + a[2] * dist ** 2)
                if m.light_type[lid] == mujoco.mjtLightType.mjLIGHT_SPOT:
                    cos = -to_light @ self._xdir[lid]
                    cone = cos >= np.cos(np.radians(m.light_cutoff[lid]))
                    spot = spot * np.where(cone, np.maximum(cos, 0.0) ** m.light_exponent[lid], 0.0)
            lambert = np.maximum(np.sum(normal * to_light, axis=-1), 0.0) * spot
            light += spot[..., None] * ambient[:, None, k] + lambert[..., None] * diffuse[:, None, k]
        geom = np.maximum(ids, 0)
        rgb = np.minimum(self._colour[geom] * light, 1.0) * self._texture[geom]
        return np.where(ids >= 0, rgb @ self._luma, 0.0).mean(axis=1)  # rays that hit nothing: black

    def brightness(self, data: mujoco.MjData, uv: np.ndarray | None = None) -> float:
        """Mean luminance 0..1 of one frame (the box around `uv`, or the whole image)."""
        self.cast(data, uv)
        return float(self.shade()[-1])


def _quat_yaw(deg: float) -> str:
    """MJCF "w x y z" attribute of a turn by `deg` about world Z (`sim.frames.yaw_quat`)."""
    return " ".join(f"{v:.9g}" for v in yaw_quat(np.radians(deg)))


def build_scene(scene: Scene, skeleton: Skeleton | None = None) -> SceneModel:
    arena = build_arena()
    arena.find("light", "sun").remove()  # the scene's own lights are all the light there is
    arena.visual.headlight.ambient = "0 0 0"
    arena.visual.headlight.diffuse = "0 0 0"
    arena.visual.headlight.specular = "0 0 0"
    wb = arena.worldbody
    for i, item in enumerate(scene.occluders):
        name = f"{item.name}{i}"
        common = dict(contype=0, conaffinity=0, group=OCCLUDER_GROUP, rgba=_OCCLUDER_RGBA)
        if isinstance(item, Box):
            wb.add("geom", name=name, type="box", pos=" ".join(map(str, item.center_m)),
                   size=" ".join(str(s / 2) for s in item.size_m), quat=_quat_yaw(item.yaw_deg), **common)
        elif isinstance(item, Wall):
            a, b = np.array(item.start_xy, float), np.array(item.end_xy, float)
            length = float(np.linalg.norm(b - a))
            if length < 1e-3:
                raise ConfigError(f"wall '{item.name}': start and end coincide")
            yaw = np.degrees(np.arctan2(*(b - a)[::-1]))
            c = (a + b) / 2
            wb.add("geom", name=name, type="box", pos=f"{c[0]} {c[1]} {item.height_m / 2}",
                   size=f"{length / 2} {item.thickness_m / 2} {item.height_m / 2}", quat=_quat_yaw(yaw), **common)
        elif isinstance(item, Pillar):
            wb.add("geom", name=name, type="cylinder",
                   pos=f"{item.center_xy[0]} {item.center_xy[1]} {item.height_m / 2}",
                   size=f"{item.radius_m} {item.height_m / 2}", **common)
        elif isinstance(item, MovingPanel):
            body = wb.add("body", name=name, mocap="true", pos=" ".join(map(str, item.start_m)),
                          quat=_quat_yaw(item.yaw_deg))
            body.add("geom", name=f"{name}_geom", type="box", size=" ".join(str(s / 2) for s in item.size_m),
                     **common)
        else:
            raise ConfigError(f"scene '{scene.name}': unknown occluder {item!r}")
    for light in scene.lights:
        wb.add("light", name=light.name, pos=" ".join(map(str, light.position_m)),
               dir=" ".join(map(str, light.direction)), directional=str(light.directional).lower(),
               castshadow="false", diffuse="0.7 0.7 0.7", ambient="0.3 0.3 0.3")
    for cam in scene.cameras:
        wb.add("camera", name=cam.name, **cam.mjcf_attributes())
    # The off-screen framebuffer must hold the largest render (a distorted camera renders a larger canvas).
    sizes = np.array([cam.render_size for cam in scene.cameras] or [(640, 480)])
    arena.visual.__getattr__("global").offwidth = max(640, int(sizes[:, 0].max()))
    arena.visual.__getattr__("global").offheight = max(480, int(sizes[:, 1].max()))
    h = build_world(skeleton, arena)
    m = h.model

    def ids(kind, names):
        return np.array([mujoco.mj_name2id(m, kind, n) for n in names], dtype=int)

    occ_names = [f"{o.name}{i}" + ("_geom" if isinstance(o, MovingPanel) else "")
                 for i, o in enumerate(scene.occluders)]
    panel_bodies = ids(mujoco.mjtObj.mjOBJ_BODY,
                       [f"{o.name}{i}" for i, o in enumerate(scene.occluders) if isinstance(o, MovingPanel)])
    light_ids = ids(mujoco.mjtObj.mjOBJ_LIGHT, [light.name for light in scene.lights])
    return SceneModel(
        scene=scene, humanoid=h, occluder_geom_ids=ids(mujoco.mjtObj.mjOBJ_GEOM, occ_names),
        panel_mocap_ids=np.array([m.body_mocapid[b] for b in panel_bodies], dtype=int),
        light_ids=light_ids,
        camera_ids={c.name: int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, c.name)) for c in scene.cameras},
        light_diffuse=m.light_diffuse[light_ids].copy() if len(light_ids) else np.zeros((0, 3)),
        light_ambient=m.light_ambient[light_ids].copy() if len(light_ids) else np.zeros((0, 3)),
    )


# Compiled scenes kept by `build_scene_cached`, most recently used last.
MODEL_CACHE_SIZE = 8
_MODEL_CACHE: OrderedDict[tuple, SceneModel] = OrderedDict()


def build_scene_cached(scene: Scene, skeleton: Skeleton | None = None, build=None) -> SceneModel:
    """`build_scene`, reusing the compilation of an earlier call with an equal scene and body
    shape (the two things the compiled model depends on; straps are placed on the model
    afterwards). Compiling costs ~45 ms, about 10% of simulating a 20 s session, which a worker
    that runs many sessions of one subject or scene need not pay each time. Every call gets its
    own copy of the MjModel (a session changes site poses and light levels on it), so a cached
    model is never seen by a caller; the index arrays are shared and read-only. Keeps the
    `MODEL_CACHE_SIZE` most recently used; a scene that cannot be hashed is compiled afresh.
    `build`: what compiles on a miss (default `build_scene`)."""
    build = build or build_scene
    skeleton = skeleton or Skeleton()
    key = (scene, skeleton.shape)
    try:
        hash(key)
    except TypeError:  # e.g. occluders given as a list
        return build(scene, skeleton)
    cached = _MODEL_CACHE.get(key)
    if cached is None:
        cached = build(scene, skeleton)
        _MODEL_CACHE[key] = cached
        while len(_MODEL_CACHE) > MODEL_CACHE_SIZE:
            _MODEL_CACHE.popitem(last=False)
    else:
        _MODEL_CACHE.move_to_end(key)
    model = copy.copy(cached.model)  # mj_copyModel: an independent model
    return replace(cached, humanoid=replace(cached.humanoid, model=model),
                   light_diffuse=cached.light_diffuse.copy(), light_ambient=cached.light_ambient.copy())


def clear_model_cache() -> None:
    """Forget the compiled scenes of `build_scene_cached`."""
    _MODEL_CACHE.clear()
