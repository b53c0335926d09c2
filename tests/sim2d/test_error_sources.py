"""Field error sources (issue 11 part 4): each wired so that a wrong sign or a missing term fails.

GPS lever arm and latency, compass declination and deviation, planter wander, loose soil,
steering linkage on in the field scenarios, and the ``sim.ideal`` switch."""

import math

import numpy as np
import pytest

from optnav.messages import TrueState
from optnav.models.vehicle import VehicleParams
from optnav.sim2d.config import GPSConfig, IMUConfig, SensorsConfig
from optnav.sim2d.sensors import SensorSuite
from field_geo import GEO

DT = 0.05


def _truth(t, x=10.0, y=-4.0, yaw=0.3, roll=0.0, pitch=0.0):
    return TrueState(t=t, x=x, y=y, yaw=yaw, vx=0.8, vy=0.0, yaw_rate=0.0, steer=0.0, roll=roll, pitch=pitch)


def _quiet_gps(**kw):
    return SensorsConfig(gps=GPSConfig(sigma_fix=0.0, float_probability=0.0, multipath_rate=0.0, **kw))


def _local(fix):
    x, y = GEO.to_local(fix.lat, fix.lon)
    return np.array([float(x), float(y)])


@pytest.mark.parametrize("roll_deg", [4.0, -3.0])
def test_antenna_height_and_roll_shift_the_fix_h_sin_roll_to_the_low_side(roll_deg):
    h, yaw, roll = 1.5, 0.7, math.radians(roll_deg)
    veh = VehicleParams(antenna_z=h)
    suite = SensorSuite(_quiet_gps(rate_hz=20.0), veh, GEO, seed=0)
    fix = suite.read(_truth(0.0, yaw=yaw, roll=roll))["gps"]
    d = _local(fix) - np.array([10.0, -4.0])
    left = np.array([-math.sin(yaw), math.cos(yaw)])  # body +y in the world
    fwd = np.array([math.cos(yaw), math.sin(yaw)])
    # roll > 0: left side up, the mast leans right: the fix moves −h sin φ along body +y
    assert d @ left == pytest.approx(-h * math.sin(roll), abs=2e-4)
    assert abs(d @ fwd) < 2e-4
    # pitch > 0 (nose down) tips the antenna forward by h sin θ
    fix = SensorSuite(_quiet_gps(rate_hz=20.0), veh, GEO, seed=0).read(_truth(0.0, yaw=yaw, pitch=roll))["gps"]
    d = _local(fix) - np.array([10.0, -4.0])
    assert d @ fwd == pytest.approx(h * math.sin(roll), abs=2e-4) and abs(d @ left) < 2e-4
    # no height: no lever arm
    fix = SensorSuite(_quiet_gps(rate_hz=20.0), VehicleParams(), GEO, seed=0).read(_truth(0.0, yaw=yaw, roll=roll))["gps"]
    np.testing.assert_allclose(_local(fix), [10.0, -4.0], atol=2e-4)


def test_gps_latency_delays_the_fix_and_rate_holds_between_outputs():
    lat, speed = 0.2, 1.0
    suite = SensorSuite(_quiet_gps(rate_hz=5.0, latency=lat), VehicleParams(), GEO, seed=0)
    out = []
    for k in range(60):
        t = k * DT
        out.append((t, suite.read(_truth(t, x=speed * t, y=0.0, yaw=0.0))["gps"]))
    got = [(t, f) for t, f in out if f is not None]
    assert [round(t, 6) for t, _ in got] == [round(0.2 * i, 6) for i in range(15)]  # 5 Hz: 4 ticks without a fix
    for t, f in got:
        assert f.t == pytest.approx(t)
        assert _local(f)[0] == pytest.approx(max(t - lat, 0.0) * speed, abs=2e-4)  # where it was L ago
    # without latency the fix is where the robot is now
    suite = SensorSuite(_quiet_gps(rate_hz=5.0), VehicleParams(), GEO, seed=0)
    f = [suite.read(_truth(k * DT, x=k * DT, y=0.0, yaw=0.0))["gps"] for k in range(21)][-1]
    assert _local(f)[0] == pytest.approx(1.0, abs=2e-4)


