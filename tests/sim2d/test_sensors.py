"""Sensors: GPS noise / float / outages / multipath / NaN, IMU bias and noise, encoders."""

import math

import numpy as np
import pytest

from optnav.messages import FIX_FLOAT, FIX_RTK, TrueState
from optnav.models.vehicle import VehicleParams
from optnav.scenario import Scenario
from optnav.sim2d.sensors import SensorSuite
from optnav.sim2d.config import GPSConfig, IMUConfig, Outage, SensorsConfig
from optnav.sim2d.world import World
from world_stubs import stub_field
from field_geo import GEO

VEH = VehicleParams()
DT = 0.05


def truth(t, x=10.0, y=-4.0, yaw=0.3, yaw_rate=0.2, ax=0.1, ay=-0.2, wl=0.0, wr=0.0):
    return TrueState(t=t, x=x, y=y, yaw=yaw, vx=0.8, vy=0.0, yaw_rate=yaw_rate, steer=0.0, ax=ax, ay=ay,
                     wheel_angle_left=wl, wheel_angle_right=wr)


def gps_cfg(**kw):
    base = dict(float_probability=0.0, multipath_rate=0.0)
    base.update(kw)
    return SensorsConfig(gps=GPSConfig(**base))


def collect(suite, n, key, **kw):
    out = []
    for k in range(n):
        out.append(suite.read(truth(k * DT, **kw))[key])
    return out


def gps_errors(fixes, x=10.0, y=-4.0):
    lat = np.array([f.lat for f in fixes])
    lon = np.array([f.lon for f in fixes])
    ex, ey = GEO.to_local(lat, lon)
    return np.asarray(ex) - x, np.asarray(ey) - y


def test_gps_fix_noise_matches_sigma_fix():
    suite = SensorSuite(gps_cfg(sigma_fix=0.02, rate_hz=20.0), VEH, GEO, seed=1)
    fixes = collect(suite, 6000, "gps")
    assert all(f is not None and f.quality == FIX_RTK and f.sigma == 0.02 for f in fixes)
    ex, ey = gps_errors(fixes)
    assert ex.std() == pytest.approx(0.02, rel=0.1) and ey.std() == pytest.approx(0.02, rel=0.1)
    assert abs(ex.mean()) < 0.002 and abs(ey.mean()) < 0.002
    assert np.hypot(ex, ey).std() > 0.0
    assert suite.gps_fixes == 6000


def test_gps_rate_antenna_offset_and_float_episodes():
    suite = SensorSuite(gps_cfg(rate_hz=10.0, sigma_fix=0.0), VEH.model_copy(update={"antenna_x": 0.5}), GEO, seed=0)
    fixes = collect(suite, 40, "gps", yaw=0.0)
    assert [f is not None for f in fixes] == [True, False] * 20  # 10 Hz on a 20 Hz tick
    ex, ey = gps_errors([f for f in fixes if f])
    np.testing.assert_allclose(ex, 0.5, atol=1e-6)
    np.testing.assert_allclose(ey, 0.0, atol=1e-6)

    suite = SensorSuite(gps_cfg(rate_hz=20.0, float_probability=1.0, float_duration=600.0, sigma_float=0.3), VEH, GEO, 2)
    fixes = collect(suite, 3000, "gps")
    floating = [f for f in fixes if f.quality == FIX_FLOAT]
    assert len(floating) > 0.99 * len(fixes) and all(f.sigma == 0.3 for f in floating)
    ex, _ = gps_errors(floating)
    assert 0.5 * 0.3 < ex.std() < 1.5 * 0.3
    assert suite.gps_float_fixes == len(floating)

    suite = SensorSuite(gps_cfg(rate_hz=10.0, float_probability=0.2, float_duration=2.0), VEH, GEO, 3)
    q = np.array([f.quality for f in collect(suite, 20000, "gps")[::2]])
    frac = np.mean(q == FIX_FLOAT)
    # stationary share of a two-state Markov chain: enter 0.2/s, leave 1/(2 s)
    assert frac == pytest.approx(0.2 / (0.2 + 0.5), rel=0.2)


