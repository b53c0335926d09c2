"""The field-ready EKF options (issue 27, item 1-2): heading-bias state, lever-arm / tilt and GPS
latency compensation, the row-relative camera measurement. Each is checked on the simulator's
own sensors (optnav.sim2d.sensors) driving a straight line, against the same run with it off."""

from __future__ import annotations

import math

import numpy as np
import pytest

from optnav.estimation.config import EKFConfig
from optnav.estimation.ekf import EKF, X, Y, YAW
from optnav.estimation.localizer import Localizer
from optnav.estimation.odometry import WheelOdometry
from optnav.messages import TrueState
from field_geo import GEO
from optnav.models.vehicle import VehicleParams
from optnav.sim2d.config import SensorsConfig
from optnav.sim2d.sensors import SensorSuite

DT = 0.05
SPEED = 0.5  # [m/s]
STILL = 1.5  # standstill at the start (compass init) [s]


def drive(ekf: dict, sensors: dict, vehicle: dict | None = None, distance: float = 20.0, roll: float = 0.0, seed: int = 3):
    """Drive east in a straight line at SPEED after STILL s of standstill; return (localizer, truth, navsat-world errors)."""
    veh = VehicleParams(**(vehicle or {}))
    cfg = EKFConfig.model_validate(ekf)
    geo = GEO
    suite = SensorSuite(SensorsConfig.model_validate(sensors), veh, geo, seed)
    loc = Localizer(cfg, WheelOdometry(veh.encoder_ticks_per_rev, veh.wheel_radius, veh.track_width, veh.wheelbase),
                    antenna_x=veh.antenna_x, antenna_z=veh.antenna_z)
    n = int(round((STILL + distance / SPEED) / DT))
    x = 0.0
    errs = []
    for k in range(n + 1):
        t = k * DT
        v = SPEED if t > STILL else 0.0
        x += v * DT if t > STILL else 0.0
        ang = x / veh.wheel_radius
        s = TrueState(t=t, x=x, y=0.0, yaw=0.0, vx=v, vy=0.0, yaw_rate=0.0, steer=0.0,
                      wheel_angle_left=ang, wheel_angle_right=ang, roll=roll)
        r = suite.read(s)
        loc.step(t, r["gps"], r["imu1"], r["imu2"], r["encoders"])
        if loc.ready:
            est = loc.navsat.pose_to(geo, loc.pose)
            errs.append((t, est[0] - s.x, est[1] - s.y, math.degrees(est[2] - s.yaw)))
    return loc, np.array(errs)


QUIET_GPS = {"gps": {"float_probability": 0.0, "multipath_rate": 0.0, "sigma_fix": 0.01}}


def test_heading_bias_state_learns_an_unconfigured_declination_within_20_m():
    decl = -5.4
    sensors = {**QUIET_GPS, "imu1": {"declination_deg": decl}, "imu2": {"declination_deg": decl}}
    loc, err = drive({"heading_bias": {"enabled": True}}, sensors, distance=20.0)
    b = math.degrees(loc.global_.heading_bias)
    assert abs(b - decl) < 0.5, f"bias {b:.2f} deg, injected {decl} deg after 20 m"
    assert abs(err[-1, 3]) < 0.5  # the yaw itself is true
    assert loc.counters.course_fused >= 15
    # the paper's EKF (no bias state) keeps most of the declination in its yaw
    loc0, err0 = drive({}, sensors, distance=20.0)
    assert abs(err0[-1, 3]) > 3.0
    assert loc0.global_.heading_bias == 0.0


def test_heading_bias_state_needs_motion_not_standing_still():
    """Standing still there is no course over ground: b stays at its prior (0)."""
    sensors = {**QUIET_GPS, "imu1": {"declination_deg": -5.4}, "imu2": {"declination_deg": -5.4}}
    loc, _ = drive({"heading_bias": {"enabled": True}}, sensors, distance=0.0)
    assert abs(math.degrees(loc.global_.heading_bias)) < 0.5
    assert loc.counters.course_fused == 0


