"""One meaning of "completed" (optnav.experiments.completion): the route driven to its end, however
accurately; "covered" (≥ 98 % of the route within 0.4 m) is the accuracy threshold beside it; files
written before read in that meaning."""

import dataclasses
import math

import numpy as np
import pandas as pd

from optnav.experiments.completion import completion_text, migrate_metrics, route_completed
from optnav.experiments.episode import run_episode
from optnav.experiments.termination import PATH_END, ROUTE_END
from optnav.messages import Controller


class _Around(Controller):
    """The reference driver with a change: a fixed steering angle for a few seconds (it strays,
    then comes back), or a stop ``stop_before`` m from the route's end (before the end gate)."""

    def __init__(self, scenario, bias=(0.0, 0.0, 0.0), stop_before=None):
        from optnav.experiments.boundary import build_controller

        self.inner = build_controller("reference", scenario)
        self.bias, self.stop_before = bias, stop_before
        self.needs_camera = False

    def reset(self, ctx):
        self.end = np.asarray(ctx.route.xy[-1], float)
        self.inner.reset(ctx)

    def step(self, obs):
        a = self.inner.step(obs)
        t0, t1, b = self.bias
        if t0 <= obs.t < t1:
            a = dataclasses.replace(a, steer=b)
        near = math.hypot(obs.truth.x - self.end[0], obs.truth.y - self.end[1])
        if self.stop_before is not None and near < self.stop_before:
            return dataclasses.replace(a, motor=0.0, speed=None, done=True, stop_reason="stopped safely: test")
        return a


def test_a_run_driven_to_the_end_that_strayed_is_completed_not_covered(short_scenario):
    r = run_episode(short_scenario, controller=_Around(short_scenario, bias=(3.0, 6.0, 0.2)))
    m = r.metrics
    assert r.stop_reason == ROUTE_END and m["route_end_reached"]
    assert 0.85 < m["route_coverage"] < 0.95  # it strayed over 0.4 m for ~7 % of the route (coverage ≈ 93 %)
    assert m["route_completed"] is True and m["route_covered"] is False


def test_a_run_stopped_before_the_end_is_not_completed_however_accurate(short_scenario):
    r = run_episode(short_scenario, controller=_Around(short_scenario, stop_before=0.35))
    m = r.metrics
    assert r.stop_reason == "stopped safely: test"
    assert m["route_end_reached"] and m["route_coverage"] >= 0.98 and m["route_covered"] is True  # accurate, end within reach
    assert m["route_completed"] is False  # ... but it did not drive the route to its end


def test_the_rule_asks_for_an_end_stop_reason_and_the_end_within_reach():
    assert route_completed(ROUTE_END, True, False) is True
    assert route_completed(ROUTE_END, False, True) is False  # the gate, but the driven path 0.5 m+ off the end point
    assert route_completed(PATH_END, True, True) is True  # the navigator's own path ended, at the route's end
    assert route_completed(PATH_END, True, False) is False  # ... its path ended, the route's progress is not near the end
    assert route_completed("stuck: less than 0.25 m of progress", True, True) is False  # a loop brought it near the end
    assert route_completed("max_time", True, True) is False


def test_trials_count_completed_and_covered_and_say_both():
    from optnav.experiments.trials import Trials

    wide = {"route_completed": True, "route_covered": False, "lateral_error_mean_cm": 30.0}  # drove to the end, strayed
    done = {"route_completed": True, "route_covered": True, "lateral_error_mean_cm": 2.0}
    stopped = {"route_completed": False, "route_covered": False, "lateral_error_mean_cm": 1.0}
    s = Trials(metrics=[wide, done, done, stopped]).summary()
    assert (s["n_trials"], s["trials_completed"], s["trials_covered"]) == (4, 3, 2)
    assert s["route_completed"] is False and s["route_covered"] is False  # the run: every trial
    assert "trials_ran_to_end" not in s
    assert completion_text(s) == "3 of 4 trials completed the route; 2 of 4 also covered ≥ 98 % of it within 0.4 m"


def test_a_stored_row_of_before_reads_in_the_one_meaning():
    """Sweep rows and metrics.json written before: ``trials_ran_to_end`` was completion,
    ``trials_completed`` / ``route_completed`` the accuracy threshold."""
    old = {"n_trials": 4, "trials_ran_to_end": 4, "trials_completed": 3, "route_completed": False}
    m = migrate_metrics(old)
    assert (m["trials_completed"], m["trials_covered"], m["route_completed"], m["route_covered"]) == (4, 3, True, False)
    assert "trials_ran_to_end" not in m
    assert completion_text(old) == "4 of 4 trials completed the route; 3 of 4 also covered ≥ 98 % of it within 0.4 m"
    older = migrate_metrics({"n_trials": 4, "trials_completed": 3, "route_completed": False})  # before trials_ran_to_end
    assert older["trials_covered"] == 3 and older["trials_completed"] is None  # completion was not stored: unknown
    trial = migrate_metrics({"route_completed": False, "route_end_reached": True, "stop_reason": ROUTE_END, "trials": [1]})
    assert trial["route_completed"] is True and trial["route_covered"] is False and trial["trials"] == [1]
    stuck = migrate_metrics({"route_completed": True, "route_end_reached": True, "stop_reason": "stuck: …"})
    assert stuck["route_completed"] is False and stuck["route_covered"] is True
    new = {"n_trials": 4, "trials_completed": 4, "trials_covered": 3, "route_completed": True, "route_covered": False}
    assert migrate_metrics(new) == new  # written since: as it is


def test_the_sweep_reader_migrates_old_parts_and_leaves_new_ones(tmp_path):
    from optnav.sweep.table import RUNS_DIR, consolidate, load_results, write_part

    runs = tmp_path / RUNS_DIR
    runs.mkdir()
    base = {"status": "ok", "finished_at": 1.0, "index": 0, "variant": "", "seed": 0, "metric.n_trials": 2}
    write_part(runs, {**base, "run_id": "old", "metric.trials_ran_to_end": 2, "metric.trials_completed": 1, "metric.route_completed": False})
    write_part(runs, {**base, "run_id": "new", "index": 1, "metric.trials_completed": 1, "metric.trials_covered": 0,
                      "metric.route_completed": False, "metric.route_covered": False})
    for table in (consolidate(tmp_path), load_results(tmp_path)):
        t = table.set_index("run_id")
        assert "metric.trials_ran_to_end" not in t
        assert t.loc["old", ["metric.trials_completed", "metric.trials_covered"]].tolist() == [2, 1]
        assert t.loc["old", "metric.route_completed"] == True and t.loc["old", "metric.route_covered"] == False  # noqa: E712
        assert t.loc["new", ["metric.trials_completed", "metric.trials_covered"]].tolist() == [1, 0]
    old_table = pd.read_parquet(runs / "old.parquet")  # the part itself is not rewritten
    assert old_table["metric.trials_ran_to_end"].iloc[0] == 2