def test_drift_float_leaves_the_fix_smoothly_and_wanders_to_sigma_float():
    """'drift': no fix-to-fix jumps (steps of cm where 'white' jumps by decimetres), the offset
    starts at the fixed solution and reaches sigma_float's spread only after float_tau."""
    kw = dict(rate_hz=10.0, sigma_fix=0.0, float_probability=1.0, float_duration=600.0, sigma_float=0.3)
    steps = {}
    for model in ("white", "drift"):
        suite = SensorSuite(gps_cfg(float_model=model, float_tau=20.0, **kw), VEH, GEO, seed=5)
        fixes = [f for f in collect(suite, 24000, "gps") if f is not None]  # 20 min at 10 Hz
        q = np.array([f.quality for f in fixes])
        start = int(np.argmax(q == FIX_FLOAT))
        end = start + int(np.argmax(q[start:] != FIX_FLOAT)) or len(q)
        fixes = fixes[max(start - 1, 0):end]  # the last fix, then the first float episode
        assert len(fixes) > 1500
        ex, ey = gps_errors(fixes)
        steps[model] = np.hypot(np.diff(ex), np.diff(ey))
        if model == "drift":
            assert np.hypot(ex[1], ey[1]) < 0.05  # just left the fix: within a few cm of it
            # per-fix step of the Gauss-Markov offset: sigma sqrt(1 - phi^2) per axis, phi = exp(-0.1 / 20)
            q = 0.3 * math.sqrt(1.0 - math.exp(-0.2 / 20.0))
            assert np.median(steps[model]) == pytest.approx(q * math.sqrt(math.log(4.0)), rel=0.15)
            assert 0.6 * 0.3 < ex[1200:].std() < 1.4 * 0.3  # stationary spread once 6 tau have passed
    assert np.median(steps["white"]) > 5.0 * np.median(steps["drift"])


def test_gps_outages_yield_none_and_are_counted():
    cfg = gps_cfg(rate_hz=10.0, outages=[Outage(start=1.0, duration=2.0)])
    suite = SensorSuite(cfg, VEH, GEO, seed=0)
    fixes = collect(suite, 100, "gps")
    for k, f in enumerate(fixes):
        t = k * DT
        due = k % 2 == 0
        assert (f is not None) == (due and not (1.0 <= t < 3.0 - 1e-9)), t
    assert suite.gps_outage_ticks == 20
    assert suite.gps_fixes == 30


def test_multipath_jumps_have_the_configured_magnitude():
    cfg = gps_cfg(rate_hz=20.0, sigma_fix=0.0, multipath_rate=6.0, multipath_magnitude=1.5, multipath_duration=1.0)
    suite = SensorSuite(cfg, VEH, GEO, seed=4)
    fixes = collect(suite, 20 * 600, "gps")  # 10 minutes
    ex, ey = gps_errors(fixes)
    err = np.hypot(ex, ey)
    jumped = err > 1e-3
    np.testing.assert_allclose(err[jumped], 1.5, atol=1e-5)
    assert suite.multipath_events == pytest.approx(60, rel=0.35)
    assert jumped.sum() == pytest.approx(suite.multipath_events * 20, rel=0.05)
    assert all(f.quality == FIX_RTK for f in fixes)  # the receiver does not notice


def test_nan_fixes_can_be_injected():
    suite = SensorSuite(gps_cfg(rate_hz=20.0, nan_probability=1.0), VEH, GEO, seed=0)
    fixes = collect(suite, 10, "gps")
    assert all(math.isnan(f.lat) and math.isnan(f.lon) for f in fixes)
    assert suite.counters()["gps_nan_fixes"] == 10
    suite = SensorSuite(gps_cfg(rate_hz=20.0, nan_probability=0.3), VEH, GEO, seed=0)
    nan = [math.isnan(f.lat) for f in collect(suite, 2000, "gps")]
    assert np.mean(nan) == pytest.approx(0.3, abs=0.04)


