"""A pinhole camera in the OpenCV convention: x right, y down, z along the optical axis; pixel (0, 0)
is the centre of the top-left pixel. Projection (with optional lens distortion) goes through
`cv2.projectPoints`; the same camera is added to the MuJoCo scene for rendering, with its
intrinsics mapped onto MuJoCo's camera attributes so rendered pixels and projected points agree.
MuJoCo renders a pinhole image; with distortion it renders a pinhole canvas large enough for the
lens, and `lens_map` (cv2.remap maps) turns that into the distorted image the projection describes.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from sim.errors import ConfigError
from sim.frames import look_at_rotation

WORLD_UP = np.array([0.0, 0.0, 1.0])
MAX_CANVAS_PX = 4096  # largest pinhole render (a side) that the lens map may need
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
_LENS_GRID_PX = 4


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics from `fov_deg` (horizontal field of view, square pixels, centred principal point)
    or from explicit fx, fy, cx, cy (pixels). Placed at `position_m`, looking at `look_at_m`.
    `fps` and `latency_s` are the camera's own clock, independent of the IMUs'."""

    width: int = 640
    height: int = 480
    fov_deg: float | None = 60.0
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    position_m: tuple[float, float, float] = (4.0, 0.0, 1.2)
    look_at_m: tuple[float, float, float] = (0.0, 0.0, 1.0)
    distortion: tuple[float, ...] = ()  # OpenCV k1, k2, p1, p2[, k3]
    fps: float = 30.0
    latency_s: float = 0.0
    name: str = "camera"
    roll_deg: float = 0.0  # turn of the camera about its optical axis after the look-at (+: x towards y)


    def __post_init__(self) -> None:
        where = f"camera '{self.name}'"
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
                raise ConfigError(f"{where}: {name}={value!r} must be a whole number of pixels")
        for name in ("fov_deg", "fx", "fy", "cx", "cy", "fps", "latency_s", "roll_deg"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float, np.number))
                                      or not np.isfinite(value)):
                raise ConfigError(f"{where}: {name}={value!r} must be a finite number")
        for name in ("position_m", "look_at_m"):
            value = getattr(self, name)
            try:
                ok = np.shape(value) == (3,) and np.isfinite(np.asarray(value, float)).all()
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise ConfigError(f"{where}: {name}={value!r} must be 3 finite numbers (x, y, z in m)")
        try:
            distortion_ok = np.asarray(self.distortion, float).ndim == 1
        except (TypeError, ValueError):
            distortion_ok = False
        if not distortion_ok:
            raise ConfigError(f"{where}: distortion={self.distortion!r} must be OpenCV coefficients "
                              "(k1, k2, p1, p2[, k3])")
        if not (16 <= self.width <= 4096 and 16 <= self.height <= 4096):
            raise ConfigError(f"{where}: resolution {self.width}x{self.height} is outside 16..4096 pixels")
        explicit = [self.fx, self.fy, self.cx, self.cy]
        if any(v is not None for v in explicit):
            if any(v is None for v in explicit):
                raise ConfigError(f"{where}: give all of fx, fy, cx, cy, or fov_deg alone")
            if not (self.fx > 0 and self.fy > 0):
                raise ConfigError(f"{where}: focal lengths fx={self.fx}, fy={self.fy} must be positive")
            if not (-0.5 <= self.cx <= self.width - 0.5 and -0.5 <= self.cy <= self.height - 0.5):
                raise ConfigError(f"{where}: principal point cx={self.cx}, cy={self.cy} is outside the "
                                  f"{self.width}x{self.height} image")
            fov = np.degrees(2 * np.arctan(self.width / (2 * self.fx)))
        else:
            if self.fov_deg is None:
                raise ConfigError(f"{where}: give fov_deg or fx, fy, cx, cy")
            fov = self.fov_deg
        if not (10.0 <= fov <= 150.0):
            raise ConfigError(f"{where}: horizontal field of view {fov:.1f} deg is outside [10, 150]")
        if len(self.distortion) not in (0, 4, 5) or not np.all(np.isfinite(self.distortion)):
            raise ConfigError(f"{where}: distortion needs 4 or 5 OpenCV coefficients (k1, k2, p1, p2[, k3])")
        if not (1.0 <= self.fps <= 240.0):
            raise ConfigError(f"{where}: frame rate {self.fps} Hz is outside [1, 240]")
        if not (0.0 <= self.latency_s <= 1.0):
            raise ConfigError(f"{where}: latency {self.latency_s} s is outside [0, 1]")
        if not (-180.0 <= self.roll_deg <= 180.0):
            raise ConfigError(f"{where}: roll_deg={self.roll_deg} is outside [-180, 180]")
        view = np.asarray(self.look_at_m, float) - np.asarray(self.position_m, float)
        if np.linalg.norm(view) < 1e-6:
            raise ConfigError(f"{where}: look_at_m equals position_m")
        if np.linalg.norm(np.cross(view / np.linalg.norm(view), WORLD_UP)) < 1e-3:
            raise ConfigError(f"{where}: looking straight up or down is not supported (roll undefined)")

    @cached_property
    def K(self) -> np.ndarray:
        if self.fx is not None:
            fx, fy, cx, cy = self.fx, self.fy, self.cx, self.cy
        else:
            fx = fy = self.width / (2 * np.tan(np.radians(self.fov_deg) / 2))
            cx, cy = (self.width - 1) / 2, (self.height - 1) / 2
        return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])

    @cached_property
    def rotation_cam_to_world(self) -> np.ndarray:
        """Columns: the camera's x (right), y (down), z (forward) axes in the world: the look-at frame
        (x level) turned by `roll_deg` about z."""
        R = look_at_rotation(np.asarray(self.look_at_m, float) - np.asarray(self.position_m, float), WORLD_UP)
        if self.roll_deg == 0.0:
            return R
        c, s = np.cos(np.radians(self.roll_deg)), np.sin(np.radians(self.roll_deg))
        return R @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    @cached_property
    def _extrinsics(self):
        """OpenCV's world-to-camera rotation vector and translation, and the distortion array."""
        R = self.rotation_cam_to_world.T
        rvec, _ = cv2.Rodrigues(R)
        tvec = -R @ np.asarray(self.position_m, float)
        return rvec, tvec, (np.asarray(self.distortion, float) if self.distortion else None)

    def world_to_camera(self, points_w: np.ndarray) -> np.ndarray:
        """(..., 3) world points in the camera frame."""
        return (np.asarray(points_w, float) - np.asarray(self.position_m)) @ self.rotation_cam_to_world

    def project(self, points_w: np.ndarray, distort: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (..., 2) and depth along the optical axis (...,) of world points. With
        distort=False the ideal pinhole (what MuJoCo renders before `lens_map` is applied)."""
        pts = np.asarray(points_w, float)
        flat = pts.reshape(-1, 3)
        rvec, tvec, dist = self._extrinsics
        dist = dist if distort else None
        uv, _ = cv2.projectPoints(flat.reshape(-1, 1, 3), rvec, tvec, self.K, dist)
        depth = self.world_to_camera(flat)[:, 2]
        return uv.reshape(*pts.shape[:-1], 2), depth.reshape(pts.shape[:-1])

    def in_image(self, uv: np.ndarray, depth: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        u, v = uv[..., 0], uv[..., 1]
        return ((depth > 0.05) & (u >= -0.5 + margin_px) & (u <= self.width - 0.5 - margin_px)
                & (v >= -0.5 + margin_px) & (v <= self.height - 0.5 - margin_px))

    def pixel_rays_w(self, uv: np.ndarray) -> np.ndarray:
        """(N, 3) unit world directions of the rays through (distorted) pixels (N, 2)."""
        dist = self._extrinsics[2]
        uv = np.asarray(uv, float).reshape(-1, 2)
        if dist is None:
            xy = (uv - self.K[:2, 2]) / self.K[[0, 1], [0, 1]]
        else:
            xy = cv2.undistortPoints(uv.reshape(-1, 1, 2), self.K, dist, criteria=_UNDISTORT_CRITERIA).reshape(-1, 2)
        rays = np.concatenate([xy, np.ones((len(xy), 1))], axis=1) @ self.rotation_cam_to_world.T
        return rays / np.linalg.norm(rays, axis=1, keepdims=True)

    @cached_property
    def _lens_grid(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Where the rays of a coarse pixel grid land on the pinhole plane, in pixels of this
        camera's K: (grid u, grid v, (len(v), len(u), 2)); None without distortion. The lens map is
        smooth, so interpolating this grid bilinearly (`_lens_samples`) leaves under 0.02 px."""
        if not self.distortion:
            return None
        where = f"camera '{self.name}'"
        step = _LENS_GRID_PX
        gu = np.arange(0, self.width - 1 + step, step, dtype=float)
        gv = np.arange(0, self.height - 1 + step, step, dtype=float)
        u, v = np.meshgrid(gu, gv)
        grid = np.stack([u.ravel(), v.ravel()], axis=1)
        dist = self._extrinsics[2]
        xy = cv2.undistortPoints(grid.reshape(-1, 1, 2), self.K, dist, criteria=_UNDISTORT_CRITERIA).reshape(-1, 2)
        # The lens model must be invertible over the image: distorting the found rays gives the pixels back.
        back, _ = cv2.projectPoints(np.concatenate([xy, np.ones((len(xy), 1))], 1).reshape(-1, 1, 3),
                                    np.zeros(3), np.zeros(3), self.K, dist)
        error_px = float(np.abs(back.reshape(-1, 2) - grid).max()) if np.isfinite(xy).all() else np.inf
        if error_px > 0.05:
            raise ConfigError(f"{where}: distortion {tuple(self.distortion)} does not invert over the "
                              f"{self.width}x{self.height} image (round trip {error_px:.3g} px); it is too strong")
        return gu, gv, (xy * np.diag(self.K)[:2] + self.K[:2, 2]).reshape(len(gv), len(gu), 2)

    def _lens_samples(self, columns: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """The grid interpolated bilinearly at output pixels (rows x columns): (len(rows), len(columns), 2)
        float32. The same arithmetic for any subset, so a subset's values equal the full map's."""
        gu, gv, coarse = self._lens_grid
        fu, fv = columns / _LENS_GRID_PX, rows / _LENS_GRID_PX
        i, j = np.minimum(fu.astype(int), len(gu) - 2), np.minimum(fv.astype(int), len(gv) - 2)
        a, b = (fu - i)[None, :, None], (fv - j)[:, None, None]
        rows0, rows1 = coarse[j], coarse[j + 1]
        return ((1 - b) * ((1 - a) * rows0[:, i] + a * rows0[:, i + 1])
                + b * ((1 - a) * rows1[:, i] + a * rows1[:, i + 1])).astype(np.float32)

    @cached_property
    def _canvas(self) -> tuple[int, int, np.ndarray, np.ndarray]:
        """The pinhole image MuJoCo renders (it has no lens model): (width, height, K, offset (2,)
        float32 from this camera's pinhole pixels to the canvas's). Without distortion, the camera's
        own image. With it, the focal lengths are kept and the image is enlarged (or shrunk) to the
        box where the rays of all output pixels land, plus a 2-pixel margin for interpolation.

        The interpolated map is bilinear in each grid cell, so its extremes lie at cell corners:
        the grid columns and rows inside the image and its last column and row. Sampling only those
        gives the box of the full map exactly, without making the map (only rendering needs it)."""
        if not self.distortion:
            return self.width, self.height, self.K, np.zeros(2, np.float32)
        where = f"camera '{self.name}'"
        corners_u = np.union1d(np.arange(0, self.width, _LENS_GRID_PX), [self.width - 1]).astype(float)
        corners_v = np.union1d(np.arange(0, self.height, _LENS_GRID_PX), [self.height - 1]).astype(float)
        at_corners = self._lens_samples(corners_u, corners_v).reshape(-1, 2)
        lo = np.floor(at_corners.min(axis=0)) - 2
        hi = np.ceil(at_corners.max(axis=0)) + 2
        cw, ch = int(hi[0] - lo[0]) + 1, int(hi[1] - lo[1]) + 1
        if max(cw, ch) > MAX_CANVAS_PX:
            raise ConfigError(f"{where}: distortion {tuple(self.distortion)} needs a {cw}x{ch} pinhole render "
                              f"(more than {MAX_CANVAS_PX} pixels a side); it is too strong for this field of view")
        K = self.K.copy()
        K[0, 2] -= lo[0]
        K[1, 2] -= lo[1]
        return cw, ch, K, lo.astype(np.float32)

    @property
    def render_size(self) -> tuple[int, int]:
        """(width, height) of the pinhole image rendered before the lens is applied."""
        return self._canvas[0], self._canvas[1]

    @cached_property
    def lens_map(self) -> tuple[np.ndarray, np.ndarray] | None:
        """cv2.remap maps (H, W) float32 from the rendered pinhole image to this camera's image: for
        each output pixel, where to sample the canvas; None without distortion."""
        if not self.distortion:
            return None
        full = self._lens_samples(np.arange(self.width, dtype=float), np.arange(self.height, dtype=float))
        full = full - self._canvas[3]
        return np.ascontiguousarray(full[..., 0]), np.ascontiguousarray(full[..., 1])

    def mjcf_attributes(self) -> dict:
        """Attributes of an equivalent MuJoCo <camera> (MuJoCo looks along -z with y up), for the
        pinhole canvas of `render_size` (the camera's own image when there is no distortion).

        MuJoCo's principal point is an offset from the image centre with both axes flipped, and
        its pixel i spans [i, i+1), so OpenCV's (cx, cy) maps to W/2 - (cx + 1/2), H/2 - (cy + 1/2)."""
        R = self.rotation_cam_to_world
        x_mj, y_mj = R[:, 0], -R[:, 1]
        width, height, K = self._canvas[:3]
        fmt = lambda v: " ".join(f"{float(a):.9g}" for a in np.ravel(v))  # noqa: E731
        return {
            "pos": fmt(self.position_m),
            "xyaxes": fmt(np.concatenate([x_mj, y_mj])),
            "resolution": fmt([width, height]),
            "sensorsize": fmt([width * 1e-5, height * 1e-5]),
            "focalpixel": fmt([K[0, 0], K[1, 1]]),
            "principalpixel": fmt([width / 2 - (K[0, 2] + 0.5), height / 2 - (K[1, 2] + 0.5)]),
        }

    def describe(self) -> dict:
        """Intrinsics and extrinsics for a recording's metadata."""
        return {"name": self.name, "width": self.width, "height": self.height, "K": self.K.tolist(),
                "distortion": list(self.distortion), "position_m": list(self.position_m),
                "rotation_cam_to_world": self.rotation_cam_to_world.tolist(), "fps": self.fps,
                "latency_s": self.latency_s, "convention": "OpenCV: x right, y down, z forward"}

