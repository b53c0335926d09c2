"""EKF + navsat + odometry on synthetic sensor streams (no simulator)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from optnav.estimation import EKF, EKFConfig, Localizer, NavSatTransform, ProcessNoiseConfig, WheelOdometry
from optnav.messages import FIX_RTK, EncoderReading, GPSFix, IMUReading
from field_geo import GEO

R_WHEEL, TRACK, TICKS = 0.17, 0.55, 2048


def drive(
    seconds=40.0,
    speed=0.8,
    yaw0=math.radians(30.0),
    yaw_rate=0.0,
    start=(5.0, 3.0),
    outage=None,
    jump=None,
    nan_at=(),
    seed=0,
    dt=0.05,
    gps_sigma=0.015,
    standstill=1.0,
    wheel_scale=1.02,
):
    """Yield (truth pose, sensor dict) for a kinematic run with RTK noise at 10 Hz.

    ``wheel_scale``: the encoders over-read distance by this factor (tyre radius error / slip),
    so dead reckoning drifts as on a real robot."""
    rng = np.random.default_rng(seed)
    x, y, yaw = start[0], start[1], yaw0
    wl = wr = 0.0
    gyro_bias = rng.normal(0, 0.002)
    n = int(round((seconds + standstill) / dt))
    for k in range(n + 1):
        t = k * dt
        v = 0.0 if t < standstill else speed
        w = 0.0 if t < standstill else yaw_rate
        if k > 0:
            x += v * math.cos(yaw) * dt
            y += v * math.sin(yaw) * dt
            yaw += w * dt
            wl += wheel_scale * (v - w * TRACK / 2) * dt / R_WHEEL
            wr += wheel_scale * (v + w * TRACK / 2) * dt / R_WHEEL
        readings = {}
        readings["encoders"] = EncoderReading(
            t, int(wl / (2 * math.pi) * TICKS), int(wr / (2 * math.pi) * TICKS)
        )
        for name, hs in (("imu1", 2.0), ("imu2", 3.0)):
            readings[name] = IMUReading(
                t,
                gyro_z=w + gyro_bias + rng.normal(0, 0.005),
                accel_x=rng.normal(0, 0.05),
                accel_y=rng.normal(0, 0.05),
                heading=yaw + math.radians(rng.normal(0, hs)),
            )
        readings["gps"] = None
        if k % 2 == 0:
            in_outage = outage is not None and outage[0] <= t < outage[0] + outage[1]
            if not in_outage:
                gx, gy = x + rng.normal(0, gps_sigma), y + rng.normal(0, gps_sigma)
                if jump is not None and jump[0] <= t < jump[0] + jump[1]:
                    gx += 2.0 * math.cos(yaw + math.pi / 2)
                    gy += 2.0 * math.sin(yaw + math.pi / 2)
                lat, lon = GEO.to_latlon(gx, gy)
                if any(abs(t - tn) < 1e-9 for tn in nan_at):
                    lat = math.nan
                readings["gps"] = GPSFix(t, float(lat), float(lon), FIX_RTK, gps_sigma)
        yield t, np.array([x, y, yaw]), readings


def run(cfg=None, **kw):
    loc = Localizer(cfg or EKFConfig(), WheelOdometry(TICKS, R_WHEEL, TRACK))
    ts, errs, sig = [], [], []
    for t, truth, r in drive(**kw):
        loc.step(t, **r)
        if loc.ready:
            est = loc.navsat.pose_to(GEO, loc.pose)
            ts.append(t)
            errs.append(math.hypot(est[0] - truth[0], est[1] - truth[1]))
            sig.append(loc.global_.position_sigma)
    return loc, np.array(ts), np.array(errs), np.array(sig)


def test_straight_run_with_rtk_noise_has_bounded_error():
    loc, t, err, _ = run(seconds=30.0)
    assert len(t) > 500
    assert err.mean() < 0.02, err.mean()
    assert err.max() < 0.06, err.max()
    assert loc.counters.gps_rejected <= 3
    assert loc.counters.gps_fused > 250


def test_heading_estimate_converges_on_straight_run():
    loc = Localizer(EKFConfig(), WheelOdometry(TICKS, R_WHEEL, TRACK))
    yaw_err = []
    for t, truth, r in drive(seconds=30.0, yaw0=math.radians(-120.0)):
        loc.step(t, **r)
        if loc.ready and t > 10:
            est = loc.navsat.pose_to(GEO, loc.pose)
            yaw_err.append(abs(math.remainder(est[2] - truth[2], 2 * math.pi)))
    assert np.mean(yaw_err) < math.radians(1.0)


def test_outage_grows_error_and_covariance_then_recovers():
    loc, t, err, sig = run(seconds=40.0, outage=(15.0, 10.0), yaw_rate=0.05)
    before = (t > 5) & (t < 15)
    during_end = (t > 24.0) & (t < 25.0)
    after = t > 28.0
    assert sig[during_end].mean() > 5 * sig[before].mean()
    assert err[during_end].mean() > 2 * err[before].mean()
    assert err[after].max() < 0.06
    assert sig[after].mean() < 2 * sig[before].mean()


def test_two_metre_gps_jump_is_rejected():
    loc, t, err, _ = run(seconds=30.0, jump=(12.0, 1.0))
    assert loc.counters.gps_rejected >= 10  # 1 s of 10 Hz jumped fixes
    assert loc.counters.gps_reanchored == 0
    window = (t >= 12.0) & (t < 14.0)
    assert err[window].max() < 0.06


def test_persistent_offset_reanchors_after_gate_reset_time():
    # a 2 m "jump" lasting 10 s is not a glitch: after gate_reset_after the filter follows it
    loc, t, err, _ = run(seconds=30.0, jump=(10.0, 20.0))
    assert loc.counters.gps_reanchored >= 1


def test_nan_fix_is_dropped_and_counted():
    loc, t, err, _ = run(seconds=10.0, nan_at=(3.0, 3.2, 5.0))
    assert loc.counters.gps_dropped_nan == 3
    assert np.all(np.isfinite(loc.global_.x))
    assert err.max() < 0.06


def test_navsat_round_trip_and_rotation():
    ns = NavSatTransform()
    lat0, lon0 = GEO.to_latlon(10.0, 20.0)
    ns.set_datum(lat0, lon0, heading_true=0.3, world_pose=(0.0, 0.0, 0.3))
    # world frame is ENU translated: a point 5 m east of the datum in the field is 5 m east in world
    lat1, lon1 = GEO.to_latlon(15.0, 20.0)
    x, y = ns.to_world(lat1, lon1)
    assert x == pytest.approx(5.0, abs=2e-3) and y == pytest.approx(0.0, abs=2e-3)
    la, lo = ns.to_latlon(x, y)
    assert la == pytest.approx(lat1, abs=1e-10) and lo == pytest.approx(lon1, abs=1e-10)
    # with the odometry frame rotated (world yaw 0 while the compass says 0.3) the fix rotates too
    ns2 = NavSatTransform()
    ns2.set_datum(lat0, lon0, heading_true=0.3, world_pose=(1.0, 2.0, 0.0))
    x2, y2 = ns2.to_world(lat1, lon1)
    assert x2 == pytest.approx(1.0 + 5.0 * math.cos(-0.3), abs=3e-3)
    assert y2 == pytest.approx(2.0 + 5.0 * math.sin(-0.3), abs=3e-3)


def test_ekf_predict_grows_covariance_and_moves_state():
    f = EKF(ProcessNoiseConfig(), [0, 0, 0, 1.0, 0.0, 0.0], [0.01] * 6)
    p0 = f.P.copy()
    f.predict(1.0)
    assert f.x[0] == pytest.approx(1.0)
    assert np.all(np.diag(f.P) >= np.diag(p0))
    assert np.allclose(f.P, f.P.T)


def test_wheel_odometry_speed_and_yaw_rate():
    odo = WheelOdometry(TICKS, R_WHEEL, TRACK)
    assert odo.update(EncoderReading(0.0, 0, 0)) is None
    k = 2 * math.pi * R_WHEEL / TICKS
    r = odo.update(EncoderReading(0.5, int(0.4 / k), int(0.6 / k)))
    assert r.speed == pytest.approx(1.0, rel=1e-2)
    assert r.yaw_rate == pytest.approx(0.2 / TRACK / 0.5, rel=1e-2)
