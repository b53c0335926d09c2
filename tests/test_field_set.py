"""Calibration as inference (issue 25): the priors table, space-filling and explicit designs on the
sweep engine, the field set and the paper's fixed look-ahead."""

from __future__ import annotations

import sys
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from optnav.config import ConfigError
from optnav.field_set import as_overrides, candidate_values, feasible, load_field_set
from optnav.navigators.gps import GPSNavigator
from optnav.planners.pure_pursuit import PurePursuit
from optnav.scenario import load_scenario
from optnav.sweep.design import SweepConfig, across_field_set
from repo_paths import ROOT

sys.path.insert(0, str(ROOT / "studies"))
import calibrate_field  # noqa: E402


def test_every_prior_has_a_range_or_choices_a_source_and_is_a_valid_scenario_key():
    priors, fixed = calibrate_field.load_priors()
    assert len(priors) >= 12 and fixed["vehicle.steer_actuator"] == "linear"
    for key, p in priors.items():
        assert p.source, key
        for v in p.ends():  # both ends (every choice) load on every paper-* scenario
            over = as_overrides({**fixed, **p.overrides(key, v)})
            for name in ("paper-gps", "paper-vision", "paper-hybrid"):
                load_scenario(name, over)
    # the cited ranges
    assert priors["pure_pursuit.lookahead"].bounds() == [0.8, 2.0]
    assert priors["vehicle.antenna_x"].bounds() == [0.0, 0.6]
    assert priors["sensors.gps.latency"].bounds() == [0.05, 0.4]
    assert priors["sensors.imu1.declination_deg"].values == [0.0, -5.4]


def test_the_latin_hypercube_fills_every_prior_once_per_stratum():
    priors, _ = calibrate_field.load_priors()
    u, points = calibrate_field.design(priors, 16, seed=0)
    assert u.shape == (16, len(priors))
    for j in range(u.shape[1]):  # one point in each of the 16 strata of every column
        assert sorted((u[:, j] * 16).astype(int)) == list(range(16))
    for pt in points:
        assert pt["sensors.imu1.declination_deg"] == pt["sensors.imu2.declination_deg"]  # `also` keys follow
        assert 0.8 <= pt["pure_pursuit.lookahead"] <= 2.0
    again = calibrate_field.design(priors, 16, seed=0)[1]
    assert again == points


def test_qmc_samplers_and_explicit_points_on_the_sweep_engine():
    base = {"name": "t", "base": "default", "seeds": [0]}
    lhs = SweepConfig.model_validate({**base, "random": {"n": 8, "seed": 1, "sampler": "lhs", "params": {"vehicle.wheelbase": {"low": 0.6, "high": 0.8}}}})
    w = np.array([p["vehicle.wheelbase"] for p in lhs.points()])
    assert sorted(((w - 0.6) / 0.2 * 8).astype(int)) == list(range(8))  # stratified, unlike independent draws
    sob = SweepConfig.model_validate({**base, "random": {"n": 8, "sampler": "sobol", "params": {"vehicle.wheelbase": {"low": 0.6, "high": 0.8}}}})
    assert len({p["vehicle.wheelbase"] for p in sob.points()}) == 8
    with pytest.raises(Exception, match="sampler"):
        SweepConfig.model_validate({**base, "random": {"n": 8, "sampler": "grid", "params": {"vehicle.wheelbase": {"low": 0.6, "high": 0.8}}}})
    pts = SweepConfig.model_validate({**base, "point": [{"vehicle": {"wheelbase": 0.7}}, {"vehicle.wheelbase": 0.72}]})
    assert pts.points() == [{"vehicle.wheelbase": 0.7}, {"vehicle.wheelbase": 0.72}]
    assert len(pts.runs()) == 2
    with pytest.raises(Exception, match="same keys"):
        SweepConfig.model_validate({**base, "point": [{"vehicle.wheelbase": 0.7}, {"vehicle.mass": 80.0}]})


FAKE = {"set": {"vehicle.steer_actuator": "linear"}, "medoid": 3,
        "candidates": [{"candidate": 3, "values": {"pure_pursuit.lookahead": 1.1, "vehicle.antenna_x": 0.2}},
                       {"candidate": 7, "values": {"pure_pursuit.lookahead": 1.7, "vehicle.antenna_x": 0.5}}]}


