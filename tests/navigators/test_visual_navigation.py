"""Visual navigator (perception → DWA → PID): frame bookkeeping and a closed-loop row run."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from optnav.config import deep_merge
from optnav.navigators.common import PathMemory, SeenPath, carry, from_frame, to_frame
from optnav.scenario import builtin_dict, scenario_from_dict

pose_st = st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-math.pi, math.pi))


@settings(max_examples=50, deadline=None)
@given(pose_st, pose_st, st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5)), min_size=1, max_size=10))
def test_carried_points_stay_put_in_the_world(a, b, pts):
    pa, pb, p = np.array(a), np.array(b), np.array(pts)
    world = from_frame(pa, p)
    np.testing.assert_allclose(to_frame(pa, world), p, atol=1e-9)
    np.testing.assert_allclose(from_frame(pb, carry(p, pa, pb)), world, atol=1e-9)


class _Res:
    def __init__(self, ok, goal=(2.0, 0.0), n=4):
        self.ok = ok
        self.reason = "" if ok else "no path: test"
        self.goal_xy = np.array(goal)
        self.centerline = np.array([[0.0, 0.0], [2.0, 0.0]])
        self.obstacles = np.vstack([np.array([[1.0, 0.5]] * n), np.full((4, 2), 1e3)])
        self.n_obstacles = n


def test_path_memory_keeps_recent_frames_and_carries_them():
    mem = PathMemory(memory=0.35)
    mem.add(SeenPath(0.0, np.array([0.0, 0.0, 0.0]), _Res(True)))
    mem.add(SeenPath(0.1, np.array([0.1, 0.0, 0.0]), _Res(True)))
    mem.add(SeenPath(0.2, np.array([0.2, 0.0, 0.0]), _Res(False)))  # no path: not stored, reason kept
    assert mem.last.t == pytest.approx(0.1) and mem.last_reason == "no path: test"
    now = np.array([0.5, 0.0, 0.0])
    np.testing.assert_allclose(mem.goal(now), [2.0 + 0.1 - 0.5, 0.0])
    obs = mem.obstacles(0.5, now, limit=64)
    assert obs.shape == (8, 2)  # both stored frames, 4 points each, padding dropped
    np.testing.assert_allclose(np.sort(obs[:, 0])[[0, -1]], [0.5, 0.6])
    mem.add(SeenPath(0.6, np.array([0.6, 0.0, 0.0]), _Res(True)))
    assert mem.obstacles(0.6, now, limit=64).shape == (4, 2)  # frames older than 0.35 s dropped
    assert mem.obstacles(0.6, now, limit=3).shape == (0, 2)  # never exceeds the pad


def _vision_scenario(**over):
    data = deep_merge(builtin_dict("paper-vision"), {
        "name": "test-vision", "field": {"row_length": 6.0}, "perception": {"mode": "oracle"},
        "experiment": {"kind": "single", "trials": 1},
        "sensors": {"gps": {"float_probability": 0.0}},
    })
    return scenario_from_dict(deep_merge(data, over))


def test_visual_navigation_follows_the_row_and_stops_at_its_end():
    from optnav.experiments.episode import run_episode
    from optnav.experiments.vision_runs import run_summary

    res = run_episode(_vision_scenario())
    s = run_summary(res)
    assert res.metrics["crop_contacts"] == 0
    assert s["row_lateral_error_mean_cm"] < 5.0, s
    assert s["row_fraction_driven"] > 0.75, s  # perception loses the path ~1 m before the row ends
    assert res.stop_reason.startswith("stopped: no path"), res.stop_reason
    assert any(e.startswith("braking: no path") for _, e in res.events)
    # steering respects the servo's limits
    d = res.log["steer_cmd"].to_numpy()
    assert np.all(np.abs(d) <= res.scenario.vehicle.max_steer + 1e-9)


@pytest.mark.slow
def test_paper_vision_experiment_writes_figure_and_metrics(tmp_path):
    from optnav.experiments.vision_runs import run

    sc = _vision_scenario(experiment={"kind": "vision_runs", "trials": 2}, field={"row_length": 8.0})
    m = run(sc, tmp_path)
    assert (tmp_path / "figure12.png").is_file() and (tmp_path / "metrics.json").is_file()
    assert m["n_runs"] == 2 and m["crop_contacts"] == 0
    assert m["lateral_error_rows_mean_cm"] < 5.0