@pytest.mark.parametrize("roll_deg", [4.0, -3.0])
def test_lever_arm_compensation_cancels_h_sin_roll(roll_deg):
    h, roll = 1.5, math.radians(roll_deg)
    vehicle = {"antenna_z": h}
    loc0, e0 = drive({}, QUIET_GPS, vehicle, distance=10.0, roll=roll)
    loc1, e1 = drive({"gps": {"lever_arm_compensation": True}}, QUIET_GPS, vehicle, distance=10.0, roll=roll)
    lat0, lat1 = np.mean(e0[-40:, 2]), np.mean(e1[-40:, 2])
    # without: the whole fix is h sin(roll) to the right of the truth (roll left side up → antenna right)
    assert lat0 == pytest.approx(-h * math.sin(roll), abs=0.015)
    assert abs(lat1) < 0.01, f"lateral error {100 * lat1:.1f} cm with compensation, {100 * lat0:.1f} cm without"


def test_latency_compensation_removes_the_lag_of_a_delayed_fix():
    age = 0.3  # [s]: 15 cm behind at 0.5 m/s
    sensors = {"gps": {**QUIET_GPS["gps"], "latency": age}}
    _, e0 = drive({}, sensors, distance=15.0)
    _, e1 = drive({"gps": {"latency_compensation": age}}, sensors, distance=15.0)
    lag0, lag1 = np.mean(e0[-60:, 1]), np.mean(e1[-60:, 1])
    assert lag0 < -0.05, f"uncompensated estimate only {100 * lag0:.1f} cm behind"
    assert abs(lag1) < 0.015, f"compensated along-track error {100 * lag1:.1f} cm (uncompensated {100 * lag0:.1f} cm)"


def _ekf_at(y: float, yaw: float = 0.0) -> EKF:
    return EKF(EKFConfig().process_noise, [0.0, y, yaw, 0.5, 0.0, 0.0], [0.05, 0.05, 0.05, 0.05, 0.05, 0.2])


@pytest.mark.parametrize("y0", [0.1, -0.08])
def test_row_relative_update_moves_the_estimate_toward_the_row_centre(y0):
    """Truth on the centreline (the camera sees it at offset 0, heading 0); the estimate y0 off it."""
    f = _ekf_at(y0)
    ok, _ = f.update_row(0.0, 0.0, np.array([-3.0, 0.0]), 0.0, sigma_offset=0.02, sigma_heading=math.radians(1.0))
    assert ok
    assert abs(f.x[Y]) < 0.3 * abs(y0)
    assert np.sign(f.x[Y]) == np.sign(y0)  # toward the centre, not past it


def test_row_relative_update_reads_offset_and_heading_with_the_right_signs():
    """The camera sees the centre 0.1 m to the left and turned +2 deg: the robot is right of it, yawed −2 deg."""
    f = _ekf_at(0.0)
    f.update_row(0.1, math.radians(2.0), np.array([0.0, 0.0]), 0.0, 0.01, math.radians(0.5))
    assert f.x[Y] == pytest.approx(-0.1, abs=0.02)
    assert math.degrees(f.x[YAW]) == pytest.approx(-2.0, abs=0.5)
    assert abs(f.x[X]) < 0.01  # along the row: unobserved


def test_localizer_fuse_row_pulls_the_estimate_onto_the_mapped_row():
    """A frame taken 0.3 s ago (the camera's latency) saw the robot on the centreline, and it drove on
    along it since: a global estimate pushed 10 cm to the left is pulled back onto the row."""
    loc, _ = drive({}, QUIET_GPS, distance=3.0)
    loc.keep_history = True
    p0, yaw = loc.pose[:2].copy(), float(loc.pose[2])
    n = np.array([-math.sin(yaw), math.cos(yaw)])
    loc.global_.x[[X, Y]] += 0.1 * n
    assert loc.fuse_row(loc.local.t - 0.3, 0.0, 0.0, p0, yaw, 0.005, math.radians(0.5))
    off = float((loc.pose[:2] - p0) @ n)
    assert 0.0 < off < 0.05, f"{100 * off:.1f} cm left of the row after the update (10 cm before)"
    assert loc.counters.row_fused == 1