def test_a_sweep_across_the_field_set_runs_every_variant_once_per_candidate_its_own_choices_first():
    cfg = SweepConfig.model_validate({"name": "t", "base": "default", "seeds": [0], "set": {"vehicle.antenna_x": 0.0},
                                      "grid": {"pure_pursuit.speed_gain": [0.1, 0.2]}})
    across = across_field_set(cfg, FAKE)
    assert sorted(across.variants) == ["candidate_3", "candidate_7"]
    specs = across.runs()
    assert len(specs) == 4  # 2 points × 2 candidates
    sc = {s.variant: s.scenario for s in specs}
    assert sc["candidate_7"]["pure_pursuit"]["lookahead"] == 1.7 and sc["candidate_7"]["vehicle"]["steer_actuator"] == "linear"
    assert sc["candidate_7"]["vehicle"]["antenna_x"] == 0.0  # the sweep's [set] wins over the candidate


def test_field_set_files_are_checked():
    with pytest.raises(ConfigError, match="no such file"):
        load_field_set("/nonexistent/field_set.json")
    with pytest.raises(ConfigError, match="no feasible candidate"):
        feasible({"candidates": [], "n_run": 10})
    assert candidate_values(FAKE, FAKE["candidates"][1]) == {"vehicle.steer_actuator": "linear", "pure_pursuit.lookahead": 1.7, "vehicle.antenna_x": 0.5}


def test_the_calibrations_candidates_use_the_papers_fixed_look_ahead():
    priors, fixed = calibrate_field.load_priors()
    assert fixed["pure_pursuit.lookahead_gain"] == 0.0 and fixed["hybrid.pp_turn_lookahead"] == 0.0
    point = calibrate_field.design(priors, 2, seed=0)[1][0]
    for name in ("paper-gps", "paper-hybrid"):
        sc = load_scenario(name, as_overrides({**fixed, **point}))
        assert sc.pure_pursuit.lookahead_gain == 0.0 and sc.pure_pursuit.lookahead == pytest.approx(point["pure_pursuit.lookahead"])
        pp = PurePursuit(sc.pure_pursuit, sc.vehicle)
        assert pp.lookahead_distance(0.3) == pp.lookahead_distance(0.8) == sc.pure_pursuit.lookahead
    assert sc.hybrid.pp_turn_lookahead == 0.0  # no shorter one swapped in for the turns
    # the GPS navigator pursues the point l_d ahead on its path at every speed
    sc = load_scenario("paper-gps", as_overrides({**fixed, **point}))
    nav = GPSNavigator(sc)
    path = type("Line", (), {"length": 100.0, "point_at": lambda self, s: np.array([s, 0.0]), "heading_at": lambda self, s: 0.0})()
    pp = PurePursuit(nav.pp_cfg, nav.vehicle)
    for v in (0.2, 0.5, 1.0):
        assert pp.goal_on_path(path, 10.0, v)[0] == pytest.approx(10.0 + sc.pure_pursuit.lookahead)
    # ... where the speed-scaled law (still an option) moves it with the speed
    scaled = load_scenario("paper-gps", ["pure_pursuit.lookahead=0.4", "pure_pursuit.lookahead_gain=0.6"])
    pp = PurePursuit(scaled.pure_pursuit, scaled.vehicle)
    assert pp.goal_on_path(path, 10.0, 1.0)[0] - pp.goal_on_path(path, 10.0, 0.2)[0] == pytest.approx(0.48)


def test_the_hybrid_keeps_its_fixed_look_ahead_in_turns_when_told():
    from optnav.navigators.hybrid import HybridNavigator

    for swap, want in ((0.5, 0.5), (0.0, 1.3)):
        sc = load_scenario("paper-hybrid", ["pure_pursuit.lookahead_gain=0", "pure_pursuit.lookahead=1.3", f"hybrid.pp_turn_lookahead={swap}"])
        nav = HybridNavigator.__new__(HybridNavigator)
        nav.cfg, nav.pp = sc.hybrid, PurePursuit(sc.pure_pursuit, sc.vehicle)
        arc = type("Arc", (), {"length": 50.0, "point_at": lambda self, s: np.array([s, 0.0]), "curvature_at": lambda self, s: np.ones_like(s)})()
        nav.gps = type("G", (), {"path": arc})()
        seen = {}
        nav.pp.command = lambda pose, goal, dt=None: (seen.__setitem__("goal", goal), SimpleNamespace(speed=0.3, steer=0.0))[1]  # noqa: B023
        nav._pursuit(np.zeros(3), 10.0, 0.5)
        assert seen["goal"][0] == pytest.approx(10.0 + want)  # in a turn: the swapped or the fixed distance


