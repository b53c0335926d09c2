"""A building block: the EKF localiser and the recorded GPS path in its frame, updated per tick.

What every GPS path follower needs before its steering law (pure pursuit, Stanley, MPC, a
user's plug-in): the two-stage EKF of ``scenario.ekf`` on the tick's encoder, IMU and GPS
readings (:func:`~optnav.navigators.common.make_localizer`), the recorded path (lat/lon →
UTM → spline, ``navigation.path``) built in the field frame at ``reset`` — so a bad
recording is refused before the robot moves — and expressed in the EKF's world frame through
the navsat transform once the datum is set, as robot_localization users convert their
waypoints (``fromLL``), and the estimated pose projected on it. With ``headland.enabled`` the
recording's turns are replaced by clothoid turns planned for the vehicle
(:mod:`optnav.planners.headland`; the rows stay the recording's), planned at construction in
the field frame (before the run, not in a control step) and placed in the EKF frame with the
path at the datum. Until the filter is ready
(compass averaged at standstill) and the datum is set, :meth:`GPSPathTracking.update` returns
None and the controller holds still.

The truth is used for the logged estimation error only, never for control.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from optnav.config import ConfigError
from optnav.estimation.localizer import IO_OUT
from optnav.geometry import Projection, wrap_angle
from optnav.messages import EpisodeContext, Observation, builder, fix_name
from optnav.navigators.common import gps_counts, make_localizer
from optnav.planners.global_path import GlobalPath
from optnav.planners.headland import limits, replan_turns
from optnav.planners.speed_profile import turn_speed_profile


def planned_points(path: GlobalPath, cfg: Any, vehicle: Any, rows: list | None = None) -> tuple[np.ndarray, list, Any]:
    """The points (N, 2) [m, ``path``'s frame] of ``path`` with its turns replaced by clothoid turns within
    the vehicle's steering angle and rate at ``cfg.speed`` (:func:`optnav.planners.headland.replan_turns`),
    those turns, and the path config a spline through the points takes (its spacing fine enough for them;
    with ``shape = 'route_arcs'`` an interpolating one: the points are already a smoothed path and exact turns,
    which a smoothing spline would pull inside their arcs). ``rows``: the planting map's row centrelines
    (``headland.row_end = 'map'``), in ``path``'s frame."""
    km, sm = limits(vehicle.wheelbase, vehicle.max_steer, vehicle.max_steer_rate, cfg.speed, cfg.margin)
    xy, turns = replan_turns(path.xy, path.s, path.curvature, cfg, km, sm, rows)
    update: dict[str, Any] = {"min_spacing": min(path.cfg.min_spacing, 0.5 * cfg.resolution)}
    if cfg.shape == "route_arcs":
        update["smoothing"] = 0.0
    return xy, turns, path.cfg.model_copy(update=update)


def turn_shares(xy: np.ndarray, turns: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(arc length (N,) [m] of the planned points ``xy`` (N, 2), their curvature (N,) [1/m]: the planned turns'
    own, 0 on the recorded rows, and each turn's (start, end) as a share of the path's length (T, 2) [-])."""
    kappa = np.zeros(len(xy))
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    spans = []
    for turn in turns:  # each turn's samples are in xy as planned (replan_turns splices them in whole)
        i0 = int(np.flatnonzero(np.all(xy == turn.xy[0], axis=1))[0])
        i1 = i0 + len(turn.xy) - 1
        kappa[i0 : i1 + 1] = turn.curvature
        spans.append((s[i0] / s[-1], s[i1] / s[-1]))
    return s, kappa, np.array(spans).reshape(-1, 2)


def planned_speed(xy: np.ndarray, turns: list, cfg: Any, vehicle: Any, lead: float) -> tuple[np.ndarray, np.ndarray]:
    """(share of the path's length (N,) [-], speed (N,) [m/s]) along the planned points ``xy`` (N, 2): the
    turns' speed profile (:func:`optnav.planners.speed_profile.turn_speed_profile`: margin ``cfg.margin`` of the
    steering rate keeps up with each planned turn's curvature rate, from ``lead`` [m] before it), ``cfg.max_speed``
    on the rows."""
    s, kappa, _ = turn_shares(xy, turns)
    v = turn_speed_profile(s, kappa, vehicle.wheelbase, vehicle.max_steer_rate, cfg.margin, cfg.max_speed, cfg.speed,
                           cfg.accel, lead, cfg.curve_speed or math.inf)
    return s / s[-1], v


def planned_turns(path: GlobalPath, cfg: Any, vehicle: Any) -> tuple[GlobalPath, list]:
    """``path`` with its turns replaced by planned clothoid turns (:func:`planned_points`), and those turns."""
    xy, turns, path_cfg = planned_points(path, cfg, vehicle)
    return GlobalPath.from_xy(xy, path_cfg, what="path with planned headland turns"), turns

INFO_KEYS = (
    "est_x", "est_y", "est_yaw", "est_err_m", "est_yaw_err", "est_sigma_m", "v_est",
    "path_s", "path_lateral", "path_heading_err", "gps_fused", "gps_rejected", "gps_dropped",
)
"""The columns :attr:`PathEstimate.info` logs (estimate in the field frame, its error vs the truth, path foot point)."""


@dataclass(frozen=True)
class PathEstimate:
    """One tick's estimate: what a steering law reads. Frame: the EKF world frame (the navsat
    transform's: x east, y north [m], yaw counter-clockwise from east [rad]); the pose is the
    rear-axle midpoint's.

    Attributes:
        pose: ``(x, y, yaw)`` [m, m, rad], the EKF's estimate.
        speed: forward speed [m/s] (``navigation.speed_source``: the EKF's or the raw encoders').
        path: the recorded path in the same frame (a :class:`~optnav.geometry.Path`: ``point_at``,
            ``heading_at``, ``curvature_at`` by arc length, ``project(point, hint)``).
        projection: the rear-axle midpoint on the path (a :class:`~optnav.geometry.Projection`:
            ``s`` arc length [m], ``lateral`` offset [m], + = left of the path, ``heading`` of the
            path there [rad], ``point`` the foot point, ``index`` the nearest sample).
        info: :data:`INFO_KEYS`, for ``Action.info``.
        events: "navsat datum set; …" on the tick the path is placed, GPS fix-quality changes.

    :meth:`project_point` projects any other point of the body (the front axle, a tool).
    """

    pose: np.ndarray
    speed: float
    path: GlobalPath
    projection: Projection
    info: dict[str, float]
    events: tuple[str, ...] = ()

    @property
    def remaining(self) -> float:
        """Path length beyond the projection [m]."""
        return float(self.path.length - self.projection.s)

    @property
    def heading_error(self) -> float:
        """Estimated yaw − path heading at the projection, in (−π, π] [rad]."""
        return float(wrap_angle(float(self.pose[2]) - float(self.projection.heading)))

    def body_point(self, forward: float, left: float = 0.0) -> np.ndarray:
        """World position (2,) [m] of the body point ``forward`` [m] ahead of and ``left`` [m] to
        the left of the rear-axle midpoint, at the estimated pose."""
        x, y, yaw = (float(v) for v in self.pose[:3])
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([x + forward * c - left * s, y + forward * s + left * c])

    def project_point(self, forward: float, left: float = 0.0) -> Projection:
        """The path's foot point of a body point (see :meth:`body_point`): the front axle is
        ``project_point(scenario.vehicle.wheelbase)``. Tracked from this tick's projection (the
        search window follows the path ``forward`` metres on), so it cannot jump to a parallel row.
        ``lateral`` is the point's own offset from the path [m], + = left; ``heading`` the path's there."""
        behind, ahead = self.path.window
        window = (behind + max(0.0, -forward), ahead + max(0.0, forward))
        return self.path.project(self.body_point(forward, left), hint=int(self.projection.index), window=window)


_RECORDED: list[tuple[Any, Any, Any, GlobalPath]] = []  # the last (waypoints, geo, path config, path) built


def recorded_path(waypoints: Any, geo: Any, cfg: Any, what: str = "waypoints") -> GlobalPath:
    """:meth:`GlobalPath.from_waypoints` of ``waypoints`` in ``geo`` with ``cfg`` (``navigation.path``), the
    last one reused while the same waypoints object comes again with an equal georeference and config: an
    experiment checks its recording and then each trial's controller builds the same path from it (two
    smoothing-spline fits and a UTM zone each, about a third of a second). The path is read-only; a refused
    recording is refused on every call (nothing is kept). ``what`` names it in an error."""
    for wp, g, c, path in _RECORDED:
        if wp is waypoints and g == geo and c == cfg:
            return path
    path = GlobalPath.from_waypoints(waypoints, geo, cfg, what=what)
    _RECORDED[:] = [(waypoints, geo, cfg, path)]  # the waypoints held: their id cannot be reused meanwhile
    return path


_PROJECTION = builder(Projection)  # the per-tick constructors (every field, in order; optnav.messages.builder)
_PATH_ESTIMATE = builder(PathEstimate)


class GPSPathTracking:
    """EKF localiser + recorded path. ``GPSPathTracking(scenario, waypoints, geo)`` or
    :meth:`from_context` in a controller's ``reset``; then :meth:`update` every tick."""

    def __init__(self, scenario: Any, waypoints: Any, geo: Any, who: str = "this controller", log_hooks: list | None = None,
                 field: Any = None) -> None:
        if waypoints is None or (hasattr(waypoints, "__len__") and len(waypoints) == 0):
            raise ConfigError(
                f"{who} needs recorded waypoints (EpisodeContext.waypoints): record them with the "
                "reference driver first, e.g. `optnav run paper-gps`"
            )
        self.nav = scenario.navigation
        self.headland = scenario.headland
        self.vehicle = scenario.vehicle
        self.turns: list = []  # the planned headland turns (headland.enabled), in the field frame
        self.geo = geo
        self.path_field = recorded_path(waypoints, geo, self.nav.path)  # refused here, before the run
        self._planned: tuple[np.ndarray, Any] | None = None  # (lat/lon (N, 2) [deg], path config) of the planned path
        self._speed_share: tuple[np.ndarray, np.ndarray] | None = None  # (share of its length, speed) along it
        self._turn_spans = np.zeros((0, 2))  # each planned turn's (start, end), share of the planned path's length
        self.turn_spans = np.zeros((0, 2))  # the same in arc length [m] on self.path, once placed
        self._kappa_share: tuple[np.ndarray, np.ndarray] | None = None  # (share of its length, planned curvature [1/m])
        self.kappa: tuple[np.ndarray, np.ndarray] | None = None  # (s [m] on self.path, the planned turns' curvature [1/m], 0 on the rows)
        if self.headland.enabled:
            # planned here, before the run: the turns' solves take seconds, far beyond one 50 ms control
            # step. The clothoids are planned in the field frame (a rigid motion away from the EKF's, so
            # the same turns) and kept as lat/lon; the datum only re-expresses them (one spline fit).
            rows = None
            if self.headland.shape == "route_arcs" and self.headland.row_end == "map":  # the planting map's centrelines (the field's, in its own frame = geo's)
                if field is None:
                    raise ConfigError(f"{who}: headland.row_end = 'map' needs the field's planting map (EpisodeContext.field)")
                rows = [field.path_centerline(i, spacing=0.1) for i in range(field.n_paths)]
            xy, self.turns, path_cfg = planned_points(self.path_field, self.headland, self.vehicle, rows)
            lat, lon = geo.to_latlon(xy[:, 0], xy[:, 1])
            self._planned = (np.column_stack([lat, lon]), path_cfg)
            s_pl, k_pl, self._turn_spans = turn_shares(xy, self.turns)
            self._kappa_share = (s_pl / s_pl[-1], k_pl)
            if self.headland.speed_profile:
                lead = max(self.headland.lookahead or scenario.pure_pursuit.lookahead, 0.5 * self.headland.blend)
                self._speed_share = planned_speed(xy, self.turns, self.headland, self.vehicle, lead)
        self.path: GlobalPath | None = None  # in the EKF world frame, once the datum is set
        self.speed: tuple[np.ndarray, np.ndarray] | None = None  # (s [m] on self.path, planned speed [m/s])
        self.localizer = make_localizer(scenario)
        self.hint: int | None = None
        self._enc_speed = 0.0
        self._quality: int | None = None  # the last fix's GGA quality
        self._pending: list[str] = []  # events not yet handed out (no estimate yet)
        self._fast = scenario.ekf.backend == "numba"  # the compiled projection with the compiled EKF
        self._track: tuple[Any, np.ndarray, float, float] | None = None  # (kernel, path columns, window behind, ahead)
        # the logged estimate in the field frame (two PROJ calls a tick) deferred to the episode's end,
        # where a runner takes the hook: (t, EKF x, y, yaw, true x, y, yaw) per estimate, converted at once
        self._deferred: list[tuple[float, ...]] | None = None
        self._fused: tuple[Any, np.ndarray, int, int] | None = None  # (the compiled tick, the path's arrays, the hint's io slot, its outputs' offset), once placed
        self._speed_ekf = True
        self.pose_floats: tuple[float, float, float] = (math.nan, math.nan, math.nan)  # the last estimate's pose as floats (EKF frame)
        if self._fast and log_hooks is not None:
            self._deferred = []
            log_hooks.append(self.finish_log)

    @classmethod
    def from_context(cls, scenario: Any, ctx: EpisodeContext, who: str = "this controller") -> "GPSPathTracking":
        """The block for an episode: ``ctx.waypoints`` in ``ctx.geo``."""
        return cls(scenario, ctx.waypoints, ctx.geo, who, getattr(ctx, "log_hooks", None), field=ctx.field)

    def idle_info(self) -> dict[str, float]:
        """:data:`INFO_KEYS` while there is no estimate: NaN, the GPS counters as they stand."""
        info = {k: math.nan for k in INFO_KEYS}
        info.update(gps_counts(self.localizer))
        return info

    def update(self, obs: Observation) -> PathEstimate | None:
        """Fuse the tick's readings; the estimate on the path, or None while the filter is not ready."""
        if self._fused is not None:  # placed, the compiled path with the log deferred: one compiled call a tick
            return self._update_fused(obs)
        loc = self.localizer
        loc.step(obs.t, obs.gps, obs.imu1, obs.imu2, obs.encoders)
        if loc.last_odom is not None:
            self._enc_speed = loc.last_odom.speed
        if obs.gps is not None:  # a receiver's status changes are logged, as a navsat driver's are
            q = int(obs.gps.quality)
            if self._quality is not None and q != self._quality:
                self._pending.append(f"GPS fix quality {fix_name(self._quality)} -> {fix_name(q)}")
            self._quality = q
        if not loc.ready:
            return None
        if self.path is None:
            self.path = self.place_path(loc.navsat)
            if self._speed_share is not None:  # the planned speed by arc length on the placed path
                self.speed = (self._speed_share[0] * self.path.length, self._speed_share[1])
            self.turn_spans = self._turn_spans * self.path.length
            if self._kappa_share is not None:
                self.kappa = (self._kappa_share[0] * self.path.length, self._kappa_share[1])
            self.hint = 0  # start on the path's beginning: search only its first metres
            self._pending.append(f"navsat datum set; path {self.path.length:.1f} m in the EKF world frame")
        events: tuple[str, ...] = ()
        if self._pending:  # rare: no allocation on the 20 Hz path otherwise
            events, self._pending = tuple(self._pending), []
        if self._deferred is not None:  # the compiled path, the logged estimate deferred: plain floats throughout
            if loc.fusable:  # every later tick in one compiled call (optnav.navigators.tracking_kernel)
                from optnav.navigators import tracking_kernel as tk

                io = loc.fused_arrays()[2]
                io[tk.T_BEHIND], io[tk.T_AHEAD] = self.path.window
                self._fused = (tk.tick, self.columns, tk.T_HINT, tk.T_OUT - IO_OUT)
                self._speed_ekf = self.nav.speed_source == "ekf"
            return self._update_fast(obs, loc, events)
        pose = loc.pose
        speed = loc.speed if self.nav.speed_source == "ekf" else self._enc_speed
        if self._fast:
            proj = self._project_fast(float(pose[0]), float(pose[1]))
            path_heading_err = float(wrap_angle(float(pose[2]) - proj.heading))
        else:
            proj = self.path.project(np.asarray(pose, dtype=float)[:2], self.hint)
            path_heading_err = self.path.heading_error(float(pose[2]), proj.s)
        self.hint = proj.index
        tr = obs.truth
        est = loc.navsat.pose_to(self.geo, pose)  # per tick: no runner hook to defer it to
        ex, ey, eyaw = float(est[0]), float(est[1]), float(est[2])
        err, yaw_err = math.hypot(ex - tr.x, ey - tr.y), abs(wrap_angle(eyaw - tr.yaw))
        info = {
            "est_x": ex,
            "est_y": ey,
            "est_yaw": eyaw,
            "est_err_m": err,
            "est_yaw_err": yaw_err,
            "est_sigma_m": loc.global_.position_sigma,
            "v_est": float(speed),
            "path_s": float(proj.s),
            "path_lateral": float(proj.lateral),
            "path_heading_err": path_heading_err,
        }
        info.update(gps_counts(loc))
        self.pose_floats = (float(pose[0]), float(pose[1]), float(pose[2]))
        return PathEstimate(pose=pose, speed=float(speed), path=self.path, projection=proj, info=info, events=events)

    def _update_fast(self, obs: Observation, loc: Any, events: tuple[str, ...]) -> PathEstimate:
        """The rest of :meth:`update` on the compiled path with the logged estimate deferred
        (:meth:`finish_log`): the same values, the state read once as floats."""
        g = loc.global_
        x, y, yaw, v = g.x[:4].tolist()  # X, Y, YAW, V are the first four
        P = g.P
        speed = v if self.nav.speed_source == "ekf" else self._enc_speed
        if self._track is None:
            self.columns  # noqa: B018 - builds the path's arrays once
        track, cols, behind, ahead = self._track
        i, sf, fx, fy, lateral, heading = track(cols, x, y, self.hint, behind, ahead)
        sigma = math.sqrt(max(P[0, 0] + P[1, 1], 0.0))  # EKF.position_sigma
        return self._deferred_estimate(obs, loc, x, y, yaw, speed, sigma, (i, sf, fx, fy, lateral, heading), events)

    def _update_fused(self, obs: Observation) -> PathEstimate:
        """:meth:`update` once the path is placed, on the compiled path with the log deferred and an EKF
        set-up the fused tick covers (:attr:`Localizer.fusable`): the localiser's step and the projection in
        one compiled call (:func:`optnav.navigators.tracking_kernel.tick`), the same values as
        :meth:`_update_fast` after :meth:`Localizer.step`."""
        loc = self.localizer
        t = obs.t
        gps = obs.gps
        state, const, io = loc.fused_begin(t, gps, obs.imu1, obs.imu2, obs.encoders)
        tick, cols, hint, out_from = self._fused
        io[hint] = self.hint
        tick(state, const, io, cols)
        out = io[IO_OUT:].tolist()  # the localiser's outputs, then the kernel's (tracking_kernel's slots)
        x, y, yaw, v, sigma, i, sf, fx, fy, lateral, heading = out[out_from:out_from + 11]
        if loc.fused_end(t, out):  # re-anchored after the kernel read the state: read and project again
            g = loc.global_
            x, y, yaw, v = g.x[:4].tolist()
            sigma = g.position_sigma
            track, _, behind, ahead = self._track
            i, sf, fx, fy, lateral, heading = track(cols, x, y, self.hint, behind, ahead)
        if loc.last_odom is not None:
            self._enc_speed = loc.last_odom.speed
        events: tuple[str, ...] = ()
        if gps is not None:  # a receiver's status changes are logged, as a navsat driver's are
            q = int(gps.quality)
            if self._quality is not None and q != self._quality:
                events = (f"GPS fix quality {fix_name(self._quality)} -> {fix_name(q)}",)
            self._quality = q
        speed = v if self._speed_ekf else self._enc_speed
        return self._deferred_estimate(obs, loc, x, y, yaw, speed, sigma, (i, sf, fx, fy, lateral, heading), events)

    def _deferred_estimate(self, obs: Observation, loc: Any, x: float, y: float, yaw: float, speed: float, sigma: float,
                           foot: tuple, events: tuple[str, ...]) -> PathEstimate:
        """The compiled paths' estimate (EKF frame) with the logged field-frame estimate deferred to
        :meth:`finish_log`; ``foot``: the projection (index, s [m], foot x, y [m], lateral [m], heading [rad])."""
        i, sf, fx, fy, lateral, heading = foot
        self.hint = i = int(i)
        tr = obs.truth
        self._deferred.append((obs.t, x, y, yaw, tr.x, tr.y, tr.yaw))
        nan = math.nan
        c = loc.counters
        info = {
            "est_x": nan, "est_y": nan, "est_yaw": nan, "est_err_m": nan, "est_yaw_err": nan,  # finish_log's
            "est_sigma_m": sigma,
            "v_est": float(speed),
            "path_s": sf,
            "path_lateral": lateral,
            "path_heading_err": wrap_angle(yaw - heading),
            # common.gps_counts, written into the one dict: this runs every tick
            "gps_fused": float(c.gps_fused),
            "gps_rejected": float(c.gps_rejected),
            "gps_dropped": float(c.gps_dropped_nan + c.gps_dropped_quality),
        }
        proj = _PROJECTION(i, sf, np.array((fx, fy)), lateral, heading)
        self.pose_floats = (x, y, yaw)
        return _PATH_ESTIMATE(np.array((x, y, yaw)), float(speed), self.path, proj, info, events)

    def finish_log(self, log: Any) -> None:
        """Fill the deferred ``est_x``, ``est_y``, ``est_yaw`` (field frame), ``est_err_m`` and
        ``est_yaw_err`` columns of the episode's ``log`` (a DataFrame with ``t``) in one pass
        (:meth:`~optnav.estimation.navsat.NavSatTransform.poses_to`): the rows of the ticks this block
        gave an estimate, as :meth:`update` would have logged them."""
        d, self._deferred = self._deferred, []
        if not d or "est_x" not in log.columns:
            return
        a = np.asarray(d, dtype=float)
        rows = np.searchsorted(log["t"].to_numpy(), a[:, 0])
        rows = np.minimum(rows, len(log) - 1)
        keep = log["t"].to_numpy()[rows] == a[:, 0]
        a, rows = a[keep], rows[keep]
        est = self.localizer.navsat.poses_to(self.geo, a[:, 1:4])
        cols = {"est_x": est[:, 0], "est_y": est[:, 1], "est_yaw": est[:, 2],
                "est_err_m": np.fromiter(map(math.hypot, est[:, 0] - a[:, 4], est[:, 1] - a[:, 5]), float, len(a)),  # update's own hypot
                "est_yaw_err": np.abs(wrap_angle(est[:, 2] - a[:, 6]))}
        for k, v in cols.items():
            if k in log.columns:
                col = log[k].to_numpy(dtype=float, copy=True)
                col[rows] = v
                log[k] = col

    def planned_speed(self, s: float) -> float:
        """The planned speed [m/s] at arc length ``s`` [m] of the path (inf without a speed profile)."""
        if self.speed is None or not math.isfinite(s):
            return math.inf
        return float(np.interp(s, *self.speed))

    def planned_curvature(self, s: float) -> float:
        """The planned turns' own curvature [1/m] (+ = left) at arc length ``s`` [m] of the path: the clothoids'
        exact κ, 0 on the rows (0 without planned turns)."""
        if self.kappa is None or not math.isfinite(s):
            return 0.0
        return float(np.interp(s, *self.kappa))

    def planned_turn_ahead(self, s: float, distance: float) -> bool:
        """Does a planned turn, or the first ``headland.blend`` metres after it (the exit onto the row line),
        overlap the path from ``s`` to ``s + distance`` [m]? (False without planned turns.)"""
        sp = self.turn_spans
        return bool(len(sp)) and math.isfinite(s) and bool(np.any((sp[:, 0] <= s + distance) & (sp[:, 1] + self.headland.blend >= s)))

    def place_path(self, navsat: Any) -> GlobalPath:
        """The path in the EKF world frame of ``navsat`` (its datum set): the recording refitted there, or
        the planned path (turns planned at construction) re-expressed there; no turn is planned here."""
        if self._planned is None:
            return self.path_field.in_frame(navsat)
        ll, path_cfg = self._planned
        x, y = navsat.to_world(ll[:, 0], ll[:, 1])
        return GlobalPath.from_xy(np.column_stack([x, y]), path_cfg, what="path with planned headland turns")

    @property
    def columns(self) -> np.ndarray:
        """The path's (5, N) arrays of the compiled kernels (:func:`optnav.planners.path_kernels.columns`), once placed."""
        tr = self._track
        if tr is None:
            from optnav.planners.path_kernels import columns, track

            behind, ahead = self.path.window
            tr = (track, columns(self.path), behind, ahead)
            self._track = tr
        return tr[1]

    def _project_fast(self, x: float, y: float) -> Projection:
        """:meth:`GlobalPath.project` with the hint, compiled (:func:`optnav.planners.path_kernels.track`)."""
        if self._track is None:
            from optnav.planners.path_kernels import columns, track

            self._track = (track, columns(self.path), *self.path.window)
        track, cols, behind, ahead = self._track
        i, sf, fx, fy, lateral, heading = track(cols, x, y, self.hint, behind, ahead)
        return Projection(int(i), sf, np.array([fx, fy]), lateral, heading)
