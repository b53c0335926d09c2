"""The NMPC on slow actuators (issue 27): it never plans to stop before the path's end (the progress
floor ``mpc.v_progress``), its reference speed keeps the curvature rate within the steering
actuator's rate (``mpc.rate_margin``), and in the hybrid it drives the rows at the rows' speed, the
turns by the planned turns' profile, and its fallbacks are logged (``mpc_source``).

Before the floor the NMPC stalled for good in the field set's headland turns: ~150 cm on 9 of 10
GPS parents in the field-set rankings (docs/notes/2026-12-25-tracker-comparison.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from optnav.bench.mpc import closed_loop
from optnav.models.vehicle import VehicleParams
from optnav.navigators.mpc import speed_profile, steer_rate_cap
from optnav.planners.mpc.config import MPCConfig
from optnav.planners.mpc.nmpc import NMPC
from optnav.planners.mpc.receding_horizon import PathReference, RecedingHorizonTracker
from optnav.planners.pure_pursuit import PurePursuitConfig

SLOW = VehicleParams(steer_actuator="linear", steer_stroke_speed=0.0254, steer_arm=0.15)  # 0.169 rad/s = 9.7 deg/s


def u_turn(radius: float = 0.6, straight: float = 2.0, ds: float = 0.03, speed: float = 0.3) -> PathReference:
    """Straight, a left half circle of ``radius`` [m], straight back: with 0.6 m tighter than the
    rover's minimum radius (L / tan 40° = 0.89 m), the turn cannot be followed, as in the field set's
    recorded headland turns (their recorded curvature reaches 61° of equivalent steering)."""
    s1 = np.arange(0.0, straight, ds)
    a = np.arange(0.0, math.pi, ds / radius)
    xy = np.concatenate([np.stack([s1, 0 * s1], 1), np.stack([straight + radius * np.sin(a), radius - radius * np.cos(a)], 1),
                         np.stack([straight - s1, np.full_like(s1, 2 * radius)], 1)])
    yaw = np.concatenate([0 * s1, a, np.full_like(s1, math.pi)])
    k = np.concatenate([0 * s1, np.full_like(a, 1.0 / radius), 0 * s1])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    keep = np.concatenate([[True], np.diff(s) > 1e-6])
    return PathReference.from_arrays(xy[keep], yaw[keep], s[keep], k[keep], np.full(int(keep.sum()), speed), None, None)


def _drive(v_progress: float, max_time: float) -> dict[str, np.ndarray]:
    cfg = MPCConfig(horizon=30, dt=0.1, enforce_time_budget=False, v_progress=v_progress)
    tr = RecedingHorizonTracker(NMPC(cfg, SLOW, solver="fatrop"), cfg, SLOW)
    return closed_loop(tr, u_turn(), SLOW, 0.1, max_time=max_time)


def test_without_the_progress_floor_the_nmpc_stops_for_good_in_a_turn_tighter_than_the_lock_and_with_it_drives_on():
    ref = u_turn()
    stalled = _drive(0.0, 30.0)
    # the old behaviour: standing still at the turn's entry is the optimum (the lag cost < the turn error)
    assert stalled["s"][-1] < 2.8 and np.max(stalled["v"][-100:]) < 0.02
    moving = _drive(0.1, 60.0)
    assert moving["s"][-1] > ref.length - 0.2  # through the turn to the end of the path
    assert np.min(moving["v"][20:-5]) >= 0.1 - 1e-3  # never below the floor once it was reached


def test_the_floor_bounds_every_stage_but_yields_to_the_end_of_path_ramp():
    cfg = MPCConfig(horizon=20, dt=0.1, enforce_time_budget=False, v_progress=0.1, w_speed=50.0)
    nmpc = NMPC(cfg, SLOW, solver="fatrop")
    n = cfg.horizon + 1
    ref = np.zeros((n, 6))
    ref[:, 0] = 0.02 * np.arange(n)
    ref[:, 3] = 0.02  # the reference asks for 0.02 m/s: the floor holds the plan at 0.1
    sol = nmpc.solve(np.array([0.0, 0.0, 0.0, 0.1, 0.0]), np.zeros(2), ref, None, None)
    assert sol.success and np.all(sol.X[1:, 3] >= 0.02 - 1e-6)  # min(floor, v_ref): the ramp to the end wins
    ref[:, 3] = np.linspace(0.3, 0.0, n)  # the end-of-path ramp: a stop is allowed where it reaches 0
    sol = nmpc.solve(np.array([0.0, 0.0, 0.0, 0.3, 0.0]), np.zeros(2), ref, None, None)
    floor = np.minimum(0.1, ref[1:, 3])
    assert sol.success and np.all(sol.X[1:, 3] >= floor - 1e-6) and sol.X[-1, 3] < 0.1
    ref[:, 3] = 0.3
    sol = nmpc.solve(np.array([0.0, 0.0, 0.0, 0.0, 0.0]), np.zeros(2), ref, None, None)  # from standstill: reached at a_max
    reach = np.minimum(0.1, SLOW.max_accel * cfg.dt * np.arange(1, n))
    assert sol.success and np.all(sol.X[1:, 3] >= reach - 1e-6)


def _clothoid_s_turn(ds: float = 0.02):
    """Curvature 0 → 1 1/m over 1 m, held 1 m, back to 0 over 1 m: a turn entry at the actuator's mercy."""
    s = np.arange(0.0, 8.0, ds)
    k = np.interp(s, [0.0, 2.0, 3.0, 4.0, 5.0, 8.0], [0.0, 0.0, 1.0, 1.0, 0.0, 0.0])
    return s, k


