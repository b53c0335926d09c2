"""Field imperfections of the simulator: wandering GPS error, steering play and misalignment,
ground bumps — and that their defaults (off) leave every number as it was."""

import dataclasses
import math

import numpy as np
import pytest

from optnav.scenario import Scenario
from optnav.sim2d.sensors import SensorSuite
from optnav.sim2d.terrain import Terrain
from optnav.sim2d.world import World
from world_stubs import DT, stub_field
from field_geo import GEO


def scenario(roughness=0.0, physics=None, terrain=None):
    sc = Scenario()
    return sc.model_copy(update={
        "terrain": sc.terrain.model_copy(update={"roughness": roughness, **(terrain or {})}),
        "physics": sc.physics.model_copy(update=physics or {}),
    })


def truth_at(t, x=0.0, y=0.0, yaw=0.0):
    w = World(scenario().world, stub_field(), seed=0)
    return dataclasses.replace(w.reset((x, y, yaw)), t=t)


# -- defaults: the numbers from before these options existed -----------------------------------


def test_defaults_reproduce_the_numbers_from_before_the_options():
    """World and sensors with the default Scenario give the values recorded before the
    imperfections were added (same seed, same commands)."""
    sc = Scenario()
    assert sc.sensors.gps.correlated_sigma == 0.0
    assert sc.physics.steer_backlash_deg == 0.0 and sc.physics.steer_offset_deg == 0.0
    assert sc.terrain.bumps_per_m2 == 0.0
    w = World(sc.world, stub_field(), seed=3)
    w.reset((0.0, 0.0, 0.1), 0.5)
    for k in range(200):
        s = w.step(0.5, 0.2 * math.sin(0.05 * k), DT)
    assert (s.x, s.y, s.yaw, s.vy, s.yaw_rate, s.steer) == (
        8.176727254078598, 2.038445741559266, 0.4190355198112176,
        5.4867973032050876e-05, -0.09176505075975055, -0.08261944889179754,
    )
    assert len(w.terrain.bumps) == 0
    suite = SensorSuite(sc.sensors, sc.vehicle, GEO, seed=5)
    fixes = [suite.read(dataclasses.replace(s, t=0.05 * k))["gps"] for k in range(100)]
    fixes = [f for f in fixes if f is not None]
    assert len(fixes) == 50
    assert (fixes[-1].lat, fixes[-1].lon) == (31.47200555981022, -83.52786487757969)
    assert suite.gps_wander == (0.0, 0.0)


# -- GPS: first-order Gauss-Markov wander ------------------------------------------------------


def wander_series(sigma, tau, n, seed=11):
    sc = Scenario()
    gps = sc.sensors.gps.model_copy(update={
        "sigma_fix": 0.0, "float_probability": 0.0, "correlated_sigma": sigma, "correlated_tau": tau,
    })
    cfg = sc.sensors.model_copy(update={"gps": gps, "imu2_enabled": False})
    suite = SensorSuite(cfg, sc.vehicle, GEO, seed=seed)
    s0 = truth_at(0.0)
    period = 1.0 / gps.rate_hz
    lat, lon = np.empty(n), np.empty(n)
    for k in range(n):
        f = suite.read(dataclasses.replace(s0, t=k * period))["gps"]
        lat[k], lon[k] = f.lat, f.lon
    x, y = GEO.to_local(lat, lon)
    return np.column_stack([x, y]), period, suite


def autocorr(e, lag):
    e = e - e.mean()
    return float(np.dot(e[:-lag], e[lag:]) / np.dot(e, e) * len(e) / (len(e) - lag))


def test_correlated_gps_error_has_the_configured_std_and_correlation_time():
    sigma, tau = 0.02, 2.0
    err, period, _ = wander_series(sigma, tau, 30_000)  # 3000 s = 1500 tau
    lag = int(round(tau / period))
    for axis in range(2):
        assert abs(err[:, axis].std() / sigma - 1.0) < 0.15
        assert abs(autocorr(err[:, axis], lag) - math.exp(-1.0)) < 0.1
        # one fix to the next: nearly the same error (not white noise)
        assert autocorr(err[:, axis], 1) > 0.9


