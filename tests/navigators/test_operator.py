"""The remote-control operator of the recording run: delay, intermittent corrections, a noisy view."""

import math

import numpy as np
import pytest

from optnav.config import ConfigError
from optnav.experiments.trials import record
from optnav.messages import EpisodeContext, Observation, TrueState
from optnav.navigators.operator import RemoteOperator
from optnav.scenario import load_scenario
from optnav.sim2d.field import generate_field
from optnav.sim2d.route import coverage_route

SHORT = ["field.row_length=8", "field.n_plots=1", "route.n_paths=1"]
QUIET = ["operator.lateral_sigma=0", "operator.heading_sigma_deg=0", "operator.turn_lateral_sigma=0", "operator.pace_cv=0"]


def steers(overrides, jump_at=10, ticks=40):
    """The operator's steering over ``ticks`` with the rover put 0.2 m left of the row at tick ``jump_at`` (a
    disturbance: no command of the operator's moved it, so his prediction does not see it coming)."""
    sc = load_scenario("default", SHORT + QUIET + overrides)
    fld = generate_field(sc.field, 0)
    route = coverage_route(fld, sc.route, sc.vehicle)
    op = RemoteOperator(sc)
    op.reset(EpisodeContext(sc, fld, route, fld.geo, 0.05, 0))
    x0, y0, yaw = float(route.xy[5, 0]), float(route.xy[5, 1]), float(route.yaw[5])
    out = []
    for k in range(ticks):
        d = 0.2 if k >= jump_at else 0.0
        s = TrueState(k * 0.05, x0 - math.sin(yaw) * d, y0 + math.cos(yaw) * d, yaw, 0.0, 0.0, 0.0, 0.0)  # held still: nothing to predict
        out.append(op.step(Observation(k * 0.05, s)).steer)
    return np.array(out)


def test_reaction_delay_shifts_the_correction_by_the_delay():
    now = steers(["operator.reaction_delay=0", "operator.correction_period=0"])
    late = steers(["operator.reaction_delay=0.3", "operator.correction_period=0"])
    first = lambda a: int(np.flatnonzero(np.abs(a - a[0]) > 1e-6)[0])  # noqa: E731
    assert first(now) == 10 and first(late) == 10 + 6  # 0.3 s = 6 ticks of 50 ms
    assert now[-1] < -0.05 and now[-1] == pytest.approx(late[-1], abs=0.02)  # steers right, back to the row


def test_corrections_are_intermittent_and_held_in_between():
    a = steers(["operator.reaction_delay=0", "operator.correction_period=0.4"])
    changed = np.flatnonzero(np.abs(np.diff(a)) > 1e-9) + 1
    assert len(changed) > 0 and set(changed % 8) == {0}  # one correction every 0.4 s = 8 ticks


def test_the_operator_records_a_wobblier_path_than_the_truth_driver_and_is_seeded():
    ref = record(load_scenario("default", SHORT + ["navigation.recorder=truth"]))
    sc = load_scenario("default", SHORT + ["navigation.recorder=operator"])
    op, again = record(sc), record(sc)
    assert ref.metrics["controller"] == "reference" and op.metrics["controller"] == "operator"
    assert op.stop_reason == "route end reached" and len(op.waypoints) > 50
    assert op.metrics["lateral_error_rows_mean_cm"] > 3 * ref.metrics["lateral_error_rows_mean_cm"] + 0.5
    assert again.metrics["lateral_error_rows_mean_cm"] == op.metrics["lateral_error_rows_mean_cm"]
    other = record(sc.model_copy(update={"seed": sc.seed + 1, "field": sc.field.model_copy(update={"seed": sc.seed})}))
    assert other.metrics["lateral_error_rows_mean_cm"] != op.metrics["lateral_error_rows_mean_cm"]  # another operator, same field


def test_recorder_and_operator_keys_are_validated():
    with pytest.raises(ConfigError, match="navigation.recorder"):
        load_scenario("default", ["navigation.recorder=human"])
    with pytest.raises(ConfigError, match="operator.reaction_delay"):
        load_scenario("default", ["operator.reaction_delay=-1"])


def test_the_turns_by_eye_error_stops_row_sight_distance_before_the_row():
    sc = load_scenario("default", ["field.row_length=8", "field.n_plots=1", "route.n_paths=2", "operator.row_sight_distance=2.0"])
    fld = generate_field(sc.field, 0)
    route = coverage_route(fld, sc.route, sc.vehicle)
    op = RemoteOperator(sc)
    op.reset(EpisodeContext(sc, fld, route, fld.geo, 0.05, 0))
    by_eye, turn, s = np.array(op._by_eye), np.asarray(route.is_turn, bool), np.asarray(route.s)
    assert by_eye.any() and not (by_eye & ~turn).any()  # only in turns
    first_row_after = np.flatnonzero(~turn & (np.arange(len(s)) > np.flatnonzero(turn)[0]))[0]
    last_eye = np.flatnonzero(by_eye)[-1]
    assert s[first_row_after] - s[last_eye] == pytest.approx(2.0, abs=0.1)  # lined up 2 m before the row
    op0 = RemoteOperator(load_scenario("default", ["field.row_length=8", "field.n_plots=1", "route.n_paths=2", "operator.row_sight_distance=0"]))
    op0.reset(EpisodeContext(sc, fld, route, fld.geo, 0.05, 0))
    assert np.array_equal(np.array(op0._by_eye), turn)  # 0: the turn's error right up to the row
