"""The paper's third solution (§2.6): GPS as the global planner, vision + DWA as the local planner.

Every tick the GPS navigator (two-stage EKF, recorded path in the EKF frame, pure pursuit)
runs, so localisation and the fallback command are always current. The command actually
sent depends on the mode:

========  ====================================================================================
``dwa``     goal = the recorded GPS path ``perception.goal_distance`` ahead of the robot's
            projection (robot frame), obstacles = the boundary points vision sees → DWA → PID
``gps``     pure pursuit on the GPS path (vision reports no path: row ends, headland, camera
            dropout; or vision disagrees with the GPS path or the row width; or, before DWA
            has taken a row, a turn is still ahead or the robot is not yet aligned with the
            row; or DWA found no way ahead — then at ``creep_speed``; without GPS on the
            EKF's dead-reckoning, at ``creep_speed``, for at most the stop timeout)
``vision``  GPS lost in a row: goal and obstacles from vision alone (the visual navigator)
``hold``    neither source usable for ``stop_timeout`` (or the dead-reckoning too uncertain):
            brakes held, waiting for the fix or the path to come back (Nav2's recovery: wait,
            then resume); it resumes once a fix is fused and the estimate is trusted again
            (position std ≤ ``max_dead_reckoning_sigma``), or vision confirms a path
``stop``    the wait ran past ``wait_timeout`` (0: no wait, stop at once): brake, then report why
========  ====================================================================================

Each wait is an event (``"wait: …"``, ``"resume after 35.2 s: …"``); ``info['waiting']`` is 1
while holding, from which the run's metrics count ``waits`` and ``wait_time_s``
(:func:`optnav.metrics.wait_metrics`).

Every switch is an ``Action.events`` entry ``"mode A->B: reason"``; ``info['mode']`` holds
the mode's name (a key of :data:`MODES`) each tick: a categorical column of ``log.parquet``.

The local planner of the ``dwa`` mode is selectable (``hybrid.local_planner``; the mode keeps its
name), each driven by the same perception ground mapping:

* ``dwa`` (default, the paper): as above;
* ``pure_pursuit``: pure pursuit on the perceived centreline, goal ``row_lookahead`` ahead on it;
* ``nmpc``: the NMPC (``mpc`` section; its model carries the steering rate limit and, through
  the set-point lead, the servo lag; its plan never stops before the path's end, ``mpc.v_progress``)
  tracks the GPS path with the speed law's profile, capped by the steering rate (``mpc.rate_margin``)
  and by the planned turns' speed profile, in the ``gps`` mode too; in the rows its horizon's
  reference is moved onto the perceived centreline and its corridor is the perceived boundaries
  (``mpc.corridor``).

What drives the ``gps`` mode (the turns) is ``hybrid.turn_tracker``: the GPS navigator's tracker
(``gps``), the NMPC (``nmpc``), or ``auto`` (the NMPC with ``local_planner = 'nmpc'``).

``row_measurement``: each frame's lane offset and heading is also fused into the global EKF as a
row-relative measurement against the planned row map (:mod:`optnav.estimation.row_map`), with
the perception error model's spread as its covariance (:func:`row_measurement_sigma`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Literal

import numpy as np
from pydantic import Field

from optnav.config import Section
from optnav.geometry import wrap_angle
from optnav.messages import Action, EpisodeContext, Observation
from optnav.navigators.common import DWA_INFO_KEYS, DWAStep, PathMemory, SeenPath, from_frame, make_perception, speed_pid, to_frame
from optnav.navigators.gps import GPSNavigator
from optnav.navigators.waiting import FixWatch, SourceWait
from optnav.navigators.mpc import SOURCE_CODE
from optnav.planners.pure_pursuit import PurePursuit

if TYPE_CHECKING:  # for the annotations only: no import of the scenario layer at run time
    from optnav.scenario import Scenario

MODES = {"wait": 0.0, "gps": 1.0, "dwa": 2.0, "vision": 3.0, "stop": 4.0, "hold": 5.0}


class HybridConfig(Section):
    """Mode switching of the hybrid navigator (scenario section ``hybrid``)."""

    vision_timeout: float = Field(
        1.0, gt=0.0, le=30.0,
        description="no path seen for this long → GPS pure pursuit [s]; until then DWA drives on the last boundaries seen, carried by odometry (they reach ~3 m ahead, so a row's last metres are driven between the rows, not on a possibly biased recording)",
    )
    vision_confirm: int = Field(3, ge=1, le=100, description="consecutive frames with a path before DWA takes over again")
    gps_timeout: float = Field(1.0, gt=0.0, le=60.0, description="no GPS fix fused for this long → GPS lost [s]")
    stop_timeout: float = Field(30.0, gt=0.0, le=600.0, description="GPS lost and no path for this long (dead-reckoning on the headland, e.g. an RTK-float stretch through a turn) → stop [s]")
    max_dead_reckoning_sigma: float = Field(0.15, gt=0.0, le=10.0, description="dead-reckoning stops sooner once the EKF's position std exceeds this [m]")
    row_end_distance: float = Field(3.0, ge=0.0, le=50.0, description="both sources lost with a turn this close ahead on the GPS path counts as on the headland (vision ends ~1 m before the row does) [m]")
    stop_timeout_row: float = Field(5.0, gt=0.0, le=600.0, description="as stop_timeout when both were lost inside a row (DWA or vision mode): pure pursuit on the EKF's dead-reckoning at creep_speed this long, then stop [s]")
    max_offset_disagreement: float = Field(0.3, gt=0.0, le=5.0, description="vision centreline vs GPS path lateral gap that makes vision untrusted [m]")
    path_width: float | None = Field(None, gt=0.0, le=10.0, description="expected width of the seen path [m] (None: field.row_spacing, known to the farmer)")
    max_width_error: float = Field(0.15, gt=0.0, le=5.0, description="seen path width this far from path_width makes vision untrusted [m]")
    max_heading_disagreement_deg: float = Field(20.0, gt=0.0, le=180.0, description="vision vs GPS path heading gap that makes vision untrusted [deg]")
    turn_curvature: float = Field(0.25, gt=0.0, le=100.0, description="GPS path curvature within turn_lookahead that counts as a turn (pure pursuit) [1/m]")
    turn_lookahead: float = Field(1.5, ge=0.0, le=20.0, description="how far ahead on the GPS path to look for a turn [m]")
    entry_heading_deg: float = Field(10.0, gt=0.0, le=180.0, description="robot heading vs the seen centreline and vs the GPS path must both be within this to hand over to DWA (a crooked turn exit is straightened by pure pursuit first) [deg]")
    goal_corridor: float = Field(0.05, ge=0.0, le=5.0, description="the GPS goal is moved to within this of the seen centreline (vision bounds the global plan) [m]")
    blocked_timeout: float = Field(1.0, gt=0.0, le=60.0, description="DWA commanding (near) standstill this long → pure pursuit at creep_speed (on GPS, or on the EKF's dead-reckoning when GPS is lost) [s]")
    blocked_hold: float = Field(2.0, gt=0.0, le=60.0, description="after a DWA block, pure pursuit drives this long before DWA may take over again [s]")
    creep_speed: float = Field(0.3, gt=0.0, le=5.0, description="speed cap of pure pursuit after a DWA block and while dead-reckoning without GPS [m/s]")
    pp_turn_lookahead: float = Field(0.5, ge=0.0, le=20.0, description="pure-pursuit look-ahead where the GPS path ahead curves (turns) [m]; only with a fixed look-ahead (pure_pursuit.lookahead_gain = 0), a speed-scaled one shortens itself in turns; 0 = the fixed look-ahead in turns too (the paper's law, one distance throughout)")
    stop_speed: float = Field(0.03, ge=0.0, le=1.0, description="speed below which a stopping robot counts as stopped [m/s]")
    wait_timeout: float = Field(
        120.0, ge=0.0, le=3600.0,
        description="when both sources are lost past stop_timeout: hold (brakes on) this long for the GPS fix or the path to come back, then resume; past it, stop and end the run [s]; 0 = no wait (the run ends at the stop)",
    )
    local_planner: Literal["dwa", "pure_pursuit", "nmpc"] = Field(
        "dwa", description="what drives the rows from the camera: 'dwa' (the paper), 'pure_pursuit' on the perceived centreline, "
        "'nmpc' (which then also drives the turns on the GPS path, planning speed through them, unless turn_tracker says otherwise)")
    turn_tracker: Literal["auto", "gps", "nmpc"] = Field(
        "auto", description="what drives the gps mode (the turns, and row entries before the camera takes over): 'gps' the GPS "
        "navigator's tracker (pure pursuit; headland.tracker on planned turns), 'nmpc' the NMPC on the GPS path, 'auto' the "
        "NMPC with local_planner 'nmpc', else 'gps'")
    row_lookahead: float = Field(1.0, gt=0.1, le=10.0, description="local_planner 'pure_pursuit': look-ahead on the perceived centreline [m]")
    row_goal: Literal["seen", "gps_bounded", "map"] = Field(
        "seen", description="local_planner 'pure_pursuit': its goal is the perceived centreline's point row_lookahead ahead ('seen'), "
        "or the GPS path's point there moved to within goal_corridor of it ('gps_bounded', the DWA goal's rule), or ('map', with "
        "row_measurement) the planting map's centreline point there from the EKF's estimate, which the camera's row measurement "
        "and GPS correct by their covariances (the camera fused, not followed frame by frame); 'seen' where no map row is near")
    goal_max_gap: float | None = Field(
        None, gt=0.0, le=5.0,
        description="row_goal 'gps_bounded': a GPS goal farther than this from the seen centreline is kept as it is, not "
        "bounded (the camera disagrees with GPS and the row-corrected estimate by more than either's error: near row ends "
        "the view reaches the headland) [m]; None: always bounded")
    row_measurement: bool = Field(False, description="fuse each frame's lane offset and heading into the global EKF against the planned row map (off: the paper, vision only steers)")
    row_measurement_sigma_scale: float = Field(1.0, gt=0.0, le=100.0, description="multiplies the row measurement's std from the error model [-]")
    row_measurement_gate: float = Field(4.0, gt=0.0, le=100.0, description="Mahalanobis rejection threshold of a row measurement [σ]")
    map_rows_in_gps_mode: bool = Field(
        False,
        description="row_goal 'map': in the gps mode too (a camera dropout, a seen path not yet confirmed) the rover inside a "
        "mapped row and aligned with it follows the map's row from the estimate, unless a planned turn lies ahead; "
        "off: pure pursuit on the GPS path there, whose rows are the recording's (3-9 cm off the rows) and which the "
        "planned turn's exit blends into")
    row_map_beyond: float = Field(
        0.0, ge=0.0, le=10.0,
        description="the row map's lines reach this far past the row ends [m], for the row measurement and the 'map' goal: a "
        "rover coming out of a turn sees the row ahead before its rear axle is in it (0: only between the row ends)")


INFO_KEYS = DWA_INFO_KEYS + ("mode", "perc_ok", "perc_age", "gps_age", "vision_gap_m", "vision_gap_deg", "v_target_hybrid",
                             "row_fused", "mpc_solve_ms", "mpc_source", "waiting")


def row_measurement_sigma(perception, rate_hz: float) -> tuple[float, float]:
    """(offset [m], heading [rad]) std of one frame's lane measurement, from the perception error model
    (``perception.error_model`` × ``error_model_scale``; the U-Net's own fit at scale 1 when
    ``mode = 'unet'``): the spread of the fitted residual quantiles, inflated by √((1+φ)/(1−φ)), φ =
    exp(−1 / (rate · τ)) — the variance of the mean of an AR(1) sequence per sample (its errors
    persist for τ = ``error_model_tau``, so successive frames are not independent; Bar-Shalom et al.,
    *Estimation with Applications to Tracking and Navigation*, 2001, §8.2 on coloured noise). Floored at
    1 cm / 0.5 deg (the ground mapping's own resolution, the oracle's residual)."""
    from optnav.perception.modes.error_model import load_model

    params = load_model(perception.error_model)
    scale = perception.error_scale
    u = np.linspace(0.0005, 0.9995, 2000)
    lv = np.asarray(params["levels"], float)
    so = float(np.std(np.interp(u, lv, params["offset_m_quantiles"]))) * scale
    sh = float(np.std(np.interp(u, lv, params["heading_rad_quantiles"]))) * scale
    phi = math.exp(-1.0 / (rate_hz * perception.error_model_tau))
    k = math.sqrt((1.0 + phi) / (1.0 - phi))
    return max(k * so, 0.01), max(k * sh, math.radians(0.5))


class HybridNavigator:
    """Controller: GPS global path + vision/DWA local planner. Factory: ``HybridNavigator(scenario)``."""

    name = "hybrid"
    needs_camera = True
    follows_waypoints = True  # the recorded GPS path is the global plan

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        self.cfg: HybridConfig = scenario.hybrid
        self.gps = GPSNavigator(scenario, wait_for_fix=False)  # the hybrid waits for GPS or the path itself
        self.perception = self.perceive = make_perception(scenario)  # perceive: the frame → result step (a bench may wrap it)
        self.needs_image = self.perception.needs_image  # the runner's camera skips the colour render when False
        self.step_dwa = DWAStep(scenario)
        self.step_dwa.warm_up()
        self.goal_distance = float(scenario.perception.goal_distance)
        self.path_width = self.cfg.path_width or float(scenario.field.row_spacing)
        self.memory_s = scenario.visual.memory
        self.headland = scenario.headland
        self.row_sigma = row_measurement_sigma(scenario.perception, scenario.camera.rate_hz) if self.cfg.row_measurement else None
        self.mpc = None
        self.nmpc_turns = self.cfg.turn_tracker == "nmpc" or (self.cfg.turn_tracker == "auto" and self.cfg.local_planner == "nmpc")
        if self.cfg.local_planner == "nmpc" or self.nmpc_turns:
            from optnav.navigators.mpc import make_solver
            from optnav.planners.mpc.receding_horizon import RecedingHorizonTracker

            self.mpc = RecedingHorizonTracker(make_solver(scenario.mpc.solver, scenario.mpc, scenario.vehicle), scenario.mpc,
                                              scenario.vehicle, scenario.pure_pursuit)
            self.mpc.adjust = self._vision_reference

    @property
    def waypoints(self):  # not a recorder
        return None

    def reset(self, ctx: EpisodeContext) -> None:
        self.gps.reset(ctx)
        self.perception.reset(ctx.seed)  # each episode its own perception error stream
        self.dt = ctx.dt
        self.pid = speed_pid(self.scenario.pid, ctx.dt)
        self.memory = PathMemory(self.memory_s)
        self.step_dwa.reset()
        self.mode = "wait"
        self.streak = 0  # consecutive frames with a path
        self.fix = FixWatch(self.cfg.gps_timeout)
        self.lost_since: float | None = None
        self.lost_in_row = False
        self.stopping = ""
        self.wait = SourceWait(self.cfg.wait_timeout, "the GPS fix or the path")  # holding for a lost source
        self.last_steer = 0.0
        self.max_dsteer = ctx.scenario.vehicle.max_steer_rate * ctx.dt
        self.slow_since: float | None = None
        self.blocked_until = -math.inf
        self.pp = PurePursuit(self.gps.pp_cfg, ctx.scenario.vehicle)
        self.steer_model = 0.0  # the actuator's angle, modelled from the commands (headland.governor) [rad]
        self.field = ctx.field
        self.row_map = None  # built once the navsat datum ties the world frame to the earth ...
        self._row_latlon = None  # ... from the row centrelines' lat/lon, computed here (not in a control step)
        if self.cfg.row_measurement:
            f = ctx.field
            self._row_latlon = [f.latlon_of(f.path_centerline(i, spacing=0.1)) for i in range(f.n_paths)]
        self.gps.localizer.keep_history = self.cfg.row_measurement
        self._in_row = False  # this tick's horizon may be moved onto the seen row (nmpc)
        self._pose = np.zeros(3)
        self._pose_local = np.zeros(3)
        if self.mpc is not None:
            self.mpc.ref = None
            self.mpc.reset()
            self.steer_est = 0.0
            self.v_set = None
            self._mpc_tick = -1  # the tick the NMPC last commanded (a gap: its plan is stale, not a warm start)
        self._tick = 0

    # ------------------------------------------------------------------ helpers

    def _vision_state(self, obs: Observation, pose_local: np.ndarray) -> tuple[bool, str]:
        if obs.camera is not None:
            res = self.perceive(obs.camera)
            self.memory.add(SeenPath(obs.t, pose_local.copy(), res))
            self.streak = self.streak + 1 if res.ok else 0
            if res.ok and self.row_sigma is not None:
                self._fuse_row(obs.camera.t, res)
        age = self.memory.age(obs.t)
        if age > self.cfg.vision_timeout:
            return False, self.memory.last_reason or "no path detected"
        return True, ""

    def _fuse_row(self, t_frame: float, res) -> None:
        """The frame's lane offset and heading as a row-relative EKF measurement (``row_measurement``)."""
        loc = self.gps.localizer
        if self.row_map is None:
            from optnav.estimation.row_map import RowMap

            lines = []
            for ll in self._row_latlon:
                x, y = loc.navsat.to_world(ll[:, 0], ll[:, 1])
                lines.append(np.column_stack([x, y]))
            self.row_map = RowMap(lines)
        w = float(res.width) if math.isfinite(float(res.width)) else self.path_width
        if abs(w - self.path_width) > self.cfg.max_width_error:
            return  # a segmenter fooled by weeds is not a view of the row
        pose = loc.pose
        hit = self.row_map.line_at(pose[:2], 0.35 * self.path_width, self.cfg.row_map_beyond)
        if hit is None:
            return
        p0, yaw = hit
        if math.cos(yaw - float(pose[2])) < 0.0:  # driving the row the other way
            yaw += math.pi
        so, sh = self.row_sigma
        k = self.cfg.row_measurement_sigma_scale
        loc.fuse_row(t_frame, float(res.lateral_offset), float(res.heading_error), p0, yaw, k * so, k * sh,
                     gate=self.cfg.row_measurement_gate)

    def _row_pursuit(self, pose_local: np.ndarray, v: float, pose: np.ndarray | None = None, s: float = math.nan) -> tuple[float, float]:
        """Pure pursuit on the perceived centreline (``local_planner = 'pure_pursuit'``): the goal is the
        centreline point ``row_lookahead`` ahead (robot frame), or with ``row_goal = 'gps_bounded'`` the GPS
        path's point there bounded to ``goal_corridor`` of the centreline; the speed the pure-pursuit law's."""
        ld = self.cfg.row_lookahead
        if self.cfg.row_goal == "map" and pose is not None and self.row_map is not None:
            hit = self.row_map.line_at(pose[:2], 0.35 * self.path_width, self.cfg.row_map_beyond)
            if hit is not None:  # the map row's point ld ahead of the estimate's foot point, in the direction of travel
                p0, h = hit
                c, sn = math.cos(h), math.sin(h)
                if c * math.cos(float(pose[2])) + sn * math.sin(float(pose[2])) < 0.0:
                    c, sn = -c, -sn
                along = (float(pose[0]) - float(p0[0])) * c + (float(pose[1]) - float(p0[1])) * sn + ld
                out = self.pp.command(pose, np.array([float(p0[0]) + along * c, float(p0[1]) + along * sn]))
                return out.speed, out.steer
        if self.cfg.row_goal == "gps_bounded" and pose is not None and math.isfinite(s):
            path = self.gps.path
            goal_w = to_frame(pose, np.asarray(path.point_at(min(s + ld, path.length)), dtype=float)[None])[0]
            goal = self._bounded_goal(goal_w, pose_local)
            if self.cfg.goal_max_gap is not None and self._centerline_gap(goal_w, pose_local) > self.cfg.goal_max_gap:
                goal = goal_w
            out = self.pp.command(np.zeros(3), goal)
            return out.speed, out.steer
        cl = self.memory.centerline(pose_local)
        if len(cl) >= 2:
            order = np.argsort(cl[:, 0])
            goal = np.array([ld, float(np.interp(ld, cl[order, 0], cl[order, 1]))])
        else:
            goal = self.memory.goal(pose_local)
        out = self.pp.command(np.zeros(3), goal)
        return out.speed, out.steer

    # ------------------------------------------------------------------ the NMPC local planner

    def _mpc_reference(self) -> None:
        """The NMPC's reference: the GPS path with the speed law's profile, capped where the path turns faster
        than the steering actuator keeps up with (``mpc.rate_margin``); with planned turns, capped by their
        speed profile (``headland.speed_profile``) or at ``headland.speed`` inside them. The turns are the
        planned turns' spans: the planned path's curvature carries the recorded rows' noise (|κ| ~ 0.08 1/m
        in the rows), which a curvature threshold took for turns on 85 % of the path, driving the rows at
        the headland's 0.15 m/s too (max_time before the route's end)."""
        from optnav.navigators.mpc import rate_cap_of, speed_profile, turn_mask_from_curvature
        from optnav.planners.mpc.receding_horizon import PathReference

        p, v, m = self.gps.path, self.scenario.vehicle, self.scenario.mpc
        speed = speed_profile(p.s, p.curvature, v.wheelbase, self.gps.pp_cfg, min(m.v_max, v.max_speed),
                              0.5 * v.max_accel, 0.5 * v.max_decel, rate_cap_of(m, v, p.s, p.curvature))
        tr = self.gps.tracking
        spans = tr.turn_spans if self.headland.enabled else np.zeros((0, 2))
        if len(spans):
            is_turn = np.any((p.s[:, None] >= spans[None, :, 0]) & (p.s[:, None] <= spans[None, :, 1]), axis=1)
            if tr.speed is not None:
                speed = np.minimum(speed, np.interp(p.s, *tr.speed))
            else:
                speed = np.where(is_turn, np.minimum(speed, self.headland.speed), speed)
        else:
            is_turn = turn_mask_from_curvature(p.s, p.curvature)
        self.mpc.reset(PathReference.from_arrays(p.xy, np.unwrap(p.yaw), p.s, p.curvature, speed, None, None, is_turn))

    def _vision_reference(self, r: np.ndarray, s: np.ndarray, corr):
        """The horizon's reference points moved along their normals onto the perceived centreline, and the
        corridor ± half the perceived width about it, while the camera drives a row (``mpc.adjust``)."""
        if not self._in_row or self.memory.last is None:
            return r, corr
        cl = self.memory.centerline(self._pose_local)
        if len(cl) < 2:
            return r, corr
        clw = from_frame(self._pose, cl)  # the seen centreline, world frame
        c, sn = np.cos(r[:, 2]), np.sin(r[:, 2])
        dx = clw[None, :, 0] - r[:, None, 0]
        dy = clw[None, :, 1] - r[:, None, 1]
        along = c[:, None] * dx + sn[:, None] * dy
        across = -sn[:, None] * dx + c[:, None] * dy
        order = np.argsort(along, axis=1)
        off = np.array([np.interp(0.0, along[k, order[k]], across[k, order[k]]) for k in range(len(r))])
        r = r.copy()
        r[:, 0] -= sn * off
        r[:, 1] += c * off
        w = float(self.memory.last.result.width)
        half = 0.5 * (w if math.isfinite(w) else self.path_width)
        corr = np.column_stack([np.full(len(r), half), np.full(len(r), -half)])
        return r, corr

    def _mpc_command(self, pose: np.ndarray, v_meas: float, info: dict) -> tuple[float, float]:
        """(target speed, steer) from the NMPC, from the steering angle estimated through the servo model
        (:meth:`_servo_estimate`, every tick) and the last speed set-point."""
        m = self.scenario.mpc
        if self.mpc.ref is None:
            self._mpc_reference()
        if self._mpc_tick != self._tick - 1:
            self.mpc.forget_plan()  # another planner drove since its last plan
        self._mpc_tick = self._tick
        v_state = v_meas
        if self.v_set is not None:
            v_state = max(min(max(self.v_set, v_meas - m.speed_reanchor), v_meas + m.speed_reanchor), m.v_min)
        cmd = self.mpc.command(np.array([pose[0], pose[1], pose[2], v_state, self.steer_est]), self.dt)
        info["mpc_solve_ms"] = 1e3 * cmd.solve_time
        info["mpc_source"] = SOURCE_CODE[cmd.source]  # 0 plan, 1 shifted previous plan, 2 pure pursuit fallback
        return max(cmd.speed, m.v_min) if not cmd.done else cmd.speed, cmd.steer

    def _servo_estimate(self, steer_cmd: float, v_target: float) -> None:
        """The NMPC's view of the actuators after this tick's command, whoever made it: the steering angle advanced
        through the servo model (lag + rate limit: δ is not measured) and the speed set-point."""
        v = self.scenario.vehicle
        tau = v.steer_time_constant
        target = min(max(steer_cmd, -v.max_steer), v.max_steer)
        step = (target - self.steer_est) * (1.0 - math.exp(-self.dt / tau)) if tau > 0 else target - self.steer_est
        lim = v.max_steer_rate * self.dt
        self.steer_est += min(max(step, -lim), lim)
        self.v_set = v_target

    def _plausible(self) -> tuple[bool, str]:
        """Is the newest seen path as wide as the rows are apart (a segmenter fooled by weeds is not)?"""
        w = float(self.memory.last.result.width)
        if math.isfinite(w) and abs(w - self.path_width) > self.cfg.max_width_error:
            return False, f"seen path {w:.2f} m wide, expected {self.path_width:.2f} m"
        return True, ""

    def _path_checks(self, pose: np.ndarray, s: float, info: dict) -> tuple[bool, str]:
        """Before DWA takes a row: does vision agree with the GPS path, and is no turn ahead?"""
        path = self.gps.path
        # a turn ahead keeps pure pursuit in charge (turn exits); once DWA drives a row it stays
        # until vision loses the path at the row's end (the GPS goal is bounded to the row)
        if self.mode not in ("dwa", "vision") and self._turn_ahead(s, self.cfg.turn_lookahead):
            return False, "turn ahead on the GPS path"
        res = self.memory.last.result
        fx, fy = path.point_at(s).tolist()
        yaw = float(pose[2])  # to_frame's y of the one point, on floats (the same operations)
        path_y = -math.sin(yaw) * (fx - float(pose[0])) + math.cos(yaw) * (fy - float(pose[1]))
        gap = abs(float(res.lateral_offset) - path_y)
        dh = abs(wrap_angle(float(path.heading_at(s)) - float(pose[2]) - float(res.heading_error)))
        info.update(vision_gap_m=gap, vision_gap_deg=math.degrees(dh))
        if self.mode in ("dwa", "vision"):
            # in a row the camera is trusted over the recording (which can bend near row ends
            # where it was recorded in RTK float); plausibility (width) still applies
            return True, ""
        if gap > self.cfg.max_offset_disagreement:
            return False, f"vision centreline {gap:.2f} m off the GPS path"
        if math.degrees(dh) > self.cfg.max_heading_disagreement_deg:
            return False, f"vision heading {math.degrees(dh):.0f} deg off the GPS path"
        return True, ""

    def _turn_ahead(self, s: float, distance: float) -> bool:
        path = self.gps.path
        ds = np.linspace(s, min(s + distance, path.length), 8)
        return bool(np.max(np.abs(path.curvature_at(ds))) > self.cfg.turn_curvature)

    def _pursuit(self, pose: np.ndarray, s: float, v: float) -> tuple[float, float]:
        """Pure pursuit on the GPS path at speed ``v`` [m/s], with a short look-ahead where it curves.

        A speed-scaled look-ahead (``pure_pursuit.lookahead_gain`` > 0, the paper-gps tuning
        0.4 m + 0.6 s·v) is used as the GPS navigator uses it: it shortens in the slow turns
        by itself. A fixed one is swapped for ``pp_turn_lookahead`` where a turn is ahead, so
        the 1 m headland turns are not cut (a cut turn exits the arc tens of degrees off the row),
        unless ``pp_turn_lookahead`` is 0: the paper's one fixed distance throughout.
        """
        path = self.gps.path
        c = self.pp.cfg
        hl = getattr(self, "headland", None)  # (a navigator built without reset in a unit test has none)
        turn_ld = hl.lookahead if hl is not None and hl.enabled else None
        if hl is not None and hl.enabled and hl.tracker == "feedforward" and self.gps.tracking.planned_turn_ahead(s, max(c.lookahead, turn_ld or 0.0)):
            return self._turn_feedforward(pose, s, v)
        if turn_ld is not None and self.gps.tracking.planned_turn_ahead(s, max(c.lookahead, turn_ld)):
            ld = turn_ld  # a planned turn (not the recording's curves elsewhere): its own look-ahead (headland.lookahead)
        elif c.lookahead_gain > 0.0:
            ld = self.pp.lookahead_distance(max(v, 0.0))
        else:
            swap = self.cfg.pp_turn_lookahead > 0.0 and self._turn_ahead(s, c.lookahead)
            ld = self.cfg.pp_turn_lookahead if swap else c.lookahead
        goal = path.point_at(min(s + ld, path.length))
        out = self.pp.command(pose, goal)
        return out.speed, out.steer

    def _turn_feedforward(self, pose: np.ndarray, s: float, v: float) -> tuple[float, float]:
        """(target speed, steer) on a planned turn with ``headland.tracker = 'feedforward'``: the plan's curvature
        read ahead by the actuator's lag and one tick, plus feedback on the offset from and heading to the path
        (:func:`optnav.planners.feedforward.feedforward_steer`); the speed the pure-pursuit law's for that steer."""
        from optnav.planners.feedforward import feedforward_steer, read_ahead
        from optnav.planners.pure_pursuit import speed_law

        path, hl, veh = self.gps.path, self.headland, self.scenario.vehicle
        fx, fy = path.point_at(s).tolist()
        h = float(path.heading_at(s))
        dx, dy = float(pose[0]) - fx, float(pose[1]) - fy
        lateral = -math.sin(h) * dx + math.cos(h) * dy
        kappa = self.gps.tracking.planned_curvature(s + read_ahead(v, veh.steer_time_constant, self.dt, hl.ff_preview))
        steer = feedforward_steer(kappa, lateral, float(wrap_angle(float(pose[2]) - h)), veh.wheelbase, hl.ff_distance, hl.ff_damping)
        steer = min(max(steer, -veh.max_steer), veh.max_steer)
        c = self.pp.cfg
        return speed_law(steer, c.speed_gain, c.v_min, min(c.v_max, veh.max_speed)), steer

    def _governor(self, s: float, steer: float) -> float:
        """``headland.governor``: the speed cap [m/s] on a planned turn from the actuator's modelled angle (first-order
        lag and rate limit, driven by this tick's command ``steer``) and the plan's angle ``governor_preview`` ahead
        (:func:`optnav.planners.feedforward.governed_speed`); inf off the planned turns."""
        from optnav.planners.feedforward import governed_speed

        veh, hl = self.scenario.vehicle, self.headland
        tau = veh.steer_time_constant
        step = (steer - self.steer_model) * (1.0 - math.exp(-self.dt / tau)) if tau > 0 else steer - self.steer_model
        self.steer_model += min(max(step, -self.max_dsteer), self.max_dsteer)
        if not (math.isfinite(s) and self.gps.tracking.planned_turn_ahead(s, hl.governor_preview)):
            return math.inf
        ahead = math.atan(veh.wheelbase * self.gps.tracking.planned_curvature(s + hl.governor_preview))
        return governed_speed(ahead, self.steer_model, hl.governor_preview, veh.max_steer_rate, tau)

    def _aligned_with_path(self, pose: np.ndarray, s: float) -> tuple[bool, float]:
        """Robot heading vs the GPS path heading at ``s`` within ``entry_heading_deg``? (and the gap [deg])."""
        if not math.isfinite(s):
            return False, math.nan
        dh = abs(math.degrees(wrap_angle(float(self.gps.path.heading_at(s)) - float(pose[2]))))
        return dh <= self.cfg.entry_heading_deg, dh

    def _bounded_goal(self, goal: np.ndarray, pose_local: np.ndarray) -> np.ndarray:
        """Move the GPS goal laterally to within ``goal_corridor`` of the centreline vision sees.

        A recorded path can be tens of cm off the row (an RTK-float stretch while recording);
        the rows are where the camera says they are.
        """
        cl = self.memory.centerline(pose_local)
        if len(cl) < 2:
            return goal
        order = np.argsort(cl[:, 0])
        yc = float(np.interp(goal[0], cl[order, 0], cl[order, 1]))
        w = self.cfg.goal_corridor
        return np.array([goal[0], min(max(goal[1], yc - w), yc + w)])

    def _centerline_gap(self, goal: np.ndarray, pose_local: np.ndarray) -> float:
        """Lateral gap [m] between a robot-frame goal and the seen centreline at its distance ahead."""
        cl = self.memory.centerline(pose_local)
        if len(cl) < 2:
            return math.inf
        order = np.argsort(cl[:, 0])
        return abs(float(goal[1]) - float(np.interp(goal[0], cl[order, 0], cl[order, 1])))

    def _switch(self, new: str, reason: str, events: list[str]) -> None:
        if new != self.mode:
            events.append(f"mode {self.mode}->{new}: {reason}")
            if new in ("gps", "stop"):
                self.streak = 0  # DWA again only after vision_confirm fresh frames
            self.slow_since = None
            self.step_dwa.release()  # a new mode plans afresh, not with the last mode's held plan
            self.mode = new

    def _hold_check(self, t: float, gps_ok: bool, confirmed: bool, info: dict, events: list[str]) -> None:
        """Holding for a lost source: resume once a fix is fused and the estimate is trusted (or
        vision confirms a path), give up past ``wait_timeout``, else keep waiting."""
        sigma = float(info.get("est_sigma_m", math.nan))
        trusted = gps_ok and sigma <= self.cfg.max_dead_reckoning_sigma
        back = f"GPS fix back (position std {sigma:.2f} m)" if trusted else ("path seen again" if confirmed else "")
        outcome = self.wait.check(t, back, events)
        if outcome == "resume":
            self.stopping, self.lost_since = "", None
        elif outcome == "give up":
            self.stopping = self.wait.reason

    def _both_lost(self, t: float, s: float, vis_reason: str, info: dict, events: list[str]) -> tuple[str, str]:
        """GPS and vision both lost: dead-reckon along the GPS path for a while, then hold (or stop)."""
        if self.lost_since is None:
            # at a row's end vision is lost on purpose: the turn ahead is dead-reckoned
            in_row = self.mode in ("dwa", "vision") and not self._turn_ahead(s, self.cfg.row_end_distance)
            self.lost_since, self.lost_in_row = t, in_row
        limit = self.cfg.stop_timeout_row if self.lost_in_row else self.cfg.stop_timeout
        sigma = float(info.get("est_sigma_m", math.nan))
        where = "in a row" if self.lost_in_row else "on the headland"
        lost = ""
        if t - self.lost_since >= limit:
            lost = f"GPS lost and {vis_reason or 'no path'} for {limit:.1f} s {where}"
        elif sigma > self.cfg.max_dead_reckoning_sigma:
            lost = (f"GPS lost and {vis_reason or 'no path'} {where}: dead-reckoning std {sigma:.2f} m "
                    f"> {self.cfg.max_dead_reckoning_sigma:.2f} m after {t - self.lost_since:.1f} s")
        if lost and self.cfg.wait_timeout > 0.0:  # brakes held, and wait for a source to come back
            self.wait.start(t, lost, events)
            return "hold", lost
        elif lost:
            self.stopping = lost
            return "stop", self.stopping
        else:  # coast on the EKF's dead-reckoning along the GPS path for a moment
            return "gps", f"GPS lost and {vis_reason or 'no path'}: dead-reckoning"

    # ------------------------------------------------------------------ protocol

    def step(self, obs: Observation) -> Action:
        a_gps = self.gps.step(obs)
        loc = self.gps.localizer
        info = {k: math.nan for k in INFO_KEYS}
        info.update(a_gps.info)
        events = list(a_gps.events)
        if not loc.ready or self.gps.path is None:
            info.update(mode="wait", waiting=0.0)
            return Action(motor=0.0, steer=0.0, info=info, events=tuple(events))

        t = obs.t
        pose_local = loc.local.pose
        pose = loc.pose
        v_est = loc.speed
        gps_ok = self.fix.ok(t, loc.counters)
        vis_ok, vis_reason = self._vision_state(obs, pose_local)
        info.update(gps_age=min(self.fix.age(t), 1e3), perc_age=min(self.memory.age(t), 1e3), perc_ok=float(vis_ok))

        if a_gps.done:
            self._switch("stop", a_gps.stop_reason, events)
            return Action(motor=0.0, steer=self.last_steer, info=info, events=tuple(events), done=True,
                          stop_reason=a_gps.stop_reason)

        s = float(info.get("path_s", math.nan))
        self._switch(*self._choose_mode(t, s, pose, gps_ok, vis_ok, vis_reason, info, events), events)
        info["mode"] = self.mode
        info["waiting"] = float(self.mode == "hold")

        if self.mode in ("hold", "stop"):
            v_target, steer = 0.0, self.last_steer  # brakes: the speed loop holds 0 m/s
            if self.mode == "stop" and abs(v_est) <= self.cfg.stop_speed:
                return Action(motor=0.0, steer=steer, info=info, events=tuple(events), done=True,
                              stop_reason=f"stopped safely: {self.stopping}")
        elif self.mode == "gps":
            v_target, steer = self._gps_command(t, s, pose, v_est, gps_ok, info)
        elif self.cfg.local_planner == "pure_pursuit":
            v_target, steer = self._row_pursuit(pose_local, v_est, pose if self.mode == "dwa" else None, s)
        elif self.cfg.local_planner == "nmpc" and self.mode == "dwa":
            self._in_row, self._pose, self._pose_local = True, pose, pose_local
            v_target, steer = self._mpc_command(pose, v_est, info)
        else:
            v_target, steer = self._dwa_command(t, s, pose, pose_local, v_est, info)
        steer = min(max(steer, self.last_steer - self.max_dsteer), self.last_steer + self.max_dsteer)
        self.last_steer = steer
        v_target = min(v_target, self.gps.tracking.planned_speed(s))  # headland.speed_profile: slow where the plan's curvature changes
        if self.headland.governor:
            v_target = min(v_target, self._governor(s, steer))
        if self.mpc is not None:
            self._servo_estimate(steer, v_target)
        self._tick += 1
        info["v_target_hybrid"] = v_target
        info["row_fused"] = float(loc.counters.row_fused)
        motor = self.pid.step(v_target, v_est, self.dt)
        return Action(motor=motor, steer=steer, info=info, events=tuple(events))

    def _choose_mode(self, t: float, s: float, pose: np.ndarray, gps_ok: bool, vis_ok: bool, vis_reason: str, info: dict,
                     events: list[str]) -> tuple[str, str]:
        """This tick's mode and why: vision is trusted only when plausible, in agreement with the
        GPS path and aligned with the row; a wait in progress is checked; both sources lost is
        :meth:`_both_lost`."""
        if vis_ok:
            vis_ok, why = self._plausible()
            vis_reason = why or vis_reason
        if vis_ok and gps_ok:
            agree, why = self._path_checks(pose, s, info)
            if not agree:
                vis_ok, vis_reason = False, why
        if vis_ok and self.mode not in ("dwa", "vision"):
            # hand over once pure pursuit has pointed the robot roughly along the row it sees
            # (vision's heading error and the GPS path's heading), so DWA never starts crooked
            # at a row entry where its arcs would all clip the first plants
            dh = abs(math.degrees(float(self.memory.last.result.heading_error)))
            # — with GPS lost too: the EKF dead-reckons the pose along the recorded path, and a
            # turn lost in mid-arc must not be taken for a row
            aligned, dh_path = self._aligned_with_path(pose, s)
            if self._turn_ahead(s, self.cfg.turn_lookahead):
                vis_ok, vis_reason = False, "turn ahead on the GPS path"
            elif self.headland.enabled and self.headland.settle and self.gps.tracking.planned_turn_ahead(s, 0.0):
                vis_ok, vis_reason = False, "settling onto the row line after a planned turn"
            elif dh > self.cfg.entry_heading_deg or not aligned:
                vis_ok, vis_reason = False, f"path detected, aligning with the row first ({max(dh, dh_path):.0f} deg off)"
        if t < self.blocked_until:
            vis_ok, vis_reason = False, "DWA blocked: no way ahead between the boundaries"
        confirmed = vis_ok and (self.mode in ("dwa", "vision") or self.streak >= self.cfg.vision_confirm)
        self._hold_check(t, gps_ok, confirmed, info, events)
        if self.wait.active:
            new, reason = "hold", self.wait.reason
        elif self.stopping:
            new, reason = "stop", self.stopping
        elif gps_ok and confirmed:
            new, reason = "dwa", ("path detected" if self.mode != "vision" else "GPS back")
        elif gps_ok:
            new, reason = "gps", (vis_reason if not vis_ok else "waiting for a steady path")
        elif confirmed:
            new, reason = "vision", f"GPS lost (no fix for {self.fix.age(t):.1f} s)"
        else:
            new, reason = self._both_lost(t, s, vis_reason, info, events)
        if new != "gps" or gps_ok:
            self.lost_since = None if (gps_ok or confirmed) else self.lost_since
        return new, reason

    def _gps_command(self, t: float, s: float, pose: np.ndarray, v_est: float, gps_ok: bool, info: dict) -> tuple[float, float]:
        """(target speed, steer) in the ``gps`` mode: the NMPC (local_planner 'nmpc'), else pure pursuit on
        the GPS path (the headland's speed in a planned turn); at ``creep_speed`` on dead-reckoning or after a DWA block."""
        if self.nmpc_turns and gps_ok and t >= self.blocked_until:
            self._in_row = False
            v_target, steer = self._mpc_command(pose, v_est, info)
        elif self._on_map_row(pose, s):
            v_target, steer = self._row_pursuit(np.zeros(3), v_est, pose, s)
        else:
            v_target, steer = self._pursuit(pose, s, v_est)
            if self.headland.enabled and not self.headland.speed_profile and self._turn_ahead(s, self.cfg.turn_lookahead):
                v_target = min(v_target, self.headland.speed)  # the planned turn's speed
        if not gps_ok or t < self.blocked_until:
            # dead-reckoning on the EKF, or after a DWA block: slowly along the recorded path
            v_target = min(v_target, self.cfg.creep_speed)
        return v_target, steer

    def _on_map_row(self, pose: np.ndarray, s: float) -> bool:
        """``map_rows_in_gps_mode``: inside a mapped row (between its ends), heading along it within
        ``entry_heading_deg``, and no planned turn starting within ``turn_lookahead`` ahead (a turn's exit blend
        behind the rover does not count)?"""
        if not (self.cfg.map_rows_in_gps_mode and self.cfg.row_goal == "map" and self.row_map is not None and math.isfinite(s)):
            return False
        hit = self.row_map.line_at(pose[:2], 0.35 * self.path_width)
        if hit is None:
            return False
        if abs(math.cos(hit[1] - float(pose[2]))) < math.cos(math.radians(self.cfg.entry_heading_deg)):
            return False
        sp = self.gps.tracking.turn_spans
        return not (len(sp) and bool(np.any((sp[:, 0] <= s + self.cfg.turn_lookahead) & (sp[:, 1] >= s))))

    def _dwa_command(self, t: float, s: float, pose: np.ndarray, pose_local: np.ndarray, v_est: float, info: dict) -> tuple[float, float]:
        """(target speed, steer) from the DWA: toward the GPS goal bounded to the seen row (``dwa``) or the seen
        goal (``vision``), between the boundaries seen; a DWA that stands still ``blocked_timeout`` hands over."""
        self.step_dwa.last_steer = self.last_steer
        held = self.step_dwa.held(t)  # a plan is held over dwa.interval: the goal and obstacles only when it plans
        if held is not None:
            plan, dinfo = held
        else:
            if self.mode == "dwa":
                path = self.gps.path
                goal_w = path.point_at(min(s + self.goal_distance, path.length))
                goal = self._bounded_goal(to_frame(pose, np.asarray(goal_w, dtype=float)[None])[0], pose_local)
            else:
                goal = self.memory.goal(pose_local)
            obstacles = self.memory.obstacles(t, pose_local, self.step_dwa.cfg.obstacle_pad)
            plan, dinfo = self.step_dwa(v_est, goal, obstacles, t)
        info.update(dinfo)
        if plan.v < 0.05:
            self.slow_since = t if self.slow_since is None else self.slow_since
            if t - self.slow_since >= self.cfg.blocked_timeout:
                # pure pursuit at creep speed (on GPS, or on the EKF's dead-reckoning in vision
                # mode, bounded by stop_timeout_row) moves the robot before DWA tries again
                self.blocked_until = t + self.cfg.blocked_hold
                self.streak = 0
        else:
            self.slow_since = None
        return plan.v, plan.steer