def test_correlated_gps_error_leaves_the_other_streams_alone():
    sc = Scenario()
    on = sc.sensors.model_copy(update={"gps": sc.sensors.gps.model_copy(update={"correlated_sigma": 0.03})})
    a = SensorSuite(sc.sensors, sc.vehicle, GEO, seed=2)
    b = SensorSuite(on, sc.vehicle, GEO, seed=2)
    s0 = truth_at(0.0, 5.0, 3.0)
    moved = []
    for k in range(60):
        ra, rb = a.read(dataclasses.replace(s0, t=k * DT)), b.read(dataclasses.replace(s0, t=k * DT))
        assert ra["imu1"] == rb["imu1"] and ra["imu2"] == rb["imu2"]
        if ra["gps"] is not None:
            xa, ya = GEO.to_local(ra["gps"].lat, ra["gps"].lon)
            xb, yb = GEO.to_local(rb["gps"].lat, rb["gps"].lon)
            moved.append((xb - xa, yb - ya))
    d = np.array(moved)
    # the difference is the wander alone: slowly varying, a few cm
    assert np.abs(d).max() < 0.15
    assert np.abs(d).max() > 1e-3
    assert np.abs(np.diff(d, axis=0)).max() < 0.01
    assert np.allclose(d[-1], b.gps_wander, atol=1e-6)


def test_recording_and_trial_seeds_see_different_wander():
    _, _, s1 = wander_series(0.02, 60.0, 10, seed=0)
    _, _, s2 = wander_series(0.02, 60.0, 10, seed=1)
    assert s1.gps_wander != s2.gps_wander


# -- steering: backlash and offset -------------------------------------------------------------


def settle(world, motor, steer, ticks):
    s = None
    for _ in range(ticks):
        s = world.step(motor, steer, DT)
    return s


def test_backlash_reversal_inside_the_play_does_not_move_the_wheels():
    play = 2.0
    w = World(scenario(physics={"steer_backlash_deg": play}).world, stub_field(), seed=0)
    w.reset((0.0, 0.0, 0.0), 0.5)
    s = settle(w, 0.3, math.radians(8.0), 60)
    # after turning left the wheels trail the servo by half the play
    assert math.degrees(s.steer) == pytest.approx(8.0 - play / 2.0, abs=1e-6)
    wheels = s.steer
    s = settle(w, 0.3, math.radians(8.0 - 1.5), 60)  # reversal of 1.5 deg < 2 deg play
    assert math.degrees(w.servo) == pytest.approx(6.5, abs=1e-6)
    assert s.steer == wheels
    s = settle(w, 0.3, math.radians(8.0 - 4.0), 60)  # 4 deg reversal: wheels move 4 - 2 deg
    assert math.degrees(s.steer) == pytest.approx(4.0 + play / 2.0, abs=1e-6)


def test_steering_offset_gives_the_predicted_constant_curvature():
    offset = 1.0
    sc = scenario(physics={"steer_offset_deg": offset})
    w = World(sc.world, stub_field(bounds=(-40.0, -40.0, 40.0, 40.0)), seed=0)
    w.reset((0.0, 0.0, 0.0), 0.5)
    s = settle(w, 0.4, 0.0, 100)
    assert math.degrees(s.steer) == pytest.approx(offset, abs=1e-9)
    assert math.degrees(w.servo) == pytest.approx(0.0, abs=1e-9)
    curv = []
    for _ in range(200):
        s = w.step(0.4, 0.0, DT)
        curv.append(s.yaw_rate / s.vx)
    predicted = math.tan(math.radians(offset)) / sc.vehicle.wheelbase
    assert np.mean(curv) == pytest.approx(predicted, rel=0.05)
    assert np.std(curv) < 0.02 * predicted  # constant: a circle, not a transient
    # without the offset it drives straight
    w0 = World(scenario().world, stub_field(bounds=(-40.0, -40.0, 40.0, 40.0)), seed=0)
    w0.reset((0.0, 0.0, 0.0), 0.5)
    assert settle(w0, 0.4, 0.0, 300).yaw_rate == 0.0


