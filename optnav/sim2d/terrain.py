"""Rough ground: a seeded, spatially correlated field of rolling resistance and height.

The ground is precomputed once on a regular grid covering the field bounds (+ margin) and
then only looked up. Per grid node it stores four channels:

* ``crr``     rolling-resistance coefficient [-] (base + correlated noise + gully beds),
* ``slope_x``, ``slope_y``  height gradient ∂h/∂x, ∂h/∂y [-] in the world frame,
* ``height``  ground height h [m] (correlated undulation + gullies).

Roughness: white noise smoothed by a Gaussian kernel of std ``correlation_length`` (applied
in the Fourier domain, ``scipy.ndimage.fourier_gaussian``), rescaled so that crr has std
``roughness · rolling_resistance_sigma`` and the slope components have RMS
``roughness · tan(side_slope_sigma_deg)``; the height gradient of the undulation is exact
(spectral), that of the gullies analytic.

A robot on the ground feels gravity along the slope, F ≈ −m g ∇h (small slopes), which is the
sideways / along-track push; the chassis roll and pitch follow from the height under its wheels.

Gullies are washed-out channels that cross the rows: bands of a cosine cross-section
(``gully_width``, ``gully_depth``) at seeded positions along the row direction, at a seeded
angle of up to ``gully_max_angle_deg`` from the row normal, with a bed that deepens and
shallows along their length (so they also tilt the robot sideways). Their count is
``gullies_per_100m`` per 100 m of row. Inside a gully the soil is loose:
``gully_rolling_resistance`` is added at the bed.

Bumps (``bumps_per_m2`` > 0; independent of ``roughness``): clods, stones and crop residue,
a Poisson number of them at uniform positions over the grid, each a raised-cosine mound of
height ``bump_height`` × U(0.5, 1.5) and footprint radius ``bump_radius`` — the profile the
tyre's contact point follows as it envelops the obstacle. A wheel rolling over one feels the
slope force −N ∇h for the fraction of a second it is on it: pushed back, then forward, and,
hit off-centre, sideways away from it — a short yaw / lateral impulse at that wheel. They are
added to the grid (height and analytic gradient) once, vectorized, so the simulator's step
costs the same. Their stream is a fourth child of the terrain seed: adding bumps leaves the
roughness and gullies unchanged.

Loose soil (``loose_soil_fraction`` > 0; a fifth child of the terrain seed): patches covering
that share of the ground, where a correlated Gaussian field (``loose_soil_patch_length``)
exceeds its (1 − fraction) quantile. In them the rolling resistance (motion resistance from
sinkage) rises by ``loose_soil_rolling_resistance`` and the tyre–ground friction drops to
``loose_soil_friction`` (:meth:`Terrain.friction_footprint`; bilinear, so a wheel crosses a
patch edge over one grid cell). Values: Zoz & Grisso, *Traction and Tractor Performance*,
ASAE Distinguished Lecture 27 (2003) — ASABE D497 tyre data on tilled vs firm soil.

``roughness = 0`` without bumps or loose soil gives exactly flat, uniform ground: crr = ``rolling_resistance``,
zero slope, zero height.

Queries: :meth:`Terrain.sample` is vectorized (``scipy.ndimage.map_coordinates``, bilinear);
:meth:`Terrain.point` / :meth:`Terrain.footprint` are the same bilinear interpolation for one
point / a few body-frame points in plain Python (tested equal to the library path; the footprint
is :func:`optnav.sim2d.footprint.sample`, which the compiled world runs jitted),
because the simulator asks for a handful of points every control tick and scipy's per-call
overhead (~5–10 µs per channel) would dominate its time budget.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from scipy import fft as sfft
from scipy.ndimage import fourier_gaussian, map_coordinates

from optnav.sim2d.config import TerrainConfig
from optnav.sim2d.footprint import sample as sample_footprint

GRAVITY = 9.81  # [m/s^2]
_MAX_CELLS = 4_000_000  # grid size cap; the cell is coarsened beyond it
_CHANNELS = ("crr", "slope_x", "slope_y", "height")


class TerrainSample(NamedTuple):
    """Ground properties at query points (arrays shaped like the query)."""

    crr: np.ndarray  # rolling-resistance coefficient [-]
    slope_x: np.ndarray  # ∂h/∂x [-]
    slope_y: np.ndarray  # ∂h/∂y [-]
    height: np.ndarray  # h [m]


class Terrain:
    """Seeded rough ground over ``bounds = (xmin, ymin, xmax, ymax)`` [m, world frame].

    ``row_direction`` (unit vector, world frame) orients the gullies across the rows.
    Points outside the grid take the value of the nearest edge node.
    """

    def __init__(
        self,
        cfg: TerrainConfig,
        bounds: tuple[float, float, float, float],
        seed: int,
        row_direction: tuple[float, float] | np.ndarray = (1.0, 0.0),
    ) -> None:
        xmin, ymin, xmax, ymax = (float(b) for b in bounds)
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(f"terrain bounds {bounds} must be (xmin, ymin, xmax, ymax) with xmax > xmin, ymax > ymin")
        rd = np.asarray(row_direction, dtype=float)
        if rd.shape != (2,) or not np.isfinite(rd).all() or np.hypot(*rd) == 0.0:
            raise ValueError(f"terrain row_direction {row_direction!r} must be a non-zero 2-vector")
        self.cfg = cfg
        self.bounds = (xmin, ymin, xmax, ymax)
        self.row_direction = rd / np.hypot(*rd)
        self.seed = int(seed)

        m = cfg.margin
        x0, y0, x1, y1 = xmin - m, ymin - m, xmax + m, ymax + m
        h = cfg.grid_resolution or float(np.clip(min(cfg.correlation_length / 4.0, cfg.gully_width / 6.0), 0.02, 0.5))
        cells = ((x1 - x0) / h + 1) * ((y1 - y0) / h + 1)
        if cells > _MAX_CELLS:
            h *= math.sqrt(cells / _MAX_CELLS)
        nx = int(math.ceil((x1 - x0) / h)) + 1
        ny = int(math.ceil((y1 - y0) / h)) + 1
        self.resolution = h
        self.origin = (x0, y0)
        self.shape = (ny, nx)
        xs = x0 + h * np.arange(nx)
        ys = y0 + h * np.arange(ny)

        self.grid = np.zeros((ny, nx, 4))  # channels: crr, ∂h/∂x, ∂h/∂y, h
        crr, gx, gy, height = (self.grid[..., k] for k in range(4))
        crr[...] = cfg.rolling_resistance
        self.gullies = np.zeros((0, 6))  # rows: centre x, centre y, normal angle, width, depth, wavelength
        rough = cfg.roughness
        if rough > 0.0:
            ss = np.random.SeedSequence([self.seed, 0x7E22A1])
            rng_crr, rng_h, rng_g = (np.random.default_rng(s) for s in ss.spawn(3))
            sigma_cells = cfg.correlation_length / h
            crr += rough * cfg.rolling_resistance_sigma * _correlated(rng_crr, (ny, nx), sigma_cells)[0]
            if cfg.side_slope_sigma_deg > 0.0:
                n, n_x, n_y = _correlated(rng_h, (ny, nx), sigma_cells, h, gradient=True)
                scale = rough * math.tan(math.radians(cfg.side_slope_sigma_deg)) / max(
                    float(np.sqrt(0.5 * (np.mean(n_x**2) + np.mean(n_y**2)))), 1e-12
                )
                height += scale * n
                gx += scale * n_x
                gy += scale * n_y
            self._add_gullies(rng_g, xs, ys)
            np.maximum(crr, 0.0, out=crr)
        self.bumps = np.zeros((0, 3))  # rows: centre x, centre y, height [m]
        if cfg.bumps_per_m2 > 0.0 and cfg.bump_height > 0.0:
            # child 3 of the same SeedSequence: children 0-2 (roughness, gullies) are unchanged
            rng_b = np.random.default_rng(np.random.SeedSequence([self.seed, 0x7E22A1]).spawn(4)[3])
            self._add_bumps(rng_b, xs, ys)

        self.loose: np.ndarray | None = None  # (ny, nx) 1 in loose soil, 0 elsewhere
        self._loose_flat: memoryview | None = None
        if cfg.loose_soil_fraction > 0.0:
            from scipy.special import ndtri

            # child 4: roughness, gullies and bumps (children 0-3) are unchanged
            rng_l = np.random.default_rng(np.random.SeedSequence([self.seed, 0x7E22A1]).spawn(5)[4])
            field_l = _correlated(rng_l, (ny, nx), cfg.loose_soil_patch_length / h)[0]
            self.loose = (field_l > ndtri(1.0 - cfg.loose_soil_fraction)).astype(float)
            crr += cfg.loose_soil_rolling_resistance * self.loose
            self._loose_flat = memoryview(self.loose.reshape(-1))

        self._flat = memoryview(self.grid.reshape(-1))
        self._flat_value = (float(cfg.rolling_resistance), 0.0, 0.0, 0.0) if self.flat else None
        self._nx = nx
        self._ny = ny
        self._inv_h = 1.0 / h
        self._xmax_idx = nx - 1.000001
        self._ymax_idx = ny - 1.000001
        self._geom = (x0, y0, self._inv_h, nx, self._xmax_idx, self._ymax_idx)  # footprint.sample's grid geometry

    # -- construction ---------------------------------------------------------------------

    def _add_gullies(self, rng: np.random.Generator, xs: np.ndarray, ys: np.ndarray) -> None:
        """Add the gullies' height, (analytic) gradient and extra crr to the grid."""
        cfg = self.cfg
        xmin, ymin, xmax, ymax = self.bounds
        rd = self.row_direction
        corners = np.array([[xmin, ymin], [xmax, ymin], [xmin, ymax], [xmax, ymax]])
        s = corners @ rd
        s_lo, s_hi = float(s.min()), float(s.max())
        expected = cfg.gullies_per_100m * (s_hi - s_lo) / 100.0
        # integer part always, the fraction by chance: the density holds on short fields too
        count = int(expected) + int(rng.random() < expected - int(expected))
        if count == 0 or cfg.gully_depth == 0.0:
            return
        grid = self.grid
        centre = np.array([(xmin + xmax) / 2.0, (ymin + ymax) / 2.0])
        c_s = float(centre @ rd)
        rows = []
        max_angle = math.radians(cfg.gully_max_angle_deg)
        for _ in range(count):
            s_k = rng.uniform(s_lo, s_hi)
            ang = math.atan2(rd[1], rd[0]) + rng.uniform(-max_angle, max_angle)
            width = cfg.gully_width * rng.uniform(0.7, 1.3)
            depth = cfg.roughness * cfg.gully_depth * rng.uniform(0.5, 1.5)
            wavelength = rng.uniform(3.0, 8.0)
            phase = rng.uniform(0.0, 2.0 * math.pi)
            p = centre + (s_k - c_s) * rd
            n = (math.cos(ang), math.sin(ang))  # across the gully
            t = (-n[1], n[0])  # along the gully
            # only the nodes inside the band are touched
            dist = (xs[None, :] - p[0]) * n[0] + (ys[:, None] - p[1]) * n[1]
            jj, ii = np.nonzero(np.abs(dist) < width / 2.0)
            d = dist[jj, ii]
            along = (xs[ii] - p[0]) * t[0] + (ys[jj] - p[1]) * t[1]
            k = 2.0 * math.pi / width
            profile = 0.5 * (1.0 + np.cos(k * d))
            dprofile = -0.5 * k * np.sin(k * d)
            w = 2.0 * math.pi / wavelength
            bed = depth * (1.0 + 0.5 * np.sin(w * along + phase))  # bed deepens and shallows along the gully
            dbed = depth * 0.5 * w * np.cos(w * along + phase)
            g_n = -bed * dprofile
            g_t = -dbed * profile
            grid[jj, ii, 0] += cfg.roughness * cfg.gully_rolling_resistance * profile
            grid[jj, ii, 1] += g_n * n[0] + g_t * t[0]
            grid[jj, ii, 2] += g_n * n[1] + g_t * t[1]
            grid[jj, ii, 3] -= bed * profile
            rows.append([p[0], p[1], ang, width, depth, wavelength])
        self.gullies = np.array(rows)

    def _add_bumps(self, rng: np.random.Generator, xs: np.ndarray, ys: np.ndarray) -> None:
        """Add raised-cosine bumps (height and analytic gradient) to the grid, all at once."""
        cfg = self.cfg
        h = self.resolution
        x0, x1, y0, y1 = xs[0], xs[-1], ys[0], ys[-1]
        n = int(rng.poisson(cfg.bumps_per_m2 * (x1 - x0) * (y1 - y0)))
        cx = rng.uniform(x0, x1, n)
        cy = rng.uniform(y0, y1, n)
        hb = cfg.bump_height * rng.uniform(0.5, 1.5, n)
        self.bumps = np.column_stack([cx, cy, hb])
        if n == 0:
            return
        r = cfg.bump_radius
        k = int(math.ceil(r / h))
        offs = np.arange(-k, k + 1)
        ii = np.rint((cx - x0) / h).astype(int)[:, None, None] + offs[None, None, :]  # (n, 1, S)
        jj = np.rint((cy - y0) / h).astype(int)[:, None, None] + offs[None, :, None]  # (n, S, 1)
        ii, jj = np.broadcast_arrays(ii, jj)
        ok = (ii >= 0) & (ii < len(xs)) & (jj >= 0) & (jj < len(ys))
        ii, jj = ii[ok], jj[ok]
        which = np.broadcast_to(np.arange(n)[:, None, None], ok.shape)[ok]
        dx = xs[ii] - cx[which]
        dy = ys[jj] - cy[which]
        d = np.hypot(dx, dy)
        inside = d < r
        ii, jj, dx, dy, d, hk = ii[inside], jj[inside], dx[inside], dy[inside], d[inside], hb[which[inside]]
        w = math.pi / r
        dh_dd = -0.5 * hk * w * np.sin(w * d)
        inv_d = np.divide(1.0, d, out=np.zeros_like(d), where=d > 0.0)
        grid = self.grid
        np.add.at(grid[..., 3], (jj, ii), 0.5 * hk * (1.0 + np.cos(w * d)))
        np.add.at(grid[..., 1], (jj, ii), dh_dd * dx * inv_d)
        np.add.at(grid[..., 2], (jj, ii), dh_dd * dy * inv_d)

    # -- queries --------------------------------------------------------------------------

    @property
    def flat(self) -> bool:
        """True when the ground is flat and uniform (``roughness = 0`` and no bumps)."""
        return self.cfg.roughness == 0.0 and not len(self.bumps) and self.loose is None

    def friction_footprint(self, x: float, y: float, c: float, s: float, offsets) -> list[float]:
        """Tyre–ground friction coefficient [-] at body-frame ``offsets`` (as :meth:`footprint`):
        ``friction``, or ``loose_soil_friction`` in loose soil (bilinear between)."""
        mu0 = self.cfg.friction
        if self.loose is None:
            return [mu0] * len(offsets)
        mu = [0.0] * len(offsets)
        sample_footprint(self._flat, self._loose_flat, self._geom, [v for xy in offsets for v in xy], x, y, c, s, mu0,
                         self.cfg.loose_soil_friction - mu0, True, [0.0] * (4 * len(offsets)), mu)
        return mu

    def sample(self, x, y) -> TerrainSample:
        """Bilinear ground properties at world points (scalars or arrays)."""
        x, y = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        if self.flat:  # exact constants (interpolation weights would round)
            zero = np.zeros(x.shape)
            return TerrainSample(zero + self.cfg.rolling_resistance, zero.copy(), zero.copy(), zero.copy())
        coords = np.stack([((y - self.origin[1]) * self._inv_h).ravel(), ((x - self.origin[0]) * self._inv_h).ravel()])
        out = [
            map_coordinates(self.grid[..., c], coords, order=1, mode="nearest").reshape(x.shape)
            for c in range(len(_CHANNELS))
        ]
        return TerrainSample(*out)

    def rolling_resistance(self, x, y) -> np.ndarray:
        return self.sample(x, y).crr

    def height(self, x, y) -> np.ndarray:
        return self.sample(x, y).height

    def footprint(self, x: float, y: float, c: float, s: float, offsets) -> list[tuple[float, float, float, float]]:
        """:meth:`point` at body-frame ``offsets`` [(dx, dy), ...] of a body at (x, y) with
        heading (cos, sin) = (c, s) (:func:`optnav.sim2d.footprint.sample`, the simulator's lookup)."""
        if self._flat_value is not None:
            return [self._flat_value] * len(offsets)
        g = [0.0] * (4 * len(offsets))
        sample_footprint(self._flat, None, self._geom, [v for xy in offsets for v in xy], x, y, c, s, 0.0, 0.0, False, g, None)
        return [(g[k], g[k + 1], g[k + 2], g[k + 3]) for k in range(0, len(g), 4)]

    def point(self, x: float, y: float) -> tuple[float, float, float, float]:
        """(crr, ∂h/∂x, ∂h/∂y, h) at one world point; plain-float bilinear (hot path)."""
        if self._flat_value is not None:
            return self._flat_value
        fx = (x - self.origin[0]) * self._inv_h
        fy = (y - self.origin[1]) * self._inv_h
        if fx < 0.0:
            fx = 0.0
        elif fx > self._xmax_idx:
            fx = self._xmax_idx
        if fy < 0.0:
            fy = 0.0
        elif fy > self._ymax_idx:
            fy = self._ymax_idx
        i = int(fx)
        j = int(fy)
        tx = fx - i
        ty = fy - j
        g = self._flat
        k00 = (j * self._nx + i) * 4
        k10 = k00 + 4
        k01 = k00 + self._nx * 4
        k11 = k01 + 4
        w00 = (1.0 - tx) * (1.0 - ty)
        w10 = tx * (1.0 - ty)
        w01 = (1.0 - tx) * ty
        w11 = tx * ty
        return (
            w00 * g[k00] + w10 * g[k10] + w01 * g[k01] + w11 * g[k11],
            w00 * g[k00 + 1] + w10 * g[k10 + 1] + w01 * g[k01 + 1] + w11 * g[k11 + 1],
            w00 * g[k00 + 2] + w10 * g[k10 + 2] + w01 * g[k01 + 2] + w11 * g[k11 + 2],
            w00 * g[k00 + 3] + w10 * g[k10 + 3] + w01 * g[k01 + 3] + w11 * g[k11 + 3],
        )


