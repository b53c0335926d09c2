"""MPC trackers as controllers: reference handling, the controller protocol, scenario wiring."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from optnav.config import ConfigError
from optnav.navigators import make_controller
from optnav.messages import EpisodeContext, Observation, TrueState
from optnav.models.bicycle import kinematic_rhs, rk4_step
from optnav.navigators.mpc import INFO_KEYS, MPCNavigator, speed_profile, turn_mask_from_curvature
from optnav.planners.pure_pursuit import PurePursuitConfig
from optnav.planners.mpc.receding_horizon import PathReference
from optnav.scenario import Scenario, load_scenario


def straight_route(length: float = 30.0, speed: float = 0.6) -> SimpleNamespace:
    s = np.arange(0.0, length, 0.03)
    n = len(s)
    return SimpleNamespace(xy=np.stack([s, np.zeros(n)], 1), yaw=np.zeros(n), s=s, curvature=np.zeros(n),
                           speed=np.full(n, speed), is_turn=np.zeros(n, bool))


# ----------------------------------------------------------------------------- reference


def test_speed_profile_law_and_braking():
    pp = PurePursuitConfig()
    s = np.arange(0.0, 20.0, 0.03)
    kappa = np.where((s > 10.0) & (s < 13.0), 1.0, 0.0)
    v = speed_profile(s, kappa, 0.75, pp, 1.2, accel=0.5, decel=1.0)
    assert v[0] == pytest.approx(pp.v_max)
    in_turn = v[(s > 10.2) & (s < 12.8)]
    expected = min(max(pp.speed_gain / math.atan(0.75), pp.v_min), pp.v_max)
    np.testing.assert_allclose(in_turn, expected)
    dv2 = np.diff(v**2) / np.diff(s)
    assert np.all(dv2 >= -2.0 * 1.0 - 1e-9) and np.all(dv2 <= 2.0 * 0.5 + 1e-9)
    assert v[np.searchsorted(s, 9.9)] < pp.v_max  # slows before the turn starts


def test_turn_mask_dilates_curved_stretches():
    s = np.arange(0.0, 10.0, 0.1)
    kappa = np.where((s > 4.0) & (s < 5.0), 1.0, 0.0)
    m = turn_mask_from_curvature(s, kappa, dilate=0.5)
    assert m[np.searchsorted(s, 3.7)] and m[np.searchsorted(s, 5.4)]
    assert not m[np.searchsorted(s, 3.2)] and not m[np.searchsorted(s, 6.0)]
    assert not turn_mask_from_curvature(s, np.zeros_like(s)).any()


@settings(max_examples=30, deadline=None)
@given(st.floats(0.5, 19.5), st.floats(-0.4, 0.4))
def test_projection_on_a_straight(x, offset):
    ref = PathReference.from_route(straight_route(20.0))
    pr = ref.project(np.array([x, offset]))
    s, lat = pr.s, pr.lateral
    assert s == pytest.approx(x, abs=1e-9)
    assert lat == pytest.approx(offset, abs=1e-9)  # left of the path is positive


def test_projection_with_hint_does_not_jump_to_the_parallel_row():
    # out along y = 0, U-turn, back along y = 1.94
    a = np.arange(0.0, 10.0, 0.03)
    th = np.linspace(-np.pi / 2, np.pi / 2, 100)
    arc = np.stack([10.0 + 0.97 * np.cos(th), 0.97 + 0.97 * np.sin(th)], 1)
    back = np.stack([a[::-1], np.full(len(a), 1.94)], 1)
    xy = np.vstack([np.stack([a, np.zeros(len(a))], 1), arc[1:], back[1:]])
    d = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(d)])
    yaw = np.arctan2(*np.gradient(xy, axis=0)[:, ::-1].T)
    ref = PathReference.from_arrays(xy, yaw, s, np.zeros(len(s)), np.full(len(s), 0.5))
    p = np.array([2.0, 1.0])  # 1.0 m left of the first row, 0.94 m right of the return row
    s_free = ref.project(p).s
    pr = ref.project(p, hint=60, window=(3.0, 3.0))  # 100 samples either side
    s_hint, lat = pr.s, pr.lateral
    assert s_free > 15.0  # the global nearest point is on the way back
    assert s_hint == pytest.approx(2.0, abs=1e-6) and lat == pytest.approx(1.0, abs=1e-6)


def test_reference_input_is_validated():
    r = straight_route(5.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        PathReference.from_arrays(r.xy, r.yaw, r.s[::-1], r.curvature, r.speed)
    bad = r.speed.copy()
    bad[3] = np.nan
    with pytest.raises(ValueError, match="speed contains NaN"):
        PathReference.from_arrays(r.xy, r.yaw, r.s, r.curvature, bad)
    with pytest.raises(ValueError, match="curvature has 3 samples"):
        PathReference.from_arrays(r.xy, r.yaw, r.s, r.curvature[:3], r.speed)


# ----------------------------------------------------------------------------- controller


def drive(nav: MPCNavigator, route: SimpleNamespace, pose0, seconds: float, dt: float = 0.05):
    """Closed loop against a plain plant: kinematic bicycle, first-order servo, first-order
    speed response to the motor command (steady state = inverse of the PID feed-forward)."""
    sc = nav.scenario
    ctx = EpisodeContext(scenario=sc, field=None, route=route, geo=None, dt=dt, seed=0)
    nav.reset(ctx)
    veh, pid = sc.vehicle, sc.pid
    x, y, yaw = pose0
    v = steer = 0.0
    out = []
    for k in range(int(seconds / dt)):
        truth = TrueState(t=k * dt, x=x, y=y, yaw=yaw, vx=v, vy=0.0, yaw_rate=0.0, steer=steer)
        act = nav.step(Observation(t=k * dt, truth=truth))
        out.append((truth, act))
        if act.done:
            break
        steer += (act.steer - steer) * (1.0 - math.exp(-dt / veh.steer_time_constant))
        steer = float(np.clip(steer, -veh.max_steer, veh.max_steer))
        v_ss = max(act.motor - pid.u0, 0.0) / pid.k_ff
        v += (v_ss - v) * dt / 0.3
        x, y, yaw = rk4_step(kinematic_rhs, np.array([x, y, yaw]), np.array([v, steer]), dt, veh.wheelbase)
    return out


@pytest.mark.parametrize("method", ["nmpc", "ltv_mpc"])
def test_controller_converges_on_a_straight_with_offset(method):
    sc = Scenario().model_copy(update={"mpc": Scenario().mpc.model_copy(update={"localization": "truth", "enforce_time_budget": False})})
    nav = MPCNavigator(sc, method)
    out = drive(nav, straight_route(30.0), (0.0, 0.25, 0.0), seconds=14.0)
    lat = np.array([a.info["path_lateral"] for _, a in out])
    t = np.array([tr.t for tr, _ in out])
    assert abs(lat[0]) > 0.24
    assert np.max(np.abs(lat[t > 10.0])) < 0.02
    for _, a in out:
        assert set(a.info) == set(INFO_KEYS)
        assert abs(a.steer) <= sc.vehicle.max_steer + 1e-9 and -1.0 <= a.motor <= 1.0
    assert out[-1][0].vx > 0.4  # moving at the reference speed, not stalled
    assert nav.stats.failed == 0


def test_motor_output_mode_drives_without_the_pid():
    base = Scenario()
    sc = base.model_copy(update={"mpc": base.mpc.model_copy(update={"localization": "truth", "output": "motor", "enforce_time_budget": False})})
    nav = MPCNavigator(sc, "ltv_mpc")
    out = drive(nav, straight_route(12.0), (0.0, 0.1, 0.0), seconds=30.0)
    assert out[-1][1].done  # reached the end of the path and asked to stop
    assert np.max(np.abs([a.info["path_lateral"] for _, a in out[-40:]])) < 0.03


def test_ekf_mode_needs_recorded_waypoints():
    nav = MPCNavigator(Scenario(), "ltv_mpc")
    ctx = EpisodeContext(scenario=Scenario(), field=None, route=straight_route(), geo=None, dt=0.05, seed=0)
    with pytest.raises(ConfigError, match="waypoints"):
        nav.reset(ctx)


def test_controllers_and_scenario_are_wired():
    sc = load_scenario("tracker-comparison")
    assert sc.experiment.kind == "tracker_comparison" and sc.mpc.enforce_time_budget is False
    for name, cls_method in (("nmpc", "nmpc"), ("ltv_mpc", "ltv_mpc")):
        c = make_controller(name, sc)
        assert isinstance(c, MPCNavigator) and c.method == cls_method
    with pytest.raises(ConfigError, match="mpc.solver"):
        load_scenario("tracker-comparison", ["mpc.solver=snopt"])
    with pytest.raises(ConfigError, match="mpc.v_min"):
        load_scenario("default", ["mpc.v_min=1.0", "mpc.v_max=0.5"])


@pytest.mark.slow
def test_nmpc_episode_in_the_world_finishes():
    from optnav.experiments.episode import run_episode

    sc = load_scenario("default", ["field.row_length=8", "route.n_paths=2", "mpc.enforce_time_budget=false"])
    rec = run_episode(sc, controller="reference")
    res = run_episode(sc, controller="nmpc", waypoints=rec.waypoints)
    assert res.stop_reason == "path end reached"
    # (the recording of this tiny layout ends before the route does, so only the turn is scored)
    assert res.metrics["lateral_error_turns_mean_cm"] < 5.0
    assert res.metrics["crop_contacts"] == 0
    assert (res.log["mpc_source"].dropna() == 0).mean() > 0.99  # NaN while the EKF initialises


def test_speed_pid_integrates_over_the_reanchored_error():
    """Regression (tracker-comparison study, seed 0 trial 2): the re-anchored plan asks the
    PID for at most speed_reanchor + a_max·dt above the measured speed; a robot stalled in a
    gully holds that error, and the PID must keep integrating it (no integral band)."""
    base = Scenario()
    sc = base.model_copy(update={"mpc": base.mpc.model_copy(update={"localization": "truth"})})
    nav = MPCNavigator(sc, "ltv_mpc")
    dt = 0.05
    nav.reset(EpisodeContext(scenario=sc, field=None, route=straight_route(), geo=None, dt=dt, seed=0))
    err = sc.mpc.speed_reanchor + sc.vehicle.max_accel * dt
    u = np.array([nav.pid.step(err, 0.0, dt) for _ in range(40)])
    rising = u < 1.0
    assert rising[:10].all() and not rising[-5:].any()  # it integrates until the motor is at full effort
    np.testing.assert_allclose(np.diff(u[:10]), [sc.pid.ki * err * dt] * 9, rtol=1e-9, atol=1e-12)


def test_stall_is_logged_and_speed_setpoint_never_reverses():
    base = Scenario()
    sc = base.model_copy(update={"mpc": base.mpc.model_copy(update={"localization": "truth", "enforce_time_budget": False})})
    nav = MPCNavigator(sc, "ltv_mpc")
    dt = 0.05
    nav.reset(EpisodeContext(scenario=sc, field=None, route=straight_route(30.0), geo=None, dt=dt, seed=0))
    events, targets = [], []
    for k in range(int(5.0 / dt)):  # wheels pushed back against a gully edge: stuck at x = 1 m, rolling back
        truth = TrueState(t=k * dt, x=1.0, y=0.0, yaw=0.0, vx=-0.1, vy=0.0, yaw_rate=0.0, steer=0.0)
        act = nav.step(Observation(t=k * dt, truth=truth))
        events += list(act.events)
        targets.append(act.info["v_target"])
    assert sum("stalled" in e for e in events) == 1
    assert any("stalled" in e for e in nav.tracker.events)
    assert min(targets[1:]) >= sc.mpc.v_min - 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("study_seed,trial", [(0, 2), (3, 4)])
def test_ltv_mpc_does_not_stall_in_the_rough_ground_study(study_seed, trial):
    """Regression: compare_trackers study (paper-gps, 10 m rows, roughness 2), study seed 0
    trial 2 — LTV-MPC stalled in a gully until max_time (63 cm mean lateral error, every
    solve "solved"); seed 3 trial 4 stalled the same way once the PID band alone was fixed."""
    from optnav.experiments.episode import run_episode
    from optnav.experiments.trials import record

    sc = load_scenario("paper-gps", ["field.n_plots=1", "field.row_length=10.0", "route.n_paths=3",
                                     "terrain.roughness=2.0", "sim.progress=false", f"seed={study_seed}",
                                     "mpc.enforce_time_budget=false"])
    rec = record(sc)
    res = run_episode(sc, controller="ltv_mpc", seed=study_seed + trial, waypoints=rec.waypoints)
    assert res.stop_reason == "path end reached"
    assert res.metrics["lateral_error_mean_cm"] < 3.0


def test_nmpc_drives_through_the_calibrated_fields_first_headland_turn():
    """Regression (issue 11, README "MPC trackers"): on the calibrated field the NMPC (FATROP)
    stopped in the first headland turn of every tracker-comparison trial (23.9 m of 101.7 m,
    v_target 0 with every solve 'solved', until the progress checker ended the run). The recorded
    turn is tighter than the rover can drive (|κ| up to 2.1 1/m against tan δ_max / L = 1.12 1/m)
    and standing still was the plan's optimum: its reference points followed the plan's own
    speed (floored at half the reference speed) and nothing in the cost charged for lagging them.
    Now they advance on the reference speed's schedule and the NMPC pays w_lag e_lon² for lagging:
    with ``mpc.w_lag=0`` this trial still stops at 24.0 m (and before the fix at 23.9 m). The
    scenario's trial 1, all four paths (≈ 30 s). Pinned to the hardware it was found on (the RC
    servo and the speed-scaled look-ahead, tests/helpers/kind_hardware.py): on the history-matched field's
    slow linear actuator the NMPC does not follow the turns at all (docs/results/field_set_rankings.md),
    an open problem this regression test does not cover."""
    from optnav.experiments.episode import run_episode
    from optnav.experiments.trials import record

    from kind_hardware import KIND_HARDWARE

    sc = load_scenario("tracker-comparison", ["experiment.trials=1", "experiment.plots=false", "sim.progress=false", *KIND_HARDWARE])
    rec = record(sc)
    res = run_episode(sc, controller="nmpc", seed=sc.seed + 1, waypoints=rec.waypoints)
    assert res.stop_reason == "path end reached"
    assert res.metrics["lateral_error_turns_mean_cm"] < 20.0  # 13.3 cm measured (2026-12-23)
    assert res.metrics["lateral_error_rows_mean_cm"] < 15.0  # 9.0 cm (the calibrated field's compass bias)