def test_the_paper_scenarios_carry_the_field_sets_medoid_when_it_has_one():
    data = load_field_set()
    if data["medoid"] is None:  # no feasible candidate yet: paper-field keeps issue 11's values
        assert not data["candidates"] and data["n_run"] >= 1 and data["least_implausible"]["I_max"] > calibrate_field.CUT
        assert load_scenario("paper-gps").pure_pursuit.lookahead_gain == 0.6
        return
    med = next(c for c in data["candidates"] if c["candidate"] == data["medoid"])
    values = candidate_values(data, med)
    for name in ("paper-gps", "paper-vision", "paper-hybrid"):
        sc = load_scenario(name).to_json_dict()
        for key, v in values.items():
            node = sc
            for part in key.split("."):
                node = node[part]
            assert node == pytest.approx(v) if isinstance(v, float) else node == v, (name, key)


def test_optnav_run_across_a_field_set_runs_each_candidate_and_refuses_an_empty_set(tmp_path):
    import json
    import subprocess

    fs = tmp_path / "fs.json"
    fs.write_text(json.dumps(FAKE))
    small = ["--set", "field.row_length=6", "--set", "field.n_plots=1", "--set", "route.n_paths=1"]
    optnav = [sys.executable, "-m", "optnav.cli"]
    out = subprocess.run([*optnav, "run", "default", "--field-set", str(fs), *small, "--out", str(tmp_path / "r")], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    runs = json.loads((tmp_path / "r" / "field_set_runs.json").read_text())["runs"]
    assert [r["candidate"] for r in runs] == [3, 7]
    got = {k: json.loads((tmp_path / "r" / f"candidate_{k}" / "scenario.json").read_text())["pure_pursuit"]["lookahead"] for k in (3, 7)}
    assert got == {3: 1.1, 7: 1.7}
    empty = tmp_path / "empty.json"
    empty.write_text(json.dumps({"candidates": [], "n_run": 4}))
    bad = subprocess.run([*optnav, "run", "default", "--field-set", str(empty), *small, "--out", str(tmp_path / "e")], capture_output=True, text=True)
    assert bad.returncode == 2 and "no feasible candidate" in bad.stderr and len(bad.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "e").exists()


def _table(rows: list[tuple[str, dict, dict]]):
    """A sweep results table of (variant, point, metrics) rows as run_sweep writes it (seed 0)."""
    import pandas as pd

    from optnav.sweep.design import run_id_for

    return pd.DataFrame([{"run_id": run_id_for(v, pt, 0), "status": "ok", **{f"metric.{k}": x for k, x in m.items()}}
                         for v, pt, m in rows])


def test_history_matching_allows_either_reading_needs_the_shape_and_counts_a_blocked_vision_run_as_incomplete():
    gps = dict(paper_measure_rows_mean_cm=6.5, paper_measure_turns_mean_cm=10.5, paper_measure_mean_cm=8.5,
               paper_measure_weighted_mean_cm=7.0, trials_completed=4, trials_covered=4, n_trials=4, plants_run_over=12.0)
    vision = dict(paper_measure_mean_cm=4.6, row_fraction_driven_min=0.979, n_runs=4, plants_run_over=0.0)
    pts = [{"k": i} for i in range(5)]
    rows = [("gps", pts[i], gps) for i in range(5)]
    rows[1] = ("gps", pts[1], {**gps, "paper_measure_turns_mean_cm": 7.0, "paper_measure_mean_cm": 6.75})  # rows > turns / 1.3
    rows[2] = ("gps", pts[2], {**gps, "paper_measure_mean_cm": 11.0, "paper_measure_weighted_mean_cm": 8.0})  # only weighted fits
    rows[3] = ("gps", pts[3], {**gps, "trials_completed": 3, "trials_covered": 3})  # one trial stopped before the end
    rows[0] = ("gps", pts[0], {**gps, "trials_covered": 2})  # all completed the route, 2 not covered (98 % within 0.4 m): still feasible
    rows += [("vision", pts[i], vision) for i in (0, 2, 3)]
    rows.append(("vision", pts[4], {**vision, "row_fraction_driven_min": 0.11}))  # one run blocked mid-row
    df = calibrate_field.candidate_table(_table(rows), pts)
    assert df.feasible.tolist() == [True, False, True, False, False]
    assert df.gps_readings.tolist()[:3] == ["mean", "-", "weighted"]  # 7.0 is 15.7 % below 8.3: out under that reading
    assert not df.shape_ok[1] and not df.gps_completed_ok[3] and not df.vision_completed_ok[4] and df.gps_ok[4]
    assert df.gps_completed_ok[0] and df.gps_covered[0] == 2  # the accuracy threshold is printed, not a rule
    # the screening wave keeps what a looser cut allows, never an incomplete candidate
    assert calibrate_field.screened(df, cut=6.0, ratio=1.0) == [0, 1, 2, 4]
    assert calibrate_field.screened(df, cut=3.0, ratio=1.3) == [0, 2, 4]


def test_a_ranking_across_the_field_set_names_the_candidates_where_it_breaks():
    import pandas as pd

    import field_set_rankings as fr

    values = pd.DataFrame({"a": [1.0, 1.0, 3.0], "b": [2.0, 2.5, 1.0], "c": [3.0, 4.0, 2.0]}, index=[4, 7, 9])
    per, pooled = fr.ranking_table(values)
    assert pooled == ["a", "b", "c"]  # means 1.67 < 1.83 < 3
    assert per["same as pooled"].tolist() == [True, True, False] and per["pooled winner wins"].tolist() == [True, True, False]
    assert per["Kendall tau"].tolist()[:2] == [1.0, 1.0] and per["Kendall tau"].iloc[2] == pytest.approx(-1 / 3)
    assert fr.candidate_of("nmpc@candidate_12") == 12 and fr.candidate_of("candidate_3") == 3


def test_refocusing_redraws_only_the_camera_and_keeps_the_parents_gps_runs():
    priors, _ = calibrate_field.load_priors()
    u, points = calibrate_field.design(priors, 4, seed=0)
    u2, pts, gps_pts, parent = calibrate_field.refocus(priors, u, points, [1, 3], 5, seed=0)
    assert len(pts) == len(gps_pts) == len(parent) == u2.shape[0] == 4 + 2 * 5
    assert parent == [-1] * 4 + [1] * 5 + [3] * 5 and pts[:4] == points and gps_pts[:4] == points
    s = [p["perception.error_model_scale"] for p in pts[4:9]]
    lo, hi = priors["perception.error_model_scale"].bounds()
    assert sorted(int((x - lo) / (hi - lo) * 5) for x in s) == list(range(5))  # one per stratum of the prior
    for child, gp, k in zip(pts[4:], gps_pts[4:], parent[4:]):
        assert gp == points[k]  # its GPS runs are the parent's
        assert {key for key in child if child[key] != points[k][key]} <= {"perception.error_model_scale"}


def test_candidates_differing_only_in_unread_keys_are_grouped_and_expanded_back():
    from optnav.field_set import distinct_fields, subset
    import field_set_rankings as fr

    data = {"set": {"vehicle.steer_actuator": "linear"}, "candidates": [
        {"candidate": 3, "values": {"sensors.gps.latency": 0.1, "perception.error_model_scale": 0.02}},
        {"candidate": 5, "values": {"sensors.gps.latency": 0.2, "perception.error_model_scale": 0.02}},
        {"candidate": 7, "values": {"sensors.gps.latency": 0.1, "perception.error_model_scale": 0.09}},
    ]}
    groups = distinct_fields(data, ("perception.",))
    assert groups == {3: [3, 7], 5: [5]}
    # a key outside the ignored prefixes separates candidates
    assert distinct_fields(data, ("camera.",)) == {3: [3], 5: [5], 7: [7]}
    assert [c["candidate"] for c in subset(data, [7, 3])["candidates"]] == [3, 7]
    rep = pd.DataFrame({"a": [1.0, 2.0], "b": [4.0, 3.0]}, index=[3, 5])
    full = fr.expand(rep, groups)
    assert list(full.index) == [3, 5, 7]
    assert full.loc[7].tolist() == [1.0, 4.0] and full.loc[5].tolist() == [2.0, 3.0]
