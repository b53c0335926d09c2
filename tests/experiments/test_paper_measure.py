"""The paper's measure: the logged GPS antenna track against the recorded path (vision: the ideal
centre line), rows / turns, overall (rows + turns) / 2 and length-weighted."""

from types import SimpleNamespace

import numpy as np
import pytest

from optnav.experiments.trials import paper_measure
from optnav.experiments.vision_runs import row_reference, run_summary
from optnav.metrics import rows_turns_means
from optnav.scenario import load_scenario
from optnav.sim2d.field import generate_field
from optnav.sim2d.route import coverage_route


def test_overall_is_the_unweighted_mean_of_rows_and_turns_as_the_paper_computes_it():
    err = np.array([0.02] * 9 + [0.12])  # 9 row samples at 2 cm, one turn sample at 12 cm
    m = rows_turns_means(err, np.array([False] * 9 + [True]), "x")
    assert m["x_rows_mean_cm"] == pytest.approx(2.0) and m["x_turns_mean_cm"] == pytest.approx(12.0)
    assert m["x_mean_cm"] == pytest.approx(7.0)  # (2 + 12) / 2, the paper's 12.1 = (9.5 + 14.6) / 2
    assert m["x_weighted_mean_cm"] == pytest.approx(3.0)  # (9·2 + 12) / 10
    only_rows = rows_turns_means(err[:9], np.zeros(9, bool), "x")
    assert only_rows["x_mean_cm"] == pytest.approx(2.0) and only_rows["x_turns_mean_cm"] is None


def _route(overrides):
    sc = load_scenario("default", ["field.row_length=8", "field.n_plots=1", *overrides])
    return sc, coverage_route(generate_field(sc.field, 0), sc.route, sc.vehicle)


def test_paper_measure_is_the_antenna_track_offset_from_the_recorded_path_rows_and_turns_apart():
    _, route = _route(["route.n_paths=2"])
    turn = np.asarray(route.is_turn, bool)
    normal = np.column_stack([-np.sin(route.yaw), np.cos(route.yaw)])
    offset = np.where(turn, 0.20, 0.05)[:, None]  # the logged fixes 5 cm off in rows, 20 cm in turns
    result = SimpleNamespace(route=route, antenna_xy=route.xy + offset * normal)
    m = paper_measure(result, route.xy)
    assert m["paper_measure_rows_mean_cm"] == pytest.approx(5.0, abs=0.3)
    assert m["paper_measure_turns_mean_cm"] == pytest.approx(20.0, abs=1.0)
    assert m["paper_measure_mean_cm"] == pytest.approx((m["paper_measure_rows_mean_cm"] + m["paper_measure_turns_mean_cm"]) / 2)
    assert m["paper_measure_rows_mean_cm"] < m["paper_measure_weighted_mean_cm"] < m["paper_measure_mean_cm"]
    assert paper_measure(SimpleNamespace(route=route, antenna_xy=np.zeros((0, 2))), route.xy)["paper_measure_mean_cm"] is None


def test_vision_paper_measure_is_the_antenna_track_against_the_ideal_centre_line():
    _, route = _route(["route.n_paths=1"])
    ref = row_reference(route)
    truth = ref + [0.0, 0.01]  # the true track 1 cm off the centre line (rows run east)
    antenna = ref + [0.0, -0.04]  # the logged GPS 4 cm off on the other side
    result = SimpleNamespace(route=route, driven_xy=truth, antenna_xy=antenna, metrics={"crop_contacts": 0, "seed": 0},
                             stop_reason="route end reached")
    s = run_summary(result)
    assert s["paper_measure_rows_mean_cm"] == pytest.approx(4.0, abs=0.05)
    assert s["row_lateral_error_mean_cm"] == pytest.approx(1.0, abs=0.05)


def test_trials_summary_counts_the_completed_trials():
    """Every trial experiment (GPS, hybrid, tracker arms) reports how many of its trials completed
    the route (driven to its end) and how many also covered it (tests/experiments/test_completion.py)."""
    from optnav.experiments.trials import Trials

    t = Trials(metrics=[{"route_completed": True, "route_covered": True, "lateral_error_mean_cm": 1.0},
                        {"route_completed": False, "route_covered": False, "lateral_error_mean_cm": 3.0},
                        {"route_completed": True, "route_covered": False, "lateral_error_mean_cm": 2.0}])
    s = t.summary()
    assert s["n_trials"] == 3 and s["trials_completed"] == 2 and s["trials_covered"] == 1
    assert isinstance(s["trials_completed"], int)
    assert s["route_completed"] is False  # the run completed only if every trial did