def test_compass_deviation_series_and_declination_at_the_sensor():
    cfg = IMUConfig(heading_sigma_deg=0.0, declination_deg=-5.4, deviation_b_deg=2.0, deviation_c_deg=-1.0,
                    deviation_d_deg=0.5, deviation_e_deg=0.25)
    suite = SensorSuite(SensorsConfig(imu1=cfg, imu2_enabled=False), VehicleParams(), GEO, seed=0)
    for k, yaw in enumerate(np.linspace(-3.0, 3.0, 13)):
        imu = suite.read(_truth(k * DT, yaw=float(yaw)))["imu1"]  # 20 Hz IMU on the 20 Hz tick: every call
        want = -5.4 + 2.0 * math.sin(yaw) - 1.0 * math.cos(yaw) + 0.5 * math.sin(2 * yaw) + 0.25 * math.cos(2 * yaw)
        err = math.degrees(math.remainder(imu.heading - yaw, 2 * math.pi))
        assert err == pytest.approx(want, abs=1e-9)


def _dead_reckon(bias_deg: float) -> tuple[float, float]:
    """Drive straight east for 12 s with no GPS; (true track direction, dead-reckoned track direction) [rad]."""
    from optnav.estimation.localizer import Localizer
    from optnav.estimation.odometry import WheelOdometry
    from optnav.scenario import load_scenario
    from optnav.sim2d.field import generate_field
    from optnav.sim2d.world import World

    sc = load_scenario("default", ["terrain.roughness=0", "terrain.gullies_per_100m=0", "terrain.rolling_resistance_sigma=0",
                                   "sensors.imu1.heading_sigma_deg=0.5", "sensors.imu2.heading_sigma_deg=0.5",
                                   "sensors.imu1.gyro_bias_sigma=0", "sensors.imu2.gyro_bias_sigma=0",
                                   f"sensors.imu1.declination_deg={bias_deg}", f"sensors.imu2.declination_deg={bias_deg}"])
    field = generate_field(sc.field, 0)
    world = World(sc.world, field, seed=0)
    s = world.reset((0.0, 0.0, 0.0))
    v = sc.vehicle
    loc = Localizer(sc.ekf, WheelOdometry(v.encoder_ticks_per_rev, v.wheel_radius, v.track_width, v.wheelbase))
    sensors = SensorSuite(sc.sensors, v, field.geo, seed=0)
    start = None
    for _ in range(int(12.0 / DT)):
        r = sensors.read(s)
        loc.step(s.t, None, r["imu1"], r["imu2"], r["encoders"])
        if loc.initialized and start is None:
            start = (s.x, s.y), loc.local.pose[:2].copy()
        s = world.step(0.0 if s.t < 1.0 else 0.5, 0.0, DT)
    (x0, y0), e0 = start
    e1 = loc.local.pose[:2]
    return math.atan2(s.y - y0, s.x - x0), math.atan2(e1[1] - e0[1], e1[0] - e0[0])


@pytest.mark.parametrize("b", [4.0, -3.0])
def test_compass_bias_turns_a_gps_free_dead_reckoned_run_by_b(b):
    true_dir, est_dir = _dead_reckon(b)
    assert abs(true_dir) < math.radians(0.2)  # the rover drove straight east
    assert math.degrees(est_dir - true_dir) == pytest.approx(b, abs=0.4)
    true0, est0 = _dead_reckon(0.0)
    assert abs(math.degrees(est0 - true0)) < 0.4


