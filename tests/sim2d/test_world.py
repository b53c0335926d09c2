"""pymunk world: motor / tyre / servo physics, terrain disturbances, plant contacts."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst

from optnav.scenario import Scenario
from optnav.sim2d.terrain import GRAVITY
from optnav.sim2d.world import World
from world_stubs import DT, drive, stub_field

def scenario(roughness=0.0, **physics):
    sc = Scenario()
    upd = {"terrain": sc.terrain.model_copy(update={"roughness": roughness})}
    if physics:
        upd["physics"] = sc.physics.model_copy(update=physics)
    return sc.model_copy(update=upd)


def with_terrain(sc, **kw):
    return sc.model_copy(update={"terrain": sc.terrain.model_copy(update=kw)})


def circle_radius(xy):
    """Least-squares (algebraic) circle fit."""
    x, y = xy[:, 0], xy[:, 1]
    A = np.column_stack([2 * x, 2 * y, np.ones_like(x)])
    (cx, cy, c), *_ = np.linalg.lstsq(A, x**2 + y**2, rcond=None)
    return math.sqrt(c + cx**2 + cy**2)


@pytest.mark.parametrize("yaw", [0.0, 0.7])
def test_straight_run_on_flat_ground_goes_straight_at_the_motor_model_speed(yaw):
    w = World(scenario().world, stub_field(), seed=0)
    w.reset((1.0, 2.0, yaw), 0.0)
    states = drive(w, 0.5, 0.0, 600)
    xy = np.array([[s.x, s.y] for s in states])
    d = xy - [1.0, 2.0]
    along = d @ [math.cos(yaw), math.sin(yaw)]
    cross = d @ [-math.sin(yaw), math.cos(yaw)]
    assert along[-1] > 20.0
    assert np.max(np.abs(cross[along < 20.0])) < 1e-3
    assert abs(states[-1].yaw - yaw) < 1e-6
    # steady state: motor_force*u - back_emf*v = crr*m*g  (tyre slip is a fraction of a percent)
    sc = w.cfg
    v_pred = (sc.physics.motor_force * 0.5 - sc.terrain.rolling_resistance * sc.vehicle.mass * GRAVITY) / sc.physics.motor_back_emf
    assert states[-1].vx == pytest.approx(v_pred, rel=0.02)
    assert w.steady_speed(0.5) == pytest.approx(v_pred)
    assert abs(states[-1].vy) < 1e-9 and abs(states[-1].yaw_rate) < 1e-9


def test_acceleration_output_matches_speed_change():
    w = World(scenario().world, stub_field(), seed=0)
    w.reset((0.0, 0.0, 0.3), 0.0)
    states = drive(w, 0.6, 0.0, 40)
    v = np.array([s.vx for s in states])
    ax = np.array([s.ax for s in states])
    np.testing.assert_allclose(ax[1:], np.diff(v) / DT, atol=1e-6)
    assert ax[0] > 1.0  # it does accelerate from rest


def test_motor_below_breakaway_does_not_move():
    sc = scenario()
    w = World(sc.world, stub_field(), seed=0)
    w.reset((0.0, 0.0, 0.0), 0.0)
    u = 0.5 * sc.terrain.rolling_resistance * sc.vehicle.mass * GRAVITY / sc.physics.motor_force
    s = drive(w, u, 0.0, 100)[-1]
    assert abs(s.x) < 1e-9 and abs(s.vx) < 1e-9


def test_constant_steer_gives_kinematic_turning_radius_at_low_speed():
    sc = scenario()
    L = sc.vehicle.wheelbase
    for delta in (0.25, 0.5):
        w = World(sc.world, stub_field(), seed=0)
        w.reset((0.0, 0.0, 0.0), 0.0)
        drive(w, 0.3, delta, 60)  # settle the servo and the speed
        states = drive(w, 0.3, delta, 200)
        assert states[-1].vx < 0.45
        xy = np.array([[s.x, s.y] for s in states])
        assert circle_radius(xy) == pytest.approx(L / math.tan(delta), rel=0.03)
        assert states[-1].steer == pytest.approx(delta, abs=1e-6)
        # yaw rate = v tan(δ) / L
        s = states[-1]
        assert s.yaw_rate == pytest.approx(s.vx * math.tan(delta) / L, rel=0.03)


def test_skids_when_the_turn_asks_more_than_friction():
    sc = with_terrain(scenario(), friction=0.1)
    w = World(sc.world, stub_field(), seed=0)
    w.reset((0.0, 0.0, 0.0), 1.2)
    delta = sc.vehicle.max_steer
    states = drive(w, 1.0, delta, 200)[60:]
    r_kin = sc.vehicle.wheelbase / math.tan(delta)
    xy = np.array([[s.x, s.y] for s in states])
    assert circle_radius(xy) > 1.3 * r_kin
    assert max(abs(s.vy) for s in states) > 0.05  # sideways slip of the rear axle


def test_servo_lag_and_rate_limit():
    sc = scenario()
    veh = sc.vehicle
    w = World(sc.world, stub_field(), seed=0)
    w.reset((0.0, 0.0, 0.0), 0.0)
    steer = [w.steer] + [s.steer for s in drive(w, 0.0, 10.0, 40)]  # asks far beyond the limit
    rate = np.abs(np.diff(steer)) / DT
    assert rate.max() <= veh.max_steer_rate * (1 + 1e-9)
    assert rate.max() == pytest.approx(veh.max_steer_rate, rel=1e-6)  # rate-limited while far off
    assert steer[-1] == pytest.approx(veh.max_steer, abs=1e-4)
    assert max(steer) <= veh.max_steer + 1e-12
    # with a fast servo the first-order lag shows: 1 - exp(-t/τ) of a small step
    fast = sc.model_copy(update={"vehicle": veh.model_copy(update={"max_steer_rate_deg": 1000.0})})
    w = World(fast.world, stub_field(), seed=0)
    w.reset((0.0, 0.0, 0.0), 0.0)
    tau = veh.steer_time_constant
    s = drive(w, 0.0, 0.1, 3)
    for k, st in enumerate(s, start=1):
        assert st.steer == pytest.approx(0.1 * (1 - math.exp(-k * DT / tau)), rel=1e-9)


def test_rough_ground_changes_speed_under_a_fixed_command():
    def speeds(sc, seed):
        w = World(sc.world, stub_field(), seed=seed)
        w.reset((0.0, 0.0, 0.0), 0.0)
        v = np.array([s.vx for s in drive(w, 0.5, 0.0, 700)])
        return v[100:]

    flat = speeds(scenario(0.0), 0)
    rough = speeds(scenario(1.5), 0)
    assert flat.std() < 1e-4
    assert rough.std() > 0.01
    assert abs(rough.mean() - flat.mean()) > 0.01


def test_gully_slows_and_kicks_the_rover():
    sc = with_terrain(scenario(1.0), gullies_per_100m=10.0, side_slope_sigma_deg=0.0, rolling_resistance_sigma=0.0,
                      gully_depth=0.08, gully_max_angle_deg=40.0)
    w = World(sc.world, stub_field(bounds=(0.0, -3.0, 40.0, 3.0)), seed=3)
    assert len(w.terrain.gullies) == 4
    w.reset((0.0, 0.0, 0.0), 0.0)
    states = drive(w, 0.5, 0.0, 900)
    s = np.array([[st.x, st.vx, st.yaw_rate, st.pitch, st.roll] for st in states])
    assert s[-1, 0] > 35.0
    assert np.max(np.abs(s[:, 2])) > 1e-3  # yaw disturbance
    assert np.max(np.abs(s[:, 3])) > 0.02  # pitch in the gullies
    assert s[100:, 1].min() < w.steady_speed(0.5) - 0.02  # speed dips


def test_slope_sign_conventions_and_side_push():
    sc = scenario(1.0)
    w = World(sc.world, stub_field(), seed=0)
    X, Y = np.meshgrid(
        w.terrain.origin[0] + w.terrain.resolution * np.arange(w.terrain.shape[1]),
        w.terrain.origin[1] + w.terrain.resolution * np.arange(w.terrain.shape[0]),
    )
    g = w.terrain.grid
    g[..., 0] = sc.terrain.rolling_resistance
    g[..., 1] = 0.0
    g[..., 2] = 0.05  # ground rises to the north
    g[..., 3] = 0.05 * Y
    st = w.reset((0.0, 0.0, 0.0), 0.0)  # heading east: left side is uphill
    assert st.roll == pytest.approx(math.atan(0.05), rel=1e-6) and st.pitch == pytest.approx(0.0, abs=1e-9)
    states = drive(w, 0.5, 0.0, 200)
    assert states[-1].y < -0.005  # pushed downhill (south)
    st = w.reset((0.0, 0.0, math.pi / 2), 0.0)  # heading north: climbing, nose up
    assert st.pitch == pytest.approx(-math.atan(0.05), rel=1e-6) and st.roll == pytest.approx(0.0, abs=1e-9)
    up = drive(w, 0.5, 0.0, 300)[-1].vx
    assert up < w.steady_speed(0.5) - 0.05  # gravity along the slope slows it


def test_wheel_spin_is_visible_in_wheel_angles():
    sc = with_terrain(scenario(), friction=0.05)
    w = World(sc.world, stub_field(), seed=0)
    w.reset((0.0, 0.0, 0.0), 0.0)
    s = drive(w, 1.0, 0.0, 40)[-1]
    rolled = s.wheel_angle_left * sc.vehicle.wheel_radius
    assert rolled > 2.0 * s.x  # the wheels spin
    w = World(scenario().world, stub_field(), seed=0)
    w.reset((0.0, 0.0, 0.0), 0.0)
    s = drive(w, 0.5, 0.0, 200)[-1]
    assert s.wheel_angle_left * sc.vehicle.wheel_radius == pytest.approx(s.x, rel=0.01)
    assert s.wheel_angle_left == pytest.approx(s.wheel_angle_right, rel=1e-12)


def test_plant_contacts_counted_when_driving_through_a_row():
    sc = scenario()
    W = sc.vehicle.track_width
    xs = np.arange(3.0, 11.0, 0.5)  # 16 plants
    path = np.concatenate([np.column_stack([np.arange(0, 20, 0.1), np.full(200, y)]) for y in (-0.485, 0.485)])
    w = World(sc.world, stub_field(path), seed=0)
    w.reset((0.0, 0.0, 0.0), 0.0)
    drive(w, 0.5, 0.0, 400)
    assert w.state.x > 15.0
    assert w.crop_contacts == 0 and not w.contacted_plants  # in the path between the rows: no damage

    wheel_line = np.column_stack([xs, np.full_like(xs, W / 2.0)])
    far = np.array([[30.0, 5.0]])  # never reached
    for chassis in (True, False):
        w = World(scenario(chassis_hits_plants=chassis).world, stub_field(np.vstack([far, wheel_line])), seed=0)
        w.reset((0.0, 0.0, 0.0), 0.0)
        drive(w, 0.5, 0.0, 400)
        assert w.contacts_by_kind["wheel"] == 2 * len(xs)  # rear-left and front-left wheel
        assert w.contacts_by_kind["chassis"] == (len(xs) if chassis else 0)
        assert w.crop_contacts == sum(w.contacts_by_kind.values())
        assert w.contacted_plants == set(range(1, len(xs) + 1))

    centre_line = np.column_stack([xs, np.zeros_like(xs)])  # straddled: only the chassis touches
    w = World(sc.world, stub_field(centre_line), seed=0)
    w.reset((0.0, 0.0, 0.0), 0.0)
    drive(w, 0.5, 0.0, 400)
    assert w.contacts_by_kind == {"wheel": 0, "chassis": len(xs)}
    w.reset((0.0, 0.0, 0.0), 0.0)
    assert w.crop_contacts == 0 and not w.contacted_plants


def test_same_seed_same_run_other_seed_differs():
    def run(seed):
        w = World(scenario(1.0).world, stub_field(), seed=seed)
        w.reset((0.0, 0.0, 0.1), 0.2)
        return np.array([[s.x, s.y, s.yaw, s.vx, s.roll] for s in drive(w, 0.6, 0.05, 300)])

    a, b, c = run(4), run(4), run(5)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)


def test_bad_step_inputs_are_refused():
    w = World(scenario().world, stub_field(), seed=0)
    w.reset()
    with pytest.raises(ValueError, match="dt"):
        w.step(0.5, 0.0, 0.0)
    with pytest.raises(ValueError, match="motor"):
        w.step(float("nan"), 0.0, DT)
    with pytest.raises(ValueError, match="pose"):
        w.reset((0.0, float("inf"), 0.0))
    s = w.step(5.0, 0.0, DT)  # clipped to full command
    s2 = World(scenario().world, stub_field(), seed=0)
    s2.reset()
    assert s.vx == s2.step(1.0, 0.0, DT).vx


def test_reverse_driving_follows_the_kinematics():
    sc = scenario()
    w = World(sc.world, stub_field(), seed=0)
    w.reset((0.0, 0.0, 0.0), 0.0)
    states = drive(w, -0.4, 0.3, 200)
    s = states[-1]
    assert s.vx < -0.2
    assert s.yaw_rate == pytest.approx(s.vx * math.tan(0.3) / sc.vehicle.wheelbase, rel=0.03)
    assert s.wheel_angle_left < 0.0


@settings(max_examples=12, deadline=None)
@given(
    substeps=hst.integers(1, 6),
    roughness=hst.sampled_from([0.0, 1.0, 3.0]),
    friction=hst.sampled_from([0.1, 0.8]),
    commands=hst.lists(hst.tuples(hst.floats(-1.0, 1.0), hst.floats(-1.0, 1.0)), min_size=5, max_size=5),
)
def test_stays_bounded_under_any_command_sequence(substeps, roughness, friction, commands):
    sc = with_terrain(scenario(roughness, substeps=substeps), friction=friction)
    w = World(sc.world, stub_field(bounds=(-20.0, -20.0, 20.0, 20.0)), seed=1)
    w.reset((0.0, 0.0, 0.0), 0.0)
    v_free = sc.physics.motor_force / sc.physics.motor_back_emf  # no-load speed at full command
    for motor, steer in commands:
        for s in drive(w, motor, steer, 30):
            vals = (s.x, s.y, s.yaw, s.vx, s.vy, s.yaw_rate, s.ax, s.ay, s.roll, s.pitch)
            assert all(math.isfinite(v) for v in vals)
            assert math.hypot(s.vx, s.vy) < 1.2 * v_free + 0.5
            assert abs(s.yaw_rate) < 10.0
            assert abs(s.steer) <= sc.vehicle.max_steer + 1e-12


def test_wheels_stand_still_while_rolling_resistance_holds_the_rover():
    sc = scenario()
    w = World(sc.world, stub_field(), seed=0)
    w.reset((0.0, 0.0, 0.0), 0.0)
    u = 0.5 * sc.terrain.rolling_resistance * sc.vehicle.mass * GRAVITY / sc.physics.motor_force
    s = drive(w, u, 0.0, 400)[-1]
    assert s.wheel_angle_left == 0.0 and s.wheel_angle_right == 0.0  # encoders must not creep


@pytest.mark.parametrize("com", [0.3, 0.7])
def test_off_centre_mass_keeps_steady_speed_and_kinematic_radius(com):
    sc = scenario(com_ahead_of_rear_axle=com)
    w = World(sc.world, stub_field(), seed=0)
    w.reset((0.0, 0.0, 0.0), 0.0)
    assert drive(w, 0.5, 0.0, 300)[-1].vx == pytest.approx(w.steady_speed(0.5), rel=0.02)
    w.reset((0.0, 0.0, 0.0), 0.0)
    drive(w, 0.3, 0.4, 60)
    xy = np.array([[s.x, s.y] for s in drive(w, 0.3, 0.4, 200)])
    assert circle_radius(xy) == pytest.approx(sc.vehicle.wheelbase / math.tan(0.4), rel=0.03)


def test_turned_front_tyre_touches_a_plant_beside_it():
    sc = scenario()
    plant = np.array([[0.80, 0.40]])  # beside the front-left tyre, clear of it while straight
    w = World(sc.world, stub_field(plant, radius=0.02), seed=0)
    w.reset((0.0, 0.0, 0.0), 0.0)
    drive(w, 0.0, 0.0, 5)
    assert w.crop_contacts == 0
    drive(w, 0.0, sc.vehicle.max_steer, 20)  # turn the wheels on the spot
    assert w.contacts_by_kind == {"wheel": 1, "chassis": 0}
    assert w.contacted_plants == {0}
