"""The per-frame renderer the tiled synthetic camera replaced, kept as its reference.

:class:`WindowCamera` draws, for every frame, a top-down raster of just the window the camera
sees (plant canopies, weeds, plant and robot shadows, the path label; one ``cv2.circle`` per
leaf), intersects every pixel's ray with the ground, and looks the colours up with
``cv2.remap`` (soil from the periodic texture at each pixel's own world point). Same field
look, seeds and conditions as :class:`optnav.sim2d.camera.SyntheticCamera`, so the two can be
compared frame by frame (``tests/sim2d/test_camera.py``) and timed side by side on the same poses
(``optnav bench sim --camera unet``: ≈ 17.5 ms of CPU per 320 × 180 frame against ≈ 2.5 ms).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from optnav.sim2d.camera import Conditions, SyntheticCamera
from optnav.sim2d.ground_texture import SOIL_RES, SOIL_SIZE, canopy_radius


class WindowCamera(SyntheticCamera):
    """:class:`SyntheticCamera` with the per-frame window renderer (the reference)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._rays = self.model.pixel_rays(self.model.grid_uv()).astype(np.float64)

    # ------------------------------------------------------------------------------------
    def _visible(self, pts, x, y, yaw, roll, pitch, box, margin):
        """Indices of world points inside ``box`` whose projection falls near the image."""
        x0, y0, x1, y1 = box
        inb = np.nonzero((pts[:, 0] > x0) & (pts[:, 0] < x1) & (pts[:, 1] > y0) & (pts[:, 1] < y1))[0]
        if inb.size == 0:
            return inb
        c, s = math.cos(yaw), math.sin(yaw)
        d = pts[inb] - (x, y)
        pr = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=-1)
        uv, _ = self.model.project(pr, roll, pitch)
        # margin in pixels: a canopy of radius ``margin`` at the nearest ground distance
        m = self.model.fx * margin / max(self.model.mount_height * 0.8, 0.1)
        u, v = uv[:, 0], uv[:, 1]
        keep = np.isfinite(u) & (u > -m) & (u < self.model.width + m) & (v > -m) & (v < self.model.height + m)
        return inb[keep]

    def ground_points(self, x: float, y: float, yaw: float, roll: float = 0.0, pitch: float = 0.0):
        """World (H, W, 2) ground point of each pixel and the (H, W) 'ray hits ground in range' mask."""
        R, t = self.model.pose(roll, pitch)
        d = self._rays @ R.T
        dz = d[..., 2]
        hit = dz < -1e-6
        s = np.where(hit, -t[2] / np.where(hit, dz, -1.0), 0.0)
        pr = t[:2] + s[..., None] * d[..., :2]  # robot frame
        rng_ok = hit & (np.hypot(pr[..., 0] - t[0], pr[..., 1] - t[1]) < self.max_range)
        c, sn = math.cos(yaw), math.sin(yaw)
        wx = x + c * pr[..., 0] - sn * pr[..., 1]
        wy = y + sn * pr[..., 0] + c * pr[..., 1]
        return np.stack([wx, wy], axis=-1).astype(np.float32), rng_ok

    def render(
        self,
        x: float,
        y: float,
        yaw: float,
        roll: float = 0.0,
        pitch: float = 0.0,
        conditions: Conditions | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        c = conditions or self.conditions
        wxy, ok = self.ground_points(x, y, yaw, roll, pitch)
        R_can = canopy_radius(c.growth_days)
        shadow_len = min(2.0, 0.35 / max(math.tan(c.sun_elevation), 0.15))
        pad = R_can * 1.5 + shadow_len + 0.1
        box = self._window(wxy, ok, x, y, pad)
        plant_rgb, shade, label = self._draw_window(c, x, y, yaw, roll, pitch, box, R_can, shadow_len, pad)
        col, lab = self._compose(c, wxy, ok, box, plant_rgb, shade, label)
        img = self._expose(c, col)
        mask = (lab > 127) & ok
        return img, mask

    def _window(self, wxy: np.ndarray, ok: np.ndarray, x: float, y: float, pad: float) -> tuple[float, float, float, float]:
        """The world box (x0, y0, x1, y1) [m] the camera sees, grown by ``pad``."""
        # the footprint's extremes lie on the image border (projective map of a rectangle)
        border = np.concatenate([wxy[0][ok[0]], wxy[-1][ok[-1]], wxy[:, 0][ok[:, 0]], wxy[:, -1][ok[:, -1]]])
        pts = border if border.size else wxy[ok]
        if pts.size == 0:
            pts = np.array([[x, y]])
        x0, y0 = pts.min(axis=0) - pad
        x1, y1 = pts.max(axis=0) + pad
        return x0, y0, x1, y1

    def _draw_window(self, c: Conditions, x: float, y: float, yaw: float, roll: float, pitch: float, box, R_can: float,
                     shadow_len: float, pad: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Top-down rasters of the window at ``raster_res``: plant colours (weeds, leaves), shade
        (plant and robot shadows, blurred) and the path label."""
        x0, y0, x1, y1 = box
        res = self.raster_res
        rw = int(math.ceil((x1 - x0) / res)) + 1
        rh = int(math.ceil((y1 - y0) / res)) + 1
        plant_rgb = np.zeros((rh, rw, 3), np.uint8)
        shade = np.zeros((rh, rw), np.uint8)
        label = np.zeros((rh, rw), np.uint8)
        sh = 8  # cv2 sub-pixel bits
        scale = (1 << sh) / res

        def to_px(p: np.ndarray) -> np.ndarray:
            return np.round((p - (x0, y0)) * scale).astype(np.int32)

        # shadows: sun azimuth points to the sun, shadows fall the other way
        sdir = -np.array([math.cos(c.sun_azimuth), math.sin(c.sun_azimuth)])
        idx = self._visible(self.look.plants, x, y, yaw, roll, pitch, (x0, y0, x1, y1), pad)
        r_pl = R_can * self.look.plant_size[idx]
        leaf_xy = self.look.plants[idx, None, :] + self.look.leaf_off[idx] * r_pl[:, None, None]
        leaf_r = self.look.leaf_r[idx] * r_pl[:, None]
        if c.plant_shadow > 0 and idx.size:
            sc = to_px(self.look.plants[idx] + sdir * shadow_len * (0.3 + R_can))
            for (cx, cy), r in zip(sc.tolist(), np.maximum(1, (r_pl * scale * 0.9).astype(int)).tolist()):
                cv2.circle(shade, (cx, cy), r, 255, -1, cv2.LINE_8, sh)
        if c.robot_shadow > 0:
            L, Wd, rear = self.robot_box
            body_box = np.array([[-rear, -Wd / 2], [L - rear, -Wd / 2], [L - rear, Wd / 2], [-rear, Wd / 2]])
            mast = np.array([[self.model.mount_x - 0.05, -0.04], [self.model.mount_x + 0.05, -0.04]])
            cy_, sy_ = math.cos(yaw), math.sin(yaw)
            rot = np.array([[cy_, -sy_], [sy_, cy_]])
            body = body_box @ rot.T + (x, y) + sdir * 0.6 / max(math.tan(c.sun_elevation), 0.15)
            cv2.fillPoly(shade, [to_px(body)], 255, cv2.LINE_8, sh)
            m0 = mast @ rot.T + (x, y)
            m1 = m0 + sdir * self.model.mount_height / max(math.tan(c.sun_elevation), 0.15)
            mast_poly = np.concatenate([m0, m1[::-1]])
            cv2.fillPoly(shade, [to_px(mast_poly)], 255, cv2.LINE_8, sh)
        # weeds below the crop canopy
        wsel = self._visible(self.look.weeds, x, y, yaw, roll, pitch, (x0, y0, x1, y1), 0.1)
        if wsel.size:
            wc = to_px(self.look.weeds[wsel])
            wr = np.maximum(1, (self.look.weed_r[wsel] * c.weed_scale * scale).astype(int))
            for (cx, cy), r, col in zip(wc.tolist(), wr.tolist(), self.look.weed_col[wsel].tolist()):
                cv2.circle(plant_rgb, (cx, cy), r, col, -1, cv2.LINE_8, sh)
        if idx.size:
            lc = to_px(leaf_xy.reshape(-1, 2))
            lr = np.maximum(1, (leaf_r.reshape(-1) * scale).astype(int))
            cols = self.look.leaf_col[idx].reshape(-1, 3)
            shade_young = 1.0 + 0.25 * max(0.0, 1.0 - c.growth_days / 25.0)  # young leaves are paler
            cols = np.clip(cols * shade_young, 1, 255)  # ≥ 1 so the colour layer doubles as coverage
            for (cx, cy), r, col in zip(lc.tolist(), lr.tolist(), cols.tolist()):
                cv2.circle(plant_rgb, (cx, cy), r, col, -1, cv2.LINE_8, sh)
        # ground-truth path between the two centre rows
        rows = self.centre_rows(x, y, yaw)
        if rows is not None:
            poly = np.concatenate([self.look.lines[rows[0]], self.look.lines[rows[1]][::-1]])
            cv2.fillPoly(label, [to_px(poly)], 255, cv2.LINE_8, sh)
        if c.plant_shadow > 0 or c.robot_shadow > 0:
            shade = cv2.GaussianBlur(shade, (0, 0), max(0.6, 0.015 / res))
        return plant_rgb, shade, label

    def _compose(self, c: Conditions, wxy: np.ndarray, ok: np.ndarray, box, plant_rgb: np.ndarray, shade: np.ndarray,
                 label: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each pixel's colour (float, before exposure) from the rasters and the soil texture at its
        ground point (``cv2.remap``), and its path label."""
        x0, y0 = box[0], box[1]
        res = self.raster_res
        mx = (wxy[..., 0] - np.float32(x0)) * np.float32(1 / res)
        my = (wxy[..., 1] - np.float32(y0)) * np.float32(1 / res)
        p_rgb = cv2.remap(plant_rgb, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT).astype(np.float32)
        plant_a = cv2.threshold(cv2.cvtColor(plant_rgb, cv2.COLOR_RGB2GRAY), 0, 255, cv2.THRESH_BINARY)[1]
        p_a = cv2.remap(plant_a, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT).astype(np.float32) / 255.0
        # un-premultiply the colour at canopy edges (the colour layer is black outside leaves)
        p_rgb = p_rgb / np.maximum(p_a, 1e-3)[..., None]
        sd = cv2.remap(shade, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT).astype(np.float32) / 255.0
        lab = cv2.remap(label, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
        sx = wxy[..., 0] * np.float32(1 / SOIL_RES)
        sy = wxy[..., 1] * np.float32(1 / SOIL_RES)
        # wrap here: BORDER_WRAP only covers one period beyond the texture
        sx -= np.floor(sx * np.float32(1 / SOIL_SIZE)) * np.float32(SOIL_SIZE)
        sy -= np.floor(sy * np.float32(1 / SOIL_SIZE)) * np.float32(SOIL_SIZE)
        soil = cv2.remap(self.look.soil, sx, sy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        hue = cv2.remap(self.look.soil_hue, sx, sy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)

        # soil colour: brown, paler when dry; headland beyond the row ends is a worn, greyer track
        tone = 1.0 + 0.25 * c.soil_tone
        base = np.array([150.0, 112.0, 82.0], np.float32) * np.float32(tone)
        col = soil[..., None] * (2.0 * base) + hue[..., None] * np.array([8.0, 4.0, -4.0], np.float32)
        s_al = wxy[..., 0] * np.float32(self.look.row_dir[0]) + wxy[..., 1] * np.float32(self.look.row_dir[1])
        head = ((s_al < self.look.row_s[0]) | (s_al > self.look.row_s[1])).astype(np.float32)
        if head.any():
            col = col * (1 - 0.25 * head[..., None]) + head[..., None] * np.array([30.0, 34.0, 28.0], np.float32)
        # plant shadows and the robot's shadow darken the soil under the canopy layer
        dark = sd * np.float32(max(c.plant_shadow, c.robot_shadow))
        if c.band_shadow > 0:
            u = wxy[..., 0] * np.float32(math.cos(self._band_dir)) + wxy[..., 1] * np.float32(math.sin(self._band_dir))
            band = np.sin(u * np.float32(0.9) + np.float32(self._band_phase[0]))
            band += np.float32(0.6) * np.sin(u * np.float32(2.3) + np.float32(self._band_phase[1]))
            dark = np.maximum(dark, np.float32(c.band_shadow) * np.clip((band - np.float32(0.3)) * np.float32(2.0), 0, 1))
        col *= np.float32(1.0) - dark[..., None]
        if c.band_shadow > 0:
            p_rgb = p_rgb * (np.float32(1.0) - np.float32(0.6) * dark[..., None])
        col += (p_rgb - col) * p_a[..., None]
        # sky / beyond range: pale haze (only at extreme attitudes)
        col = np.where(ok[..., None], col, np.array([190.0, 200.0, 210.0], np.float32))
        return col, lab

    def _expose(self, c: Conditions, col: np.ndarray) -> np.ndarray:
        """Exposure, white balance, vignetting and noise: the 8-bit image."""
        H, W = col.shape[:2]
        gain = np.float32(c.brightness) * np.asarray(c.white_balance, np.float32)
        col = col * (gain * self._vignette)
        if c.noise > 0:
            # a pre-drawn unit noise field, shifted by a seeded random offset each frame
            dy_, dx_ = self._noise_rng.integers(0, (H, W))
            col = col + c.noise * self._noise_bank[H - dy_ : 2 * H - dy_, W - dx_ : 2 * W - dx_]
        return np.clip(col, 0, 255).astype(np.uint8)