def _correlated(rng: np.random.Generator, shape: tuple[int, int], sigma_cells: float, h: float = 1.0,
                gradient: bool = False) -> tuple[np.ndarray, ...]:
    """Gaussian-filtered white noise (filtered in the Fourier domain), zero mean and unit std; with ``gradient`` also its exact spatial derivatives ∂/∂x, ∂/∂y (cell size h)."""
    fast = (sfft.next_fast_len(shape[0], real=True), sfft.next_fast_len(shape[1], real=True))
    white = rng.standard_normal(fast)  # periodic on the padded grid; cropped to ``shape``
    spec = fourier_gaussian(sfft.rfft2(white), sigma=sigma_cells, n=fast[1])
    spec[0, 0] = 0.0
    crop = (slice(0, shape[0]), slice(0, shape[1]))
    n = sfft.irfft2(spec, s=fast)[crop]
    n -= n.mean()
    std = float(n.std())
    scale = 1.0 / std if std > 0.0 else 0.0
    if not gradient:
        return (n * scale,)
    ky = 2.0 * math.pi * sfft.fftfreq(fast[0], d=h)[:, None]
    kx = 2.0 * math.pi * sfft.rfftfreq(fast[1], d=h)[None, :]
    n_x = sfft.irfft2(spec * (1j * kx), s=fast)[crop]
    n_y = sfft.irfft2(spec * (1j * ky), s=fast)[crop]
    return n * scale, n_x * scale, n_y * scale