def test_the_reference_speed_keeps_the_steering_within_the_actuators_rate():
    s, k = _clothoid_s_turn()
    pp = PurePursuitConfig()
    L, margin = SLOW.wheelbase, 0.8
    cap = steer_rate_cap(s, k, L, SLOW.max_steer_rate, margin, smoothing=0.0, v_floor=0.05)
    v = speed_profile(s, k, L, pp, 0.8, 0.25, 0.25, cap)
    delta_rate = np.abs(np.gradient(np.arctan(k * L), s)) * v  # dδ/dt = dδ/ds · v  [rad/s]
    assert np.max(delta_rate) <= margin * SLOW.max_steer_rate * 1.05  # within the bound (5 %: np.gradient at the kinks)
    plain = speed_profile(s, k, L, pp, 0.8, 0.25, 0.25)
    # the speed law alone asks for more than the actuator has on the ramps — the cap is what keeps it within
    assert np.max(np.abs(np.gradient(np.arctan(k * L), s)) * plain) > 1.5 * SLOW.max_steer_rate
    # a fast actuator (the RC servo, 90 deg/s) is not slowed where the speed law is already slow enough
    fast = VehicleParams()
    v_fast = speed_profile(s, k, L, pp, 0.8, 0.25, 0.25, steer_rate_cap(s, k, L, fast.max_steer_rate, margin, 0.0, 0.05))
    assert np.all(v_fast >= v - 1e-9) and np.mean(v_fast) > np.mean(v)


def test_the_rate_cap_smooths_the_recordings_noise_before_taking_its_rate():
    s, k = _clothoid_s_turn()
    noisy = k + 0.08 * np.random.default_rng(0).standard_normal(len(s))  # a recorded row's |κ| ~ 0.08 1/m
    raw = steer_rate_cap(s, noisy, SLOW.wheelbase, SLOW.max_steer_rate, 0.8, smoothing=0.0, v_floor=0.05)
    smooth = steer_rate_cap(s, noisy, SLOW.wheelbase, SLOW.max_steer_rate, 0.8, smoothing=0.3, v_floor=0.05)
    rows = s < 1.5
    assert np.median(raw[rows]) < 0.2  # the noise's rate alone would crawl the rows
    assert np.median(smooth[rows]) > 0.8  # smoothed: the rows are rows
    assert np.max(smooth[(s > 2.2) & (s < 2.8)]) < 0.35  # and the real ramp is still slow (0.18-0.29 m/s without noise)


@pytest.fixture(scope="module")
def hybrid_run():
    from optnav.experiments.episode import run_episode
    from optnav.experiments.trials import record
    from optnav.navigators.hybrid import HybridNavigator
    from optnav.scenario import load_scenario

    sc = load_scenario("field-best", ["field.row_length=10.0", "route.n_paths=2", "sim.progress=false", "vehicle.steer_actuator=linear",
                                      "hybrid.local_planner=pure_pursuit", "hybrid.turn_tracker=nmpc"])
    rec = record(sc)
    nav = HybridNavigator(sc)
    res = run_episode(sc, nav, seed=1, waypoints=rec.waypoints, max_time=25.0)
    return sc, nav, res


def test_the_hybrids_nmpc_drives_the_rows_at_the_rows_speed_and_the_turns_by_the_planned_profile(hybrid_run):
    sc, nav, res = hybrid_run
    assert nav.nmpc_turns and nav.mpc is not None  # pure pursuit in the rows, the NMPC in the turns
    ref, tr = nav.mpc.ref, nav.gps.tracking
    assert ref is not None and len(tr.turn_spans)
    in_span = np.any((ref.s[:, None] >= tr.turn_spans[None, :, 0]) & (ref.s[:, None] <= tr.turn_spans[None, :, 1]), axis=1)
    assert np.array_equal(ref.is_turn, in_span)  # the planned turns, not a curvature threshold on the rows' noise
    rows = ~in_span & (ref.s > 1.0) & (ref.s < tr.turn_spans[0, 0] - 2.0)
    assert np.median(ref.speed[rows]) > 2 * sc.headland.speed  # the rows are not driven at the headland's speed
    planned = np.interp(ref.s, *tr.speed)
    assert np.all(ref.speed <= planned + 1e-9)  # and nowhere faster than the planned turns' profile


def test_the_hybrids_nmpc_ticks_and_their_source_are_logged(hybrid_run):
    _, nav, res = hybrid_run
    log = res.log
    src = log["mpc_source"].to_numpy(float)
    ran = np.isfinite(src)
    assert ran.any() and set(np.unique(src[ran])) <= {0.0, 1.0, 2.0}  # plan / shifted plan / pure-pursuit fallback
    assert nav.mpc.stats.solves == int(ran.sum())  # every NMPC tick, and only those, is in the log
    assert int((src[ran] > 0).sum()) == nav.mpc.stats.shifted + nav.mpc.stats.pure_pursuit  # each fallback counted
