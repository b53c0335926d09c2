"""Pure pursuit's tick on a path for the GPS navigator: the goal compiled (numba), the law on floats.

:func:`pursue_goal` is :meth:`optnav.planners.pure_pursuit.PurePursuit.goal_on_path` (look-ahead
l_d(v); the path's point l_d of arc length beyond the foot point, straight on past the path's end)
and the first half of :meth:`~optnav.planners.pure_pursuit.PurePursuit.command` (that goal in the
robot frame, α = atan2(y_g, x_g)) as one function over the path's arrays
(:func:`optnav.planners.path_kernels.columns`), the reference's operations in its order.
:func:`steer_and_speed` is the rest of ``command`` (δ = atan2(2 L sin α, l) clipped to ±δ_max and
rate-limited from the last command, v = clip(k/|δ|, v_min, v_max)) on plain floats: it needs the
goal's distance ``math.hypot``, and CPython's differs from the C library's that numba calls in the
last bit now and then, which a closed loop carries on. Together: the reference's numbers bit for
bit (``tests/navigators/test_tick_fast_paths.py``); the Python methods stay the reference.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# the (9,) parameter vector of pursue_goal and steer_and_speed
P_LOOKAHEAD, P_GAIN, P_LD_MAX, P_SPEED_GAIN, P_V_MIN, P_V_MAX, P_WHEELBASE, P_MAX_STEER, P_MAX_RATE = range(9)


def parameters(cfg, vehicle) -> np.ndarray:
    """The (9,) vector :func:`pursue_goal` and :func:`steer_and_speed` read, from a :class:`~optnav.planners.pure_pursuit.PurePursuitConfig` and the vehicle."""
    return np.array([cfg.lookahead, cfg.lookahead_gain, max(cfg.lookahead_max, cfg.lookahead), cfg.speed_gain, cfg.v_min,
                     min(cfg.v_max, vehicle.max_speed), vehicle.wheelbase, vehicle.max_steer, vehicle.max_steer_rate], dtype=float)


@njit(cache=True)
def _along(s: np.ndarray, v: np.ndarray, sq: float) -> float:
    """``v`` at arc length ``sq`` (clamped), linear between samples (:meth:`optnav.geometry.Path.along`)."""
    n = s.shape[0]
    sq = min(max(sq, s[0]), s[n - 1])
    i = min(max(np.searchsorted(s, sq, side="right") - 1, 0), n - 2)
    s0 = s[i]
    t = min(max((sq - s0) / (s[i + 1] - s0), 0.0), 1.0)
    return v[i] + t * (v[i + 1] - v[i])


@njit(cache=True)
def pursue_goal(cols: np.ndarray, p: np.ndarray, s_foot: float, speed: float, x: float, y: float,
                yaw: float) -> tuple[float, float, float]:
    """(goal x, goal y [m, robot frame], α [rad]) of the path's point l_d(``speed``) beyond ``s_foot`` [m]
    seen from the pose (``x``, ``y`` [m], ``yaw`` [rad]); ``cols`` (5, N) the path (x, y, s, cos, sin of
    the heading), ``p`` :func:`parameters`. The steering law that follows needs ``math.hypot`` of the
    goal, which CPython computes more exactly than the C library numba calls: :func:`steer_and_speed`."""
    xs, ys, s, cos_yaw, sin_yaw = cols[0], cols[1], cols[2], cols[3], cols[4]
    length = s[s.shape[0] - 1] - s[0]  # Polyline.length
    ld = min(p[P_LOOKAHEAD] + p[P_GAIN] * max(speed, 0.0), p[P_LD_MAX])
    target = s_foot + ld
    if target <= length:
        gxw = _along(s, xs, target)
        gyw = _along(s, ys, target)
    else:
        ex = _along(s, xs, length)
        ey = _along(s, ys, length)
        h = math.atan2(_along(s, sin_yaw, length), _along(s, cos_yaw, length))
        extra = target - length
        gxw = ex + extra * math.cos(h)
        gyw = ey + extra * math.sin(h)
    dx, dy = gxw - x, gyw - y
    gx = math.cos(yaw) * dx + math.sin(yaw) * dy
    gy = -math.sin(yaw) * dx + math.cos(yaw) * dy
    return gx, gy, math.atan2(gy, gx)


def steer_and_speed(p: np.ndarray, gx: float, gy: float, alpha: float, last_steer: float | None, dt: float) -> tuple[float, float, float]:
    """(δ [rad], target speed [m/s], goal distance [m]) toward the robot-frame goal of :func:`pursue_goal`:
    :meth:`~optnav.planners.pure_pursuit.PurePursuit.command`'s law on plain floats (``p`` as a list)."""
    ld = max(math.hypot(gx, gy), 1e-6)
    steer = math.atan2(2.0 * p[P_WHEELBASE] * math.sin(alpha), ld)
    d_max = p[P_MAX_STEER]
    steer = min(max(steer, -d_max), d_max)
    if last_steer is not None:
        step = p[P_MAX_RATE] * dt
        steer = min(max(steer, last_steer - step), last_steer + step)
    v_max = p[P_V_MAX]
    v = v_max if abs(steer) < 1e-9 else min(max(p[P_SPEED_GAIN] / abs(steer), p[P_V_MIN]), v_max)
    return steer, v, ld