def test_planter_wander_moves_rows_smoothly_by_sigma_and_keeps_other_draws():
    from optnav.sim2d.config import FieldConfig
    from optnav.sim2d.field import generate_field

    base = FieldConfig(n_plots=4, rows_per_plot=4, row_length=60.0, plant_position_sigma=0.0, gap_probability=0.0)
    straight = generate_field(base, 7)
    wand = generate_field(base.model_copy(update={"row_wander_sigma": 0.02, "row_wander_length": 4.0}), 7)
    assert np.array_equal(straight.weeds, wand.weeds) and straight.plants.shape == wand.plants.shape
    # rows run east: the wander is the plants' y change; x stays
    dy = (wand.plants - straight.plants)[:, 1]
    np.testing.assert_allclose(wand.plants[:, 0], straight.plants[:, 0], atol=1e-12)
    assert dy.std() == pytest.approx(0.02, rel=0.25)
    rows = wand.plant_row
    # each row its own curve: neighbours differ, and within a row the deviation is smooth
    d0, d1 = dy[rows == 0], dy[rows == 1]
    assert abs(np.corrcoef(d0[: len(d1)], d1[: len(d0)])[0, 1]) < 0.5
    lag1 = np.corrcoef(d0[:-1], d0[1:])[0, 1]  # 0.1 m apart, ℓ = 4 m: exp(-0.1²/32) ≈ 1
    lag40 = np.corrcoef(d0[:-40], d0[40:])[0, 1]  # 4 m apart: e^-0.5 ≈ 0.61
    assert lag1 > 0.98 and 0.3 < lag40 < 0.85
    # the camera's row lines carry the same wander as the plants
    line0 = wand.row_lines[0]
    np.testing.assert_allclose(np.interp(wand.plants[rows == 0, 0], line0[:, 0], line0[:, 1]), wand.plants[rows == 0, 1], atol=2e-3)
    # same field seed, same wander; another seed, another
    assert np.array_equal(generate_field(wand.cfg, 7).plants, wand.plants)
    assert not np.array_equal(generate_field(wand.cfg, 8).row_lines, wand.row_lines)


def _flat_scenario(**terrain):
    from optnav.scenario import Scenario

    t = {"roughness": 0.0, **terrain}
    return Scenario.model_validate({"terrain": t, "physics": {"motor_force": 4000.0}})


class _NoPlants:
    plants = np.zeros((0, 2))
    plant_radius = 0.06
    bounds = (-5.0, -5.0, 60.0, 5.0)


