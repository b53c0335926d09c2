"""When an episode ends (:mod:`optnav.experiments.episode`'s termination part, Gymnasium's terms).

:func:`is_terminated` — the task ended: the controller says done, or the robot crossed the end of
the route (:class:`EndGate`); :func:`is_truncated` — cut short from outside the task: the state
stopped being finite, no progress along the route for ``sim.stuck_time`` (:class:`ProgressChecker`,
Nav2's progress checker), or ``max_time`` (default :func:`default_max_time`). Each returns the
reason (``metrics['stop_reason']``) or "".
"""

from __future__ import annotations

import math

import numpy as np

from optnav.geometry import Polyline
from optnav.messages import Action, TrueState

MAX_TIME_FACTOR = 3.0  # default max_time = factor × route length / slowest reference speed + slack
MAX_TIME_SLACK = 20.0  # [s]
END_LATERAL = 1.0  # [m] the end-of-route gate is this wide either side of the route's end
END_WINDOW = 3.0  # [m] the gate only opens within this arc length of the end

ROUTE_END = "route end reached"  # stop reasons the env (optnav.envs) tells apart
PATH_END = "path end reached"  # a navigator's own path ended (gps, stanley, mpc, hybrid: Action.stop_reason)
MAX_TIME = "max_time"


def default_max_time(route) -> float:
    """Route length / slowest positive reference speed × MAX_TIME_FACTOR + MAX_TIME_SLACK [s]."""
    speeds = np.asarray(route.speed, dtype=float)
    positive = speeds[speeds > 0]
    v_min = float(positive.min()) if len(positive) else 0.3
    length = float(route.s[-1] - route.s[0])
    return MAX_TIME_FACTOR * length / v_min + MAX_TIME_SLACK


class EndGate:
    """Detects the robot crossing the end of the route, cheaply (a few float ops per tick).

    Progress along the route is its nearest sample within ``window`` metres ahead of the last
    one (never backwards), refreshed every ``stride`` ticks, so a route that passes near its
    own end earlier (coverage routes come back past the start) cannot trigger the gate early.
    """

    def __init__(self, route, stride: int = 5, window: float = 2.5) -> None:
        xy = np.asarray(route.xy, dtype=float)
        self.line = Polyline(xy, route.s)
        self.s = self.line.s
        self.window = (0.0, window)
        self.idx = 0
        self.stride = stride
        self.count = 0
        self.ex, self.ey = float(xy[-1, 0]), float(xy[-1, 1])
        yaw_end = float(route.yaw[-1])
        self.tx, self.ty = math.cos(yaw_end), math.sin(yaw_end)
        self.open = self.s[-1] - self.s[0] <= END_WINDOW
        self._along = (self.s - self.s[0]).tolist()

    @property
    def along(self) -> float:
        """Progress: arc length of the current match from the route's start [m]."""
        return self._along[self.idx]

    def _advance(self, x: float, y: float) -> None:
        i = self.line.nearest((x, y), self.idx, self.window)
        self.idx = i
        self.open = self.s[-1] - self.s[i] <= END_WINDOW

    def reached(self, x: float, y: float) -> bool:
        self.count += 1
        if self.count >= self.stride:
            self.count = 0
            self._advance(x, y)
        if not self.open:
            return False
        dx, dy = x - self.ex, y - self.ey
        along = dx * self.tx + dy * self.ty
        lateral = -dx * self.ty + dy * self.tx
        return along >= 0.0 and abs(lateral) <= END_LATERAL


class ProgressChecker:
    """Nav2's progress checker (``nav2_controller::SimpleProgressChecker``), along the route:
    the robot must advance ``distance`` metres of route arc length within every ``window``
    seconds, or it is stuck. Progress is the end gate's forward-only match on the route
    (:class:`EndGate`), so driving in circles or away from the route is no progress."""

    def __init__(self, window: float | None, distance: float) -> None:
        self.window = math.inf if window is None else float(window)
        self.distance = float(distance)
        self.t_ref = 0.0  # when the robot last made progress [s]
        self.s_ref = 0.0  # ... and where it was along the route then [m]

    def stalled(self, t: float, s: float) -> float:
        """Seconds without progress at time ``t`` [s] with the robot at arc length ``s`` [m]
        if that is at least the window, else 0."""
        if s >= self.s_ref + self.distance:
            self.t_ref, self.s_ref = t, s
            return 0.0
        waited = t - self.t_ref
        return waited if waited >= self.window - 1e-9 else 0.0


def stuck_reason(waited: float, checker: ProgressChecker, truth: TrueState, gate: EndGate, action: Action, motor: float, mode) -> str:
    """``stuck: …`` — where (x, y, arc length), in which mode, commanding what."""
    s, total = gate.along, gate.s[-1] - gate.s[0]
    where = f"at x = {truth.x:.2f} m, y = {truth.y:.2f} m, {s:.1f} m of the route's {total:.1f} m"
    said = f"mode '{mode}', " if mode is not None else ""
    cmd = f"commanding motor {motor:+.2f}, steer {math.degrees(action.steer):+.1f}°"
    v_target = action.info.get("v_target") if action.info else None
    if isinstance(v_target, (int, float)) and math.isfinite(v_target):
        cmd += f", v_target {v_target:.2f} m/s"
    return (
        f"stuck: less than {checker.distance:g} m of progress along the route in {waited:.1f} s "
        f"(sim.stuck_time) {where}, {said}{cmd}; speed {truth.vx:.2f} m/s"
    )


def nan_state(truth: TrueState) -> bool:
    return truth.x != truth.x or truth.y != truth.y  # NaN: the physics blew up


def is_terminated(action: Action, truth: TrueState, gate: EndGate) -> str:
    """The task ended: the reason, else "". ``truth`` is the state after the tick's physics step."""
    if action.done:  # the controller finished its route or stopped safely (no physics step then)
        return action.stop_reason or "controller done"
    if gate.reached(truth.x, truth.y):  # False for a NaN state (its comparisons are false)
        return ROUTE_END
    return ""


def is_truncated(
    truth: TrueState, k: int, max_ticks: int, dt: float, progress: ProgressChecker, gate: EndGate,
    action: Action, motor: float, controller=None,
) -> str:
    """Cut short from outside the task after tick ``k`` (period ``dt`` [s]): the reason, else ""."""
    if nan_state(truth):
        return "state not finite"
    waited = progress.stalled((k + 1) * dt, gate.along)
    if waited:
        return stuck_reason(waited, progress, truth, gate, action, motor, controller_mode(controller, action))
    if k + 1 >= max_ticks:
        return MAX_TIME
    return ""


def controller_mode(controller, action: Action):
    """The controller's mode for a message: its ``mode`` name if it has one, else ``info['mode']``."""
    mode = getattr(controller, "mode", None)
    if isinstance(mode, str):
        return mode
    return action.info.get("mode") if action.info else None
