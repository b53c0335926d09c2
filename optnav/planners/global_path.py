"""The global path: recorded GPS fixes → UTM → cubic spline resampled every 3 cm (paper §2.3.2).

Pipeline (:meth:`GlobalPath.from_latlon`; the file readers end there too):

1. validate: lat/lon finite and in range (UTM covers 80 °S … 84 °N); rows whose NMEA fix
   quality is not in ``fix_qualities`` are dropped (0 no fix; 5 RTK float, whose
   per-episode offset of tens of cm would otherwise be recorded as the path — the spline
   bridges the gap from the RTK fixes either side, except across a turn, where the float
   fixes are kept, down-weighted);
2. lat/lon → UTM with pyproj. One zone is chosen for the whole recording, from the mean
   position of the fixes (``pyproj.database.query_utm_crs_info``), so a field that straddles a
   zone boundary is still one continuous metric frame (points just outside the zone are
   projected with that zone's central meridian, which is accurate to millimetres there);
3. drop duplicate and stationary fixes: a fix is kept only when it lies at least
   ``min_spacing`` metres (in UTM) from the last kept one;
4. UTM → the local frame the planners work in. UTM grid north is not true north: at the
   Tifton field the meridian convergence is −1.32°, and the UTM scale factor is 1.0003, so a
   bare translation of UTM coordinates would rotate the rows by 1.3° (0.7 m over 30 m).
   Each fix is therefore transformed UTM → geographic → local frame by pyproj (exact), where
   the local frame is any object with ``to_local(lat, lon) -> (x, y)``: the field's
   :class:`optnav.geo.GeoReference` (world = local ENU at the field origin) or an
   :class:`optnav.estimation.navsat.NavSatTransform` (the EKF's world frame);
5. a cubic spline over cumulative chord length (scipy ``CubicSpline``; with ``smoothing`` > 0
   a penalised smoothing spline, ``make_smoothing_spline``, weighting each fix by
   1/σ² of its fix quality so RTK-float stretches barely pull the path), re-parametrised by
   arc length and resampled every ``resolution`` metres (paper: 3 cm).

Queries (world frame, metres, radians; left of the path is positive lateral error) are those
of every :class:`optnav.geometry.Path`: projection (foot point, arc length, signed lateral
error; tracked within ``window_back``/``window_ahead`` of the previous match so it cannot
jump to a parallel row), heading error, curvature, and the look-ahead point l_d further on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from pydantic import Field
from pyproj import CRS, Transformer
from scipy.interpolate import CubicSpline, make_smoothing_spline

from optnav.config import ConfigError, Section
from optnav.files import read_gpx, read_waypoints_csv
from optnav.geo import utm_crs_for
from optnav import geometry
from optnav.geometry import arc_length


class GlobalPathConfig(Section):
    resolution: float = Field(0.03, gt=0.001, le=1.0, description="spacing of the resampled path [m] (paper: 3 cm)")
    min_spacing: float = Field(0.05, ge=0.0, le=10.0, description="fixes closer than this to the last kept one are dropped (stationary/duplicate) [m]")
    smoothing: float = Field(
        0.2, ge=0.0, le=10.0,
        description="smoothing-spline bandwidth [m]; 0 = interpolating cubic spline (the paper), which also ignores fix weights",
    )
    sigma_rtk: float = Field(0.02, gt=0.0, le=100.0, description="std assumed for RTK-fixed waypoints (quality 4) [m]")
    sigma_float: float = Field(0.25, gt=0.0, le=100.0, description="std assumed for RTK-float waypoints (quality 5) [m]")
    sigma_other: float = Field(1.0, gt=0.0, le=100.0, description="std assumed for other fix qualities (1 single, 2 DGPS, ...) [m]")
    window_back: float = Field(1.0, ge=0.0, le=100.0, description="nearest-point search window behind the previous match [m]")
    window_ahead: float = Field(3.0, gt=0.0, le=100.0, description="nearest-point search window ahead of the previous match [m]")
    drop_nan: bool = Field(False, description="drop NaN fixes instead of refusing the file")
    fix_qualities: tuple[int, ...] = Field(
        (1, 2, 4), description="NMEA fix qualities kept (1 single, 2 DGPS, 4 RTK fixed; 5 RTK float is dropped by default)"
    )
    max_gap: float = Field(0.5, gt=0.0, le=1000.0, description="holes left by dropped lower-quality fixes longer than this are checked for turns [m]")
    max_bridge_turn_deg: float = Field(
        20.0, ge=0.0, le=180.0, description="such a hole is bridged by the spline only if the track turns less than this across it [deg]"
    )


class LocalFrame(Protocol):
    def to_local(self, lat: Any, lon: Any) -> tuple[Any, Any]: ...




# ----------------------------------------------------------------------------- UTM


def _check_latlon(latlon: np.ndarray, what: str) -> None:
    bad_lat = np.flatnonzero(np.abs(latlon[:, 0]) > 90.0)
    if bad_lat.size:
        i = int(bad_lat[0])
        raise ConfigError(f"{what}: point {i}: latitude {float(latlon[i, 0])!r} is outside [-90, 90] deg")
    bad_lon = np.flatnonzero(np.abs(latlon[:, 1]) > 180.0)
    if bad_lon.size:
        i = int(bad_lon[0])
        raise ConfigError(f"{what}: point {i}: longitude {float(latlon[i, 1])!r} is outside [-180, 180] deg")
    bad_utm = np.flatnonzero((latlon[:, 0] < -80.0) | (latlon[:, 0] > 84.0))
    if bad_utm.size:
        i = int(bad_utm[0])
        raise ConfigError(f"{what}: point {i}: latitude {float(latlon[i, 0])!r} is outside the UTM range [-80, 84] deg")


def _thin(xy: np.ndarray, min_spacing: float) -> np.ndarray:
    """Indices of the points kept when each must be ≥ min_spacing from the last kept one."""
    keep = [0]
    last = xy[0]
    for i in range(1, len(xy)):  # sequential by nature; runs once per recording
        if math.hypot(xy[i, 0] - last[0], xy[i, 1] - last[1]) >= max(min_spacing, 1e-9):
            keep.append(i)
            last = xy[i]
    return np.asarray(keep)


# ----------------------------------------------------------------------------- the path


@dataclass(frozen=True, eq=False, kw_only=True)
class GlobalPath(geometry.Path):
    """A smooth path resampled at uniform arc length; build with a ``from_*`` constructor.

    A :class:`optnav.geometry.Path` (``xy (N, 2)`` [m] in the local frame, ``s (N,)`` arc
    length [m], ``yaw (N,)`` tangent heading [rad], ``curvature (N,)`` [1/m], and its
    queries) that also keeps where it came from: ``cfg``, ``latlon`` the cleaned fixes
    (M, 2) [deg] it was fitted to (None when built from x/y), ``fixes_xy`` the same fixes in
    the local frame [m], ``quality`` their NMEA fix quality (None if unknown), ``utm_crs``.
    """

    cfg: GlobalPathConfig
    latlon: np.ndarray | None = None
    utm_crs: CRS | None = None
    fixes_xy: np.ndarray | None = None
    quality: np.ndarray | None = None

    @property
    def window(self) -> tuple[float, float]:  # type: ignore[override]
        """Tracking window of :meth:`project` [m]: (``cfg.window_back``, ``cfg.window_ahead``)."""
        return (self.cfg.window_back, self.cfg.window_ahead)

    # ------------------------------------------------------------------ constructors

    @classmethod
    def from_xy(cls, xy: Any, cfg: GlobalPathConfig | None = None, *, what: str = "path points") -> "GlobalPath":
        """Spline through (N, 2) points [m] in the local frame (duplicates/stationary dropped)."""
        cfg = cfg or GlobalPathConfig()
        pts = np.asarray(xy, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ConfigError(f"{what}: expected an (N, 2) array of x, y, got shape {pts.shape}")
        pts = cls._finite(pts, what, cfg.drop_nan)
        keep = cls._usable(pts, cfg, what)
        return cls._fit(pts[keep], cfg, None)

    @classmethod
    def from_latlon(
        cls,
        latlon: Any,
        frame: LocalFrame | None = None,
        cfg: GlobalPathConfig | None = None,
        *,
        quality: Any = None,
        what: str = "waypoints",
    ) -> "GlobalPath":
        """Path from (N, 2) [lat, lon] fixes [deg], expressed in ``frame`` (see module doc).

        ``frame`` defaults to a :class:`optnav.geo.GeoReference` at the first usable fix.
        ``quality`` (N,) NMEA fix codes: 0 (no fix) is dropped, codes outside
        ``cfg.fix_qualities`` too unless that leaves a hole longer than ``cfg.max_gap``.
        """
        cfg = cfg or GlobalPathConfig()
        ll = np.asarray(latlon, dtype=float)
        if ll.ndim != 2 or ll.shape[1] != 2:
            raise ConfigError(f"{what}: expected an (N, 2) array of lat, lon, got shape {ll.shape}")
        q = np.full(len(ll), -1.0) if quality is None else np.asarray(quality, dtype=float)
        if q.shape != (len(ll),):
            raise ConfigError(f"{what}: fix_quality has {q.size} entries for {len(ll)} fixes")
        ll, q = ll[q != 0], q[q != 0]  # quality 0 = no fix, whatever its lat/lon say
        finite = np.isfinite(ll).all(axis=1)
        ll = cls._finite(ll, what, cfg.drop_nan)
        q = q[finite]
        _check_latlon(ll, what)
        if len(ll) == 0:
            raise ConfigError(f"{what}: no usable fixes")
        mean_lat, mean_lon = float(ll[:, 0].mean()), float(ll[:, 1].mean())
        crs = utm_crs_for(mean_lat, mean_lon)
        to_utm = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
        e, n = to_utm.transform(ll[:, 1], ll[:, 0])
        utm = np.column_stack([e, n])
        accepted = (q < 0) | np.isin(q, [float(c) for c in cfg.fix_qualities])  # -1: quality unknown
        if not accepted.any():
            raise ConfigError(
                f"{what}: none of the {len(ll)} fixes has a fix_quality in {tuple(cfg.fix_qualities)} "
                "(set navigation.path.fix_qualities to accept others)"
            )
        # a hole left by dropped lower-quality fixes is bridged by the spline when the RTK track
        # runs straight through it (a row); where the track turns across a long hole (a float
        # episode in a headland turn) the dropped fixes are kept, down-weighted: a spline
        # cannot guess a U-turn from its ends
        idx = np.flatnonzero(accepted)
        hole = np.flatnonzero(np.hypot(*(utm[idx[1:]] - utm[idx[:-1]]).T) > cfg.max_gap)
        for k in hole:
            i0, i1 = idx[k], idx[k + 1]
            b = utm[i0] - utm[idx[max(k - 5, 0)]]
            a = utm[idx[min(k + 6, len(idx) - 1)]] - utm[i1]
            turn = abs(math.atan2(b[0] * a[1] - b[1] * a[0], b @ a)) if (b @ b > 0 and a @ a > 0) else math.pi
            if turn > math.radians(cfg.max_bridge_turn_deg):
                accepted[i0 + 1 : i1] = True
        ll, q, utm = ll[accepted], q[accepted], utm[accepted]
        keep = cls._usable(utm, cfg, what)
        ll = ll[keep]
        sigma = np.where(q[keep] == 4, cfg.sigma_rtk, np.where(q[keep] == 5, cfg.sigma_float, cfg.sigma_other))
        weights = None if quality is None else (cfg.sigma_rtk / sigma) ** 2
        if frame is None:
            from optnav.geo import GeoReference

            frame = GeoReference(float(ll[0, 0]), float(ll[0, 1]))
        # UTM → geographic → local frame: exact, so meridian convergence and the UTM scale
        # factor do not leak into the local frame (see the module docstring).
        from_utm = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
        lon_k, lat_k = from_utm.transform(utm[keep, 0], utm[keep, 1])
        x, y = frame.to_local(np.asarray(lat_k), np.asarray(lon_k))
        local = np.column_stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)])
        path = cls._fit(local, cfg, weights)
        return replace(path, latlon=ll, quality=None if quality is None else q[keep], utm_crs=crs)

    @classmethod
    def from_waypoints_csv(
        cls, path: str | Path, frame: LocalFrame | None = None, cfg: GlobalPathConfig | None = None
    ) -> "GlobalPath":
        """Path from the reference driver's CSV (``time,lat,lon,fix_quality``)."""
        t = read_waypoints_csv(path)
        return cls.from_latlon(
            np.column_stack([t["lat"], t["lon"]]), frame, cfg, quality=t["fix_quality"], what=f"waypoint file '{path}'"
        )

    @classmethod
    def from_gpx(cls, path: str | Path, frame: LocalFrame | None = None, cfg: GlobalPathConfig | None = None) -> "GlobalPath":
        """Path from the track (or route, or waypoints) of a GPX file."""
        return cls.from_latlon(read_gpx(path), frame, cfg, what=f"GPX file '{path}'")

    @classmethod
    def from_waypoints(cls, table: Any, frame: LocalFrame | None = None, cfg: GlobalPathConfig | None = None) -> "GlobalPath":
        """Path from an in-memory waypoint table: a list of :class:`~optnav.messages.GPSFix`, a
        mapping / DataFrame with ``lat``, ``lon`` (and optional ``fix_quality``) columns, an
        (N, 2) [lat, lon] array, or a CSV/GPX path."""
        if isinstance(table, (list, tuple)) and table and hasattr(table[0], "lat"):
            ll = np.array([[f.lat, f.lon] for f in table], dtype=float)
            q = np.array([getattr(f, "quality", -1) for f in table], dtype=float)
            return cls.from_latlon(ll, frame, cfg, quality=q)
        if isinstance(table, (str, Path)):
            p = Path(table)
            return cls.from_gpx(p, frame, cfg) if p.suffix.lower() == ".gpx" else cls.from_waypoints_csv(p, frame, cfg)
        if hasattr(table, "keys") or hasattr(table, "columns"):
            keys = list(table.columns) if hasattr(table, "columns") else list(table.keys())
            if "lat" not in keys or "lon" not in keys:
                raise ConfigError(f"waypoint table has no lat/lon columns (has: {', '.join(map(str, keys))})")
            q = np.asarray(table["fix_quality"], dtype=float) if "fix_quality" in keys else None
            ll = np.column_stack([np.asarray(table["lat"], dtype=float), np.asarray(table["lon"], dtype=float)])
            return cls.from_latlon(ll, frame, cfg, quality=q)
        return cls.from_latlon(np.asarray(table, dtype=float), frame, cfg)

    def in_frame(self, frame: LocalFrame) -> "GlobalPath":
        """The same recording re-expressed in another local frame (refit from the fixes)."""
        if self.latlon is None:
            raise ValueError("this path was built from x/y points; it has no lat/lon to re-project")
        return GlobalPath.from_latlon(self.latlon, frame, self.cfg, quality=self.quality, what="waypoints")

    # ------------------------------------------------------------------ building blocks

    @staticmethod
    def _finite(pts: np.ndarray, what: str, drop: bool) -> np.ndarray:
        bad = ~np.isfinite(pts).all(axis=1)
        if bad.any():
            if not drop:
                i = int(np.flatnonzero(bad)[0])
                raise ConfigError(
                    f"{what}: {int(bad.sum())} point(s) contain NaN/inf (first: point {i}); "
                    "remove them or set navigation.path.drop_nan = true"
                )
            pts = pts[~bad]
        return pts

    @staticmethod
    def _usable(pts: np.ndarray, cfg: GlobalPathConfig, what: str) -> np.ndarray:
        if len(pts) == 0:
            raise ConfigError(f"{what}: no usable points")
        if len(pts) > 1 and float(np.max(np.hypot(*(pts - pts[0]).T))) < max(cfg.min_spacing, 1e-9):
            raise ConfigError(f"{what}: all {len(pts)} points are identical (within min_spacing = {cfg.min_spacing} m)")
        keep = _thin(pts, cfg.min_spacing)
        if len(keep) < 4:
            raise ConfigError(
                f"{what}: only {len(keep)} usable point(s) after dropping duplicate/stationary fixes; need at least 4"
            )
        return keep

    @classmethod
    def _fit(cls, pts: np.ndarray, cfg: GlobalPathConfig, weights: np.ndarray | None) -> "GlobalPath":
        chord = arc_length(pts)
        if cfg.smoothing > 0.0:
            # penalised spline: bandwidth b ≈ (λ h)^(1/4) for mean fix spacing h
            h = chord[-1] / (len(chord) - 1)
            lam = cfg.smoothing**4 / max(h, 1e-9)
            sx = make_smoothing_spline(chord, pts[:, 0], w=weights, lam=lam)
            sy = make_smoothing_spline(chord, pts[:, 1], w=weights, lam=lam)

            def ev(u: np.ndarray, nu: int = 0) -> np.ndarray:
                return np.column_stack([sx(u, nu), sy(u, nu)])

        else:
            spline = CubicSpline(chord, pts, axis=0, bc_type="natural")

            def ev(u: np.ndarray, nu: int = 0) -> np.ndarray:
                return spline(u, nu)

        # re-parametrise by arc length so the samples are exactly `resolution` apart
        fine = np.linspace(0.0, chord[-1], max(int(chord[-1] / (cfg.resolution / 8.0)), 16) + 1)
        fine_len = arc_length(ev(fine))
        n = max(int(math.floor(fine_len[-1] / cfg.resolution)), 1)
        s = np.arange(n + 1) * cfg.resolution
        if fine_len[-1] - s[-1] > 1e-6:
            s = np.append(s, fine_len[-1])
        u = np.interp(s, fine_len, fine)
        xy = ev(u)
        d1, d2 = ev(u, 1), ev(u, 2)
        yaw = np.arctan2(d1[:, 1], d1[:, 0])
        speed = np.maximum(np.hypot(d1[:, 0], d1[:, 1]), 1e-12)
        curvature = (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]) / speed**3
        return cls(xy=xy, s=s, yaw=yaw, curvature=curvature, cfg=cfg, fixes_xy=pts)