def test_loose_soil_patches_cover_their_share_and_cut_friction_and_add_rolling_resistance():
    from optnav.sim2d.terrain import Terrain

    sc = _flat_scenario(loose_soil_fraction=0.3, loose_soil_patch_length=1.0)
    ter = Terrain(sc.terrain, (0.0, 0.0, 40.0, 40.0), seed=2)
    assert ter.loose.mean() == pytest.approx(0.3, abs=0.05)
    j, i = np.argwhere(ter.loose > 0)[len(np.argwhere(ter.loose > 0)) // 2]
    x, y = ter.origin[0] + i * ter.resolution, ter.origin[1] + j * ter.resolution
    assert ter.friction_footprint(x, y, 1.0, 0.0, [(0.0, 0.0)]) == [pytest.approx(0.5)]
    assert ter.point(x, y)[0] == pytest.approx(0.04 + 0.08)
    j, i = np.argwhere(ter.loose == 0)[0]
    x, y = ter.origin[0] + i * ter.resolution, ter.origin[1] + j * ter.resolution
    if 0 < i < ter.shape[1] - 1 and 0 < j < ter.shape[0] - 1 and ter.loose[j - 1:j + 2, i - 1:i + 2].max() == 0:
        assert ter.friction_footprint(x, y, 1.0, 0.0, [(0.0, 0.0)]) == [pytest.approx(0.8)]


def _launch(sc, seconds=0.3, motor=1.0):
    from optnav.sim2d.world import World

    w = World(sc.world, _NoPlants(), seed=0)
    w.reset((0.0, 0.0, 0.0))
    for _ in range(round(seconds / DT)):
        s = w.step(motor, 0.0, DT)
    return s


def test_loose_soil_caps_traction_at_its_friction_and_slows_the_steady_speed():
    firm = _launch(_flat_scenario())
    loose = _launch(_flat_scenario(loose_soil_fraction=0.999, loose_soil_patch_length=5.0))
    # friction-limited launch: v ≈ (μ − crr) g t (4 kN of motor against 90 kg)
    assert firm.vx / 0.3 == pytest.approx((0.8 - 0.04) * 9.81, rel=0.1)
    assert loose.vx / 0.3 == pytest.approx((0.5 - 0.12) * 9.81, rel=0.1)
    # gentle drive: the extra rolling resistance lowers the steady speed by Δcrr m g / back-EMF
    sc_f = _flat_scenario().model_copy(update={"physics": _flat_scenario().physics.model_copy(update={"motor_force": 400.0})})
    sc_l = _flat_scenario(loose_soil_fraction=0.999, loose_soil_patch_length=5.0)
    sc_l = sc_l.model_copy(update={"physics": sc_l.physics.model_copy(update={"motor_force": 400.0})})
    v_f, v_l = _launch(sc_f, 15.0, 0.6).vx, _launch(sc_l, 15.0, 0.6).vx
    assert v_f - v_l == pytest.approx(0.08 * 90 * 9.81 / 200.0, rel=0.15)


def test_field_scenarios_carry_the_error_sources_and_ideal_turns_every_one_off():
    from optnav.scenario import IDEAL, load_scenario

    def get(sc, path):
        v = sc
        for k in path:
            v = getattr(v, k)
        return v

    def leaves(d, prefix=()):
        for k, v in d.items():
            yield from (leaves(v, prefix + (k,)) if isinstance(v, dict) else [(prefix + (k,), v)])

    for name in ("paper-gps", "paper-vision", "paper-hybrid"):
        field = load_scenario(name)
        assert field.physics.steer_backlash_deg > 0 and field.physics.steer_offset_deg != 0  # on in the field
        assert field.vehicle.antenna_z > 0 and field.sensors.gps.latency > 0 and field.field.row_wander_sigma > 0
        assert field.terrain.loose_soil_fraction > 0 and field.sensors.imu1.deviation_b_deg != 0
        # the calibrated field's declination (the field set's medoid: one of the prior's choices, both IMUs)
        assert field.sensors.imu1.declination_deg == field.sensors.imu2.declination_deg in (0.0, -5.4)
        assert 5 in field.ekf.gps.fix_qualities  # RTK float fused, as navsat_transform does
        ideal = load_scenario(name, ["sim.ideal=true"])
        for path, off in leaves(IDEAL):
            assert get(ideal, path) == off, path
        # an explicit override wins over ideal: the ideal field plus one source
        one = load_scenario(name, ["physics.steer_backlash_deg=3", "sim.ideal=true"])
        assert one.physics.steer_backlash_deg == 3.0 and one.physics.steer_offset_deg == 0.0 and one.vehicle.antenna_z == 0.0
        # everything else is the scenario's own (imu2 keeps its own noise, the layout stays)
        assert ideal.sensors.imu2.gyro_sigma == field.sensors.imu2.gyro_sigma and ideal.field.n_plots == field.field.n_plots
    assert load_scenario("default").physics.steer_backlash_deg == 0.0  # ideal scenarios: off


def test_a_sweep_with_sim_ideal_runs_the_ideal_field_plus_its_grid_keys(tmp_path):
    from optnav.sweep.design import load_sweep

    toml = tmp_path / "s.toml"
    toml.write_text('name = "t"\nbase = "paper-gps"\nseeds = [1]\n[set]\n"sim.ideal" = true\n'
                    '[grid]\n"vehicle.antenna_z" = [0.0, 1.5]\n')
    cfg, root = load_sweep(toml)
    specs = cfg.runs(root)
    assert [s.scenario["vehicle"]["antenna_z"] for s in specs] == [0.0, 1.5]
    assert all(s.scenario["physics"]["steer_backlash_deg"] == 0.0 for s in specs)
