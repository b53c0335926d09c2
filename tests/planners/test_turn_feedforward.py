"""Steering on a planned turn with the plan's curvature fed forward (optnav.planners.feedforward, issue 27):
a slow, lagging, rate-limited actuator leaves the turn closer to the row line than with pure pursuit."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pyclothoids")

from optnav.models.vehicle import VehicleParams  # noqa: E402
from optnav.planners.feedforward import feedforward_steer, read_ahead  # noqa: E402
from optnav.planners.headland import limits, plan_arc_turn  # noqa: E402
from optnav.planners.pure_pursuit import PurePursuit  # noqa: E402
from optnav.planners.speed_profile import turn_speed_profile  # noqa: E402

RATE = math.radians(16.2)  # the calibrated medoid's linear actuator at the wheels [rad/s]
TAU, DT = 0.16, 0.05  # the field set's slower lags [s]; the 20 Hz control tick [s]
MARGIN, V_PLAN, V_MAX, ACCEL = 0.99, 0.15, 0.8, 0.3
ROW = 4.0  # straight row before and after the turn [m]


def row_bulb_row():
    """(points (N, 2) [m], arc length (N,), curvature (N,), s where the turn ends [m], speed (N,) [m/s]): ROW of
    row, the skip-one bulb turn (rows 1.94 m apart) planned for V_PLAN, ROW of row back; the speed profile on it."""
    v = VehicleParams()
    km, sm = limits(v.wheelbase, v.max_steer, RATE, V_PLAN, MARGIN)
    turn = plan_arc_turn(np.array([0.0, 0.0, 0.0]), np.array([0.0, 1.94, math.pi]), 1.0, km, sm, 0.01)
    ds = 0.01
    before = np.column_stack([np.arange(-ROW, 0.0, ds) + turn.xy[0, 0], np.full(int(round(ROW / ds)), turn.xy[0, 1])])
    after = turn.xy[-1] + np.arange(ds, ROW, ds)[:, None] * np.array([math.cos(turn.yaw[-1]), math.sin(turn.yaw[-1])])
    xy = np.vstack([before, turn.xy, after])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    kappa = np.concatenate([np.zeros(len(before)), turn.curvature, np.zeros(len(after))])
    speed = turn_speed_profile(s, kappa, v.wheelbase, RATE, MARGIN, V_MAX, V_PLAN, ACCEL, 0.5, 0.25)
    return v, xy, s, kappa, s[len(before) + len(turn.xy) - 1], speed


def drive(law: str, sign: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Drive the path with a rear-axle kinematic bicycle whose wheels follow the command through a first-order
    lag TAU and the rate limit RATE, at the profile's speed: (arc length of the foot points, lateral error [m])."""
    v, xy, s, kappa, _, speed = row_bulb_row()
    heading = np.unwrap(np.arctan2(*np.gradient(xy, axis=0).T[::-1]))
    pp = PurePursuit(vehicle=v)
    x, y, yaw, delta = float(xy[0, 0]), float(xy[0, 1]), 0.0, 0.0
    i, out_s, out_e = 0, [], []
    for _ in range(20000):
        lo, hi = max(i - 50, 0), min(i + 200, len(xy))
        i = lo + int(np.argmin(np.hypot(xy[lo:hi, 0] - x, xy[lo:hi, 1] - y)))
        if i >= len(xy) - 60:
            break
        h = heading[i]
        e = -math.sin(h) * (x - xy[i, 0]) + math.cos(h) * (y - xy[i, 1])
        u = float(np.interp(s[i], s, speed))
        if law == "pure_pursuit":  # headland.lookahead = 0.5 m, field-best's before this part
            g = xy[min(i + 50, len(xy) - 1)]
            cmd = pp.command((x, y, yaw), g).steer
        else:
            k = float(np.interp(s[i] + read_ahead(u, TAU, DT, 0.0), s, kappa))
            cmd = feedforward_steer(k, sign * e, sign * math.atan2(math.sin(yaw - h), math.cos(yaw - h)), v.wheelbase, 0.6, 0.9)
        cmd = min(max(cmd, -v.max_steer), v.max_steer)
        step = (cmd - delta) * (1.0 - math.exp(-DT / TAU))
        delta += min(max(step, -RATE * DT), RATE * DT)
        x += u * math.cos(yaw) * DT
        y += u * math.sin(yaw) * DT
        yaw += u * math.tan(delta) / v.wheelbase * DT
        out_s.append(s[i])
        out_e.append(e)
    return np.array(out_s), np.array(out_e)


def exit_error(law: str, sign: float = 1.0) -> float:
    """Largest |lateral error| [m] over the turn's end and the 2 m of row after it (where the row's first plants are)."""
    _, _, _, _, s_end, _ = row_bulb_row()
    s, e = drive(law, sign)
    at = (s >= s_end) & (s <= s_end + 2.0)
    assert at.any()
    return float(np.max(np.abs(e[at])))


def test_feedforward_leaves_the_turn_closer_to_the_row_line_than_pure_pursuit():
    """With the 16°/s, 0.16 s actuator, pure pursuit at 0.5 m exits the planned bulb more than a centimetre off
    the row line; the plan's curvature fed forward (read ahead by the lag) plus feedback exits within half a
    centimetre, at least 3× closer."""
    pp, ff = exit_error("pure_pursuit"), exit_error("feedforward")
    assert pp > 0.01  # the failure the field set showed is there to be fixed
    assert ff < 0.005
    assert ff < pp / 3.0


def test_the_feedforward_tracks_the_whole_turn():
    """Through the whole turn the feedforward law stays within 3 cm of the plan."""
    s, e = drive("feedforward")
    assert np.max(np.abs(e)) < 0.03


def test_a_sign_flipped_feedback_does_not_track():
    """The feedback's sign is what holds the rover on the path: flipped, it runs off by decimetres."""
    _, e = drive("feedforward", sign=-1.0)
    assert np.max(np.abs(e)) > 0.1


def test_the_feedback_steers_back_toward_the_path():
    """Left of the path (e > 0) or heading left of it (θ > 0) on a straight: steer right (δ < 0); no error: no steer."""
    L = 0.75
    assert feedforward_steer(0.0, 0.05, 0.0, L, 0.6, 0.9) < 0.0
    assert feedforward_steer(0.0, -0.05, 0.0, L, 0.6, 0.9) > 0.0
    assert feedforward_steer(0.0, 0.0, 0.1, L, 0.6, 0.9) < 0.0
    assert feedforward_steer(0.8, 0.0, 0.0, L, 0.6, 0.9) == pytest.approx(math.atan(L * 0.8))
    assert read_ahead(0.2, 0.15, 0.05, 0.1) == pytest.approx(0.2 * 0.3)
