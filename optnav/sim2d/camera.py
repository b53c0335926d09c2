"""Synthetic ZED2 left-sensor camera with a ground-truth path mask.

The ground is a world-frame texture drawn once per field tile and cached
(:mod:`optnav.sim2d.ground_texture`: soil, headland track, plant shadows, shadow bands, weeds,
canopy and path ids). A frame is its projection through the camera model's ground homography for the
current pose (camera model + chassis roll and pitch): one ``cv2.warpPerspective`` of the
colour and one of the path ids. What moves with the robot or changes per frame is applied on
top as array operations: the robot's own shadow (a small world raster warped the same way),
exposure, white balance, vignetting and sensor noise. Everything random
comes from ``seed``. :mod:`optnav.sim2d.camera_reference` is the per-frame renderer this one
replaced (≈ 7× slower), kept as the reference it is compared with.

The mask is the path between the two centre rows: the nearest row line on either side of
the optical axis's ground point, filled between the two row centrelines.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import cv2
import numpy as np

from optnav.messages import CameraFrame, TrueState
from optnav.models.camera import CameraConfig, CameraModel
from optnav.models.vehicle import VehicleParams
from optnav.sim2d.ground_texture import (
    ALPHA_ONE, COLOUR_SCALE, Appearance, FieldLook, GroundTexture, canopy_radius,
)

__all__ = ["Conditions", "SyntheticCamera", "canopy_radius", "make_camera"]

HAZE_RGB = (190.0, 200.0, 210.0)  # sky / beyond range (only at extreme attitudes)


@dataclass(frozen=True)
class Conditions:
    """Appearance of a frame (what the datasets vary and record as metadata)."""

    growth_days: float = 30.0  # cotton age → canopy radius
    plant_shadow: float = 0.35  # darkness of plant shadows (0 none … 1 black)
    robot_shadow: float = 0.0  # darkness of the robot's shadow
    band_shadow: float = 0.0  # darkness of large shadow bands across the field (trees, poles)
    sun_azimuth: float = 0.8  # world direction the sun is in [rad, CCW from east]
    sun_elevation: float = 0.9  # [rad]
    brightness: float = 1.0  # overall gain
    white_balance: tuple[float, float, float] = (1.0, 1.0, 1.0)  # RGB gains
    soil_tone: float = 0.0  # −1 dark/wet … +1 pale/dry
    weed_scale: float = 1.0  # weed size multiplier
    noise: float = 3.0  # sensor noise σ [grey levels]

    def as_dict(self) -> dict:
        d = self.__dict__.copy()
        d["white_balance"] = list(self.white_balance)
        return d


def _raster_to_world(res: float, origin: tuple[int, int]) -> np.ndarray:
    """Raster pixel (column, row) of a window whose (0, 0) is raster ``origin`` → world (x, y)."""
    return np.array([[res, 0.0, origin[0] * res], [0.0, res, origin[1] * res], [0.0, 0.0, 1.0]])


class SyntheticCamera:
    """Renders (image, mask) from the robot pose over a field (``Field`` or ``RowLayout``).

    ``render`` returns RGB uint8 (H, W, 3) and a bool (H, W) path mask at ``cfg.width`` ×
    ``cfg.height`` (or the ``width``/``height`` given here), same geometry as the sensor.
    ``raster_res`` [m/px] is the ground texture's resolution, ``max_range`` [m] how far from
    the camera the ground is drawn (beyond: haze).
    """

    def __init__(
        self,
        field,
        cfg: CameraConfig | None = None,
        seed: int = 0,
        conditions: Conditions | None = None,
        width: int | None = None,
        height: int | None = None,
        raster_res: float = 0.015,
        max_range: float = 8.0,
        robot_length: float = 1.0,
        robot_width: float = 0.6,
        robot_rear: float = 0.125,
    ):
        self.cfg = cfg or CameraConfig()
        self.rate_hz = float(self.cfg.rate_hz)
        self.latency = float(self.cfg.latency)
        self.model = CameraModel.from_config(self.cfg, width, height)
        self.field = field
        self.conditions = conditions or Conditions()
        self.seed = int(seed)
        self.raster_res = float(raster_res)
        self.max_range = float(max_range)
        self.robot_box = (robot_length, robot_width, robot_rear)
        rng = np.random.default_rng(seed)
        self.look = FieldLook.draw(field, rng)
        self.texture = GroundTexture(self.look, self.raster_res)  # shared by with_conditions copies
        self._band_phase = rng.uniform(0, 2 * np.pi, 3)
        self._band_dir = rng.uniform(0, 2 * np.pi)
        self._noise_rng = np.random.default_rng(rng.integers(2**31))
        H, W = self.model.height, self.model.width
        bank = rng.normal(0.0, 1.0, (H, W, 3)).astype(np.float32)
        self._noise_bank = np.tile(bank, (2, 2, 1))  # a window of it at a random offset = the bank rolled
        vy, vx = np.ogrid[-1 : 1 : H * 1j, -1 : 1 : W * 1j]
        self._vignette = (1.0 - 0.18 * (vx**2 + vy**2)).astype(np.float32)[..., None]
        self._gains: dict[tuple, np.ndarray] = {}
        u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
        self._pix = np.stack([u.ravel(), v.ravel(), np.ones(H * W)])  # (3, H·W) homogeneous pixel centres
        self._corners = np.array([[-0.5, W - 0.5, W - 0.5, -0.5], [-0.5, -0.5, H - 0.5, H - 0.5], [1.0, 1.0, 1.0, 1.0]])
        # False: frames carry the ground-truth mask only (image None), for a perception that reads the
        # mask alone (oracle, error model); the colour render is skipped. The mask is the same either way.
        self.images = True
        # True: the per-frame row query compiled (numba); False: the NumPy reference. The same rows.
        self.compiled = True

    # ------------------------------------------------------------------------------------
    def frame(self, truth: TrueState, conditions: Conditions | None = None) -> CameraFrame:
        args = (truth.x, truth.y, truth.yaw, truth.roll, truth.pitch, conditions)
        img, mask = self.render(*args) if self.images else (None, self.render_mask(*args))
        return CameraFrame(t=truth.t, image=img, mask=mask, pose=np.array([truth.x, truth.y, truth.yaw]))

    def world_homography(self, x: float, y: float, yaw: float, roll: float = 0.0, pitch: float = 0.0) -> np.ndarray:
        """3 × 3 homography world ground (x, y, 1) → image pixel (u, v, 1) for the robot pose."""
        c, s = math.cos(yaw), math.sin(yaw)
        world_to_robot = np.array([[c, s, -(c * x + s * y)], [-s, c, s * x - c * y], [0.0, 0.0, 1.0]])
        return self.model.ground_homography(roll, pitch) @ world_to_robot

    def centre_rows(self, x: float, y: float, yaw: float) -> tuple[int, int] | None:
        """(left, right) indices of the rows either side of the optical axis's ground point."""
        m = self.model
        reach = m.mount_x + m.mount_height * math.tan(m.tilt)
        p0 = np.array([x + reach * math.cos(yaw), y + reach * math.sin(yaw)])
        n = np.array([-math.sin(yaw), math.cos(yaw)])
        lines = self.look.lines
        if self.compiled:  # the same arithmetic in one compiled loop (optnav.sim2d.camera_kernels)
            from optnav.sim2d.camera_kernels import centre_rows

            il, ir = centre_rows(lines, float(p0[0]), float(p0[1]), float(n[0]), float(n[1]))
            return None if il < 0 or ir < 0 else (il, ir)
        d = lines - p0
        j = np.argmin(np.einsum("rmk,rmk->rm", d, d), axis=1)
        q = lines[np.arange(len(j)), j]
        off = (q - p0) @ n
        left = np.where(off > 0, off, np.inf)
        right = np.where(off <= 0, -off, np.inf)
        if not np.isfinite(left.min()) or not np.isfinite(right.min()):
            return None
        return int(np.argmin(left)), int(np.argmin(right))

    # ------------------------------------------------------------------------------------
    def _footprint(self, Hinv: np.ndarray, cam_xy: np.ndarray) -> tuple[tuple[float, float, float, float], bool]:
        """World box the image sees (within ``max_range`` of the camera), and whether every pixel
        sees ground in range (the footprint is the image corners' quadrilateral: convex, so its
        farthest point from the camera is a corner)."""
        g = Hinv @ self._corners
        r = self.max_range
        disk = (cam_xy[0] - r, cam_xy[1] - r, cam_xy[0] + r, cam_xy[1] + r)
        if np.all(g[2] > 0):
            xy = (g[:2] / g[2]).T
            inside = bool(np.all(np.hypot(*(xy - cam_xy).T) < r))
            lo, hi = xy.min(axis=0), xy.max(axis=0)
            box = (max(lo[0], disk[0]), max(lo[1], disk[1]), min(hi[0], disk[2]), min(hi[1], disk[3]))
            return box, inside
        return disk, False

    def _pixel_world(self, Hinv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every pixel's world ground point (x, y) (H, W) float32 and whether its ray hits the ground."""
        g = Hinv @ self._pix
        hit = g[2] > 1e-12
        w = np.where(hit, g[2], 1.0)
        shape = (self.model.height, self.model.width)
        return (g[0] / w).reshape(shape).astype(np.float32), (g[1] / w).reshape(shape).astype(np.float32), hit.reshape(shape)

    def _robot_shadow(self, x: float, y: float, yaw: float, c: Conditions, H: np.ndarray) -> np.ndarray:
        """(H, W) float32 in [0, 1]: the robot's and the camera mast's shadow, seen by the camera."""
        length, width, rear = self.robot_box
        tan_el = max(math.tan(c.sun_elevation), 0.15)
        sdir = -np.array([math.cos(c.sun_azimuth), math.sin(c.sun_azimuth)])
        rot = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
        box = np.array([[-rear, -width / 2], [length - rear, -width / 2], [length - rear, width / 2], [-rear, width / 2]])
        body = box @ rot.T + (x, y) + sdir * 0.6 / tan_el
        mx = self.model.mount_x
        m0 = np.array([[mx - 0.05, -0.04], [mx + 0.05, -0.04]]) @ rot.T + (x, y)
        mast = np.concatenate([m0, (m0 + sdir * self.model.mount_height / tan_el)[::-1]])
        res, pad = self.raster_res, 4  # pad [px]: the blur's reach
        pts = np.vstack([body, mast])
        origin = (math.floor(pts[:, 0].min() / res) - pad, math.floor(pts[:, 1].min() / res) - pad)
        size = (math.ceil(pts[:, 0].max() / res) + pad - origin[0] + 1, math.ceil(pts[:, 1].max() / res) + pad - origin[1] + 1)
        shade = np.zeros((size[1], size[0]), np.uint8)
        for poly in (body, mast):
            cv2.fillPoly(shade, [self.texture.to_px(poly, origin)], 255, cv2.LINE_8, self.texture.shift)
        shade = cv2.GaussianBlur(shade, (0, 0), max(0.6, 0.015 / res))
        M = H @ _raster_to_world(res, origin)
        W_, H_ = self.model.width, self.model.height
        return cv2.warpPerspective(shade, M, (W_, H_), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT).astype(np.float32) / 255.0

    # ------------------------------------------------------------------------------------
    def render(
        self,
        x: float,
        y: float,
        yaw: float,
        roll: float = 0.0,
        pitch: float = 0.0,
        conditions: Conditions | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(RGB uint8 image, bool path mask) from the rear-axle pose [m, m, rad] and chassis attitude [rad]."""
        img, mask = self._render(x, y, yaw, roll, pitch, conditions, True)
        assert img is not None
        return img, mask

    def render_mask(self, x: float, y: float, yaw: float, roll: float = 0.0, pitch: float = 0.0,
                    conditions: Conditions | None = None) -> np.ndarray:
        """The path mask of :meth:`render` alone, without the colour render (the same mask)."""
        return self._render(x, y, yaw, roll, pitch, conditions, False)[1]

    def _render(self, x: float, y: float, yaw: float, roll: float, pitch: float, conditions: Conditions | None,
                image: bool) -> tuple[np.ndarray | None, np.ndarray]:
        c = conditions or self.conditions
        W, Hh = self.model.width, self.model.height
        H = self.world_homography(x, y, yaw, roll, pitch)
        Hinv = np.linalg.inv(H)
        _, t = self.model.pose(roll, pitch)
        cam_xy = np.array([x + math.cos(yaw) * t[0] - math.sin(yaw) * t[1], y + math.sin(yaw) * t[0] + math.cos(yaw) * t[1]])
        box, all_ground = self._footprint(Hinv, cam_xy)
        pad = 2 * self.raster_res  # bilinear neighbours
        rgba, path, origin = self.texture.mosaic((box[0] - pad, box[1] - pad, box[2] + pad, box[3] + pad),
                                                 Appearance.of(c, self._band_dir, self._band_phase), colour=image)
        M = H @ _raster_to_world(self.raster_res, origin)
        ids = cv2.warpPerspective(path, M, (W, Hh), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT)
        if not image:
            ok = None
            if not all_ground:
                wx, wy, hit = self._pixel_world(Hinv)
                ok = hit & (np.hypot(wx - np.float32(cam_xy[0]), wy - np.float32(cam_xy[1])) < self.max_range)
            return None, self._mask(ids, ok, x, y, yaw)
        warped = cv2.warpPerspective(rgba, M, (W, Hh), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        gv = self._gain(c)
        # exposure, white balance, vignetting (tiles hold grey levels × COLOUR_SCALE); the same
        # float32 products as warped[..., :3] * gv, without NumPy's strided uint16 → float32 cast
        col = cv2.multiply(cv2.cvtColor(warped, cv2.COLOR_RGBA2RGB), gv, dtype=cv2.CV_32F)

        ok = None
        if not all_ground:  # extreme attitude: some pixels see the sky or ground beyond range
            wx, wy, hit = self._pixel_world(Hinv)
            ok = hit & (np.hypot(wx - np.float32(cam_xy[0]), wy - np.float32(cam_xy[1])) < self.max_range)
        if c.robot_shadow > 0:  # the robot's own shadow darkens the soil (and, in bands, dims the canopy)
            dark = self._robot_shadow(x, y, yaw, c, H) * np.float32(max(c.plant_shadow, c.robot_shadow))
            a = warped[..., 3].astype(np.float32) * np.float32(1.0 / ALPHA_ONE)
            plant_dim = np.float32(0.6) * dark if c.band_shadow > 0 else np.float32(0.0)
            col *= (np.float32(1.0) - dark * (np.float32(1.0) - a) - plant_dim * a)[..., None]
        if ok is not None:
            col = np.where(ok[..., None], col, np.array(HAZE_RGB, np.float32) * np.float32(COLOUR_SCALE) * gv)
        if c.noise > 0:
            # a pre-drawn unit noise field, shifted by a seeded random offset each frame
            dy_, dx_ = self._noise_rng.integers(0, (Hh, W))
            col += np.float32(c.noise) * self._noise_bank[Hh - dy_ : 2 * Hh - dy_, W - dx_ : 2 * W - dx_]
        img = np.clip(col, 0, 255, out=col).astype(np.uint8)
        return img, self._mask(ids, ok, x, y, yaw)

    def _mask(self, ids: np.ndarray, ok: np.ndarray | None, x: float, y: float, yaw: float) -> np.ndarray:
        """The path mask from the warped path ids (and the in-range pixels ``ok``, None: all)."""
        rows = self.centre_rows(x, y, yaw)
        if rows is None:
            return np.zeros(ids.shape, bool)
        mask = self.texture.path_mask(ids, *rows)
        if ok is not None:
            mask &= ok
        return mask

    def _gain(self, c: Conditions) -> np.ndarray:
        """(H, W, 3) float32: brightness × white balance × vignetting / COLOUR_SCALE (kept per look)."""
        key = (float(c.brightness), tuple(float(g) for g in c.white_balance))
        g = self._gains.get(key)
        if g is None:
            gain = np.float32(c.brightness / COLOUR_SCALE) * np.asarray(c.white_balance, np.float32)
            g = self._gains[key] = np.ascontiguousarray(gain * self._vignette)
        return g

    def with_conditions(self, **kw) -> "SyntheticCamera":
        """Same camera and field (and ground tiles), other appearance."""
        out = object.__new__(type(self))
        out.__dict__.update(self.__dict__)
        out.conditions = replace(self.conditions, **kw)
        return out


def make_camera(camera: CameraConfig, vehicle: VehicleParams, field: Any, seed: int, growth_days: float) -> SyntheticCamera:
    """The episode runner's camera: ``camera`` geometry, rate and latency, the crop's growth stage
    ``growth_days`` (a scenario's ``field.growth_days``) and the robot's footprint (``vehicle``) for its shadow.

    OpenCV runs on one thread from here on (process-wide, as the U-Net's segmenter sets it): an
    episode's frames and masks are a few hundred pixels a side, where its thread pool costs more
    CPU than it saves (measured on the 2-core machine: ≈ 10 % of a paper-hybrid tick), and a sweep
    runs one process per core. The pixels are the same either way."""
    cv2.setNumThreads(1)
    return SyntheticCamera(field, camera, seed=seed, conditions=Conditions(growth_days=growth_days),
                           robot_length=vehicle.length, robot_width=vehicle.width, robot_rear=vehicle.rear_overhang)