# -- ground bumps ------------------------------------------------------------------------------


def test_bumps_are_seeded_poisson_and_leave_the_roughness_unchanged():
    sc = Scenario()
    bounds = (0.0, 0.0, 20.0, 10.0)
    plain = Terrain(sc.terrain, bounds, seed=4)
    cfg = sc.terrain.model_copy(update={"bumps_per_m2": 1.0, "bump_height": 0.03})
    bumpy = Terrain(cfg, bounds, seed=4)
    again = Terrain(cfg, bounds, seed=4)
    assert np.array_equal(bumpy.bumps, again.bumps)
    area = (20.0 + 2 * cfg.margin) * (10.0 + 2 * cfg.margin)
    n = len(bumpy.bumps)
    assert abs(n - area) < 4.0 * math.sqrt(area)
    assert np.all((bumpy.bumps[:, 2] >= 0.015) & (bumpy.bumps[:, 2] <= 0.045))
    assert np.array_equal(plain.grid[..., 0], bumpy.grid[..., 0])  # crr untouched
    assert np.array_equal(plain.gullies, bumpy.gullies)
    dh = bumpy.grid[..., 3] - plain.grid[..., 3]
    assert dh.min() >= 0.0 and 0.01 < dh.max() < 0.1
    # the stored gradient is that of the height (central differences on the grid)
    h = bumpy.resolution
    gx_fd = (dh[:, 2:] - dh[:, :-2]) / (2 * h)
    gx = (bumpy.grid[..., 1] - plain.grid[..., 1])[:, 1:-1]
    assert np.corrcoef(gx_fd.ravel(), gx.ravel())[0, 1] > 0.9


def test_bumps_disturb_the_yaw_rate_of_a_straight_run():
    def run(bumps):
        sc = scenario(terrain={"bumps_per_m2": bumps, "bump_height": 0.03})
        w = World(sc.world, stub_field(), seed=1)
        w.reset((0.0, 0.0, 0.0), 0.8)
        states = [w.step(0.45, 0.0, DT) for _ in range(400)]
        return np.array([s.yaw_rate for s in states]), np.array([s.y for s in states])

    r0, y0 = run(0.0)
    r1, y1 = run(2.0)
    assert np.all(r0 == 0.0) and np.all(y0 == 0.0)
    assert np.abs(r1).max() > 0.02  # [rad/s] short kicks as wheels roll over bumps
    assert np.std(r1) > 0.003
    assert np.abs(y1).max() > 0.005  # the rover is pushed off its line (open loop)


# -- configuration -----------------------------------------------------------------------------


def test_field_scenario_switches_the_imperfections_on_and_bad_values_are_refused():
    from optnav.config import ConfigError
    from optnav.scenario import load_scenario

    sc = load_scenario("paper-gps-field")
    assert sc.sensors.gps.correlated_sigma == 0.02 and sc.sensors.gps.correlated_tau == 120.0
    assert sc.physics.steer_backlash_deg == 1.0 and sc.physics.steer_offset_deg == 0.5
    assert sc.terrain.bumps_per_m2 == 1.0
    base = load_scenario("paper-gps")
    # paper-gps: the calibrated wander (a ranged unknown, 1-3 cm) at its default correlation time, no bumps
    assert 0.01 <= base.sensors.gps.correlated_sigma <= 0.03 and base.sensors.gps.correlated_tau == 60.0
    assert base.terrain.bumps_per_m2 == 0.0
    for bad in ("physics.steer_backlash_deg=-1", "sensors.gps.correlated_tau=0", "terrain.bumps_per_m2=-0.5"):
        with pytest.raises(ConfigError, match=bad.split("=")[0].split(".")[-1]):
            load_scenario("paper-gps", [bad])