def test_gyro_bias_and_noise_statistics():
    imu = IMUConfig(gyro_sigma=0.01, gyro_bias_sigma=0.003, accel_sigma=0.05, accel_bias_sigma=0.02,
                    heading_sigma_deg=2.0, heading_bias_deg=5.0, rate_hz=20.0)
    cfg = SensorsConfig(imu1=imu, imu2_enabled=False)
    suite = SensorSuite(cfg, VEH, GEO, seed=5)
    readings = collect(suite, 5000, "imu1")
    g = np.array([r.gyro_z for r in readings]) - 0.2
    assert g.std() == pytest.approx(0.01, rel=0.1)
    assert g.mean() == pytest.approx(suite.imu1.gyro_bias, abs=4 * 0.01 / math.sqrt(5000))
    a = np.array([r.accel_x for r in readings]) - 0.1
    assert a.std() == pytest.approx(0.05, rel=0.1)
    assert a.mean() == pytest.approx(suite.imu1.accel_bias[0], abs=4 * 0.05 / math.sqrt(5000))
    h = np.array([r.heading for r in readings]) - 0.3
    assert h.mean() == pytest.approx(math.radians(5.0), abs=0.002)
    assert h.std() == pytest.approx(math.radians(2.0), rel=0.1)
    assert all(r is None for r in collect(suite, 3, "imu2"))
    # the constant bias is drawn per rover with the configured spread
    biases = np.array([SensorSuite(cfg, VEH, GEO, seed=s).imu1.gyro_bias for s in range(400)])
    assert biases.std() == pytest.approx(0.003, rel=0.15)


def test_heading_is_wrapped():
    cfg = SensorsConfig(imu1=IMUConfig(heading_sigma_deg=0.0, heading_bias_deg=10.0))
    suite = SensorSuite(cfg, VEH, GEO, seed=0)
    r = suite.read(truth(0.0, yaw=math.pi - 0.05))["imu1"]
    assert r.heading == pytest.approx(-math.pi - 0.05 + math.radians(10.0))


def test_encoder_ticks_match_distance_on_no_slip_ground():
    sc = Scenario()
    sc = sc.model_copy(update={"terrain": sc.terrain.model_copy(update={"roughness": 0.0})})
    field = stub_field(bounds=(-5.0, -5.0, 30.0, 5.0))
    w = World(sc.world, field, seed=0)
    suite = SensorSuite(sc.sensors, sc.vehicle, GEO, seed=0)
    s = w.reset((0.0, 0.0, 0.0), 0.0)
    enc = None
    while s.x < 20.0:
        s = w.step(0.4, 0.0, DT)
        enc = suite.read(s)["encoders"] or enc
    tpr = sc.vehicle.encoder_ticks_per_rev
    expected = s.x / (2 * math.pi * sc.vehicle.wheel_radius) * tpr
    assert enc.ticks_left == pytest.approx(expected, rel=0.01)
    assert enc.ticks_right == pytest.approx(expected, rel=0.01)
    assert isinstance(enc.ticks_left, int)

    # wheel spin on slippery ground shows up as extra ticks
    slick = sc.model_copy(update={"terrain": sc.terrain.model_copy(update={"roughness": 0.0, "friction": 0.05})})
    w = World(slick.world, field, seed=0)
    suite = SensorSuite(slick.sensors, slick.vehicle, GEO, seed=0)
    s = w.reset((0.0, 0.0, 0.0), 0.0)
    for _ in range(60):
        s = w.step(1.0, 0.0, DT)
        enc = suite.read(s)["encoders"] or enc
    assert enc.ticks_left > 1.5 * s.x / (2 * math.pi * sc.vehicle.wheel_radius) * tpr


def test_encoders_count_quadrature_ticks():
    cfg = SensorsConfig()
    suite = SensorSuite(cfg, VEH, GEO, seed=0)
    tpr = VEH.encoder_ticks_per_rev
    e = suite.read(truth(0.0, wl=2 * math.pi * 3.25, wr=-2 * math.pi * 0.5))["encoders"]
    assert e.ticks_left == int(3.25 * tpr) and e.ticks_right == -tpr // 2


def test_same_seed_identical_and_streams_independent():
    def run(cfg, seed):
        suite = SensorSuite(cfg, VEH, GEO, seed)
        out = []
        for k in range(200):
            r = suite.read(truth(k * DT))
            out.append((r["gps"], r["imu1"], r["imu2"]))
        return out

    cfg = SensorsConfig()
    a, b, c = run(cfg, 3), run(cfg, 3), run(cfg, 4)
    assert a == b
    assert [x[1] for x in a] != [x[1] for x in c]
    # switching IMU 2 off (or changing its noise) leaves GPS and IMU 1 untouched
    for other in (cfg.model_copy(update={"imu2_enabled": False}),
                  cfg.model_copy(update={"imu2": IMUConfig(gyro_sigma=0.5)})):
        d = run(other, 3)
        assert [x[:2] for x in d] == [x[:2] for x in a]
    assert all(x[2] is None for x in run(cfg.model_copy(update={"imu2_enabled": False}), 3))
