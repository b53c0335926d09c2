"""studies/error_budget.py: the Shapley split, one outcome per game, incomplete runs left out (no simulation)."""

import importlib.util
import itertools

import numpy as np
import pandas as pd
import pytest

from optnav.scenario import load_scenario
from repo_paths import ROOT

spec = importlib.util.spec_from_file_location("error_budget", ROOT / "studies" / "error_budget.py")
eb = importlib.util.module_from_spec(spec)
spec.loader.exec_module(eb)

GROUPS = ["a", "b", "c"]


def game(s):
    """v = 1·a + 2·b + 4·c + 3·(a and b): additive parts go to their group, the a·b synergy half to each."""
    return 1.0 * ("a" in s) + 2.0 * ("b" in s) + 4.0 * ("c" in s) + 3.0 * ("a" in s and "b" in s)


def test_exact_shapley_splits_the_game():
    value = {frozenset(c): game(c) for r in range(4) for c in itertools.combinations(GROUPS, r)}
    phi = eb.shapley(value, GROUPS)
    assert phi == pytest.approx({"a": 2.5, "b": 3.5, "c": 4.0})
    assert sum(phi.values()) == pytest.approx(game(GROUPS) - game([]))  # efficiency


def test_permutation_shapley_runs_only_prefixes_and_converges():
    cs, orders = eb.coalitions(GROUPS, 400, 0)
    assert len(orders) == 400 and all(sorted(o) == GROUPS for o in orders)
    value = {c: game(c) for c in cs}
    phi = eb.shapley(value, GROUPS, orders)
    assert sum(phi.values()) == pytest.approx(game(GROUPS))  # exact along every ordering
    assert phi == pytest.approx({"a": 2.5, "b": 3.5, "c": 4.0}, abs=0.25)
    few, _ = eb.coalitions(["a", "b", "c", "d", "e"], 2, 0)
    assert len(few) <= 2 * 4 + 2  # far fewer than 32: the prefixes of two orderings


def test_cells_switch_groups_between_ideal_and_calibrated():
    cfg = eb.load_budget(ROOT / "studies" / "error_budget.toml")
    exp = cfg.experiments["paper-gps"]
    assert cfg.seeds >= 4 and not exp.set and not cfg.experiments["paper-vision"].set  # >= 4 seeds on the full field
    sweep, cs, orders, groups = eb.budget_sweep(cfg, "paper-gps", exp)
    assert len(cs) == 2 ** len(groups) == len(sweep.variants) and not orders  # every coalition is run
    by_id = {s.variant: s.scenario for s in sweep.runs()}
    cal = load_scenario("paper-gps")
    ideal = by_id["ideal"]
    # the ideal recording: the operator without judgement errors (he still drives the rover he has), RTK fixed
    assert ideal["navigation"]["recorder"] == "operator" and ideal["vehicle"]["antenna_z"] == 0.0
    assert ideal["operator"]["lateral_sigma"] == ideal["operator"]["heading_sigma_deg"] == ideal["operator"]["turn_lateral_sigma"] == 0.0
    assert ideal["navigation"]["record_rtk_fixed"] is True
    assert ideal["sensors"]["imu1"]["declination_deg"] == 0.0
    full = by_id[eb.variant_name(frozenset(groups))]
    assert full["navigation"]["recorder"] == cal.navigation.recorder
    assert full["operator"]["lateral_sigma"] == cal.operator.lateral_sigma > 0
    assert full["vehicle"]["antenna_z"] == cal.vehicle.antenna_z > 0
    assert full["sensors"]["imu1"]["declination_deg"] == cal.sensors.imu1.declination_deg
    assert full["physics"]["steer_backlash_deg"] == cal.physics.steer_backlash_deg > 0 and full["terrain"]["loose_soil_fraction"] == cal.terrain.loose_soil_fraction > 0
    only_gnss = by_id["gnss"]  # one group on: the others stay ideal
    assert only_gnss["vehicle"]["antenna_z"] == cal.vehicle.antenna_z and only_gnss["physics"]["steer_backlash_deg"] == 0.0
    assert {s.seed for s in sweep.runs() if s.variant == "ideal"} == {s.seed for s in sweep.runs() if s.variant == "gnss"}  # CRN
    assert [(g.measure, g.place) for g in eb.games("paper-gps", exp)] == [("paper", "rows"), ("paper", "turns"), ("truth", "rows"), ("truth", "turns")]


def _table(groups, seeds, metrics, completed=None, accurate=None):
    """A fake sweep table: every coalition × seed, metric columns from ``metrics[name](coalition, seed)``;
    ``completed(c, k)`` the run completed the route (driven to its end), ``accurate(c, k)`` it was also covered (``route_covered``)."""
    rows = []
    for r in range(len(groups) + 1):
        for c in itertools.combinations(groups, r):
            for k in seeds:
                row = {"status": "ok", "variant": eb.variant_name(frozenset(c)), "seed": k, "error": None,
                       "metric.trials_completed": 1 if completed is None else completed(frozenset(c), k),
                       "metric.trials_covered": 1 if accurate is None else accurate(frozenset(c), k)}
                row.update({f"metric.{m}": f(frozenset(c), k) for m, f in metrics.items()})
                rows.append(row)
    return pd.DataFrame(rows)


def test_no_budget_game_mixes_measures():
    """Paper measure = 100 + 10·a + 20·b, truth = 1·a + 2·b (+ seed noise): every game reads its own
    metric in every coalition, so each φ is its measure's own effect and no 100 cm 'measure' share
    appears anywhere (it would if the measure switch were a player again)."""
    exp = eb.Experiment(base="paper-gps", groups=["a", "b"], measures={"paper": {"rows": "p"}, "truth": {"rows": "t"}})
    noise = lambda k: 0.1 * k  # noqa: E731  the same in every cell of a seed (common random numbers)
    table = _table(["a", "b"], range(4), {"p": lambda c, k: 100 + 10 * ("a" in c) + 20 * ("b" in c) + noise(k),
                                          "t": lambda c, k: 1 * ("a" in c) + 2 * ("b" in c) + noise(k)})
    cs, orders = eb.coalitions(exp.groups, 0, 0)
    tables = eb.budget_tables(table, "x", exp, cs, orders)
    assert {(g.measure, g.metric) for g in tables} == {("paper", "p"), ("truth", "t")}
    by = {g.measure: df.set_index("row") for g, df in tables.items()}
    assert by["paper"].loc[["a", "b"], "Shapley [cm]"].tolist() == pytest.approx([10.0, 20.0])
    assert by["truth"].loc[["a", "b"], "Shapley [cm]"].tolist() == pytest.approx([1.0, 2.0])
    assert by["paper"].loc["ideal field", "value [cm]"] == pytest.approx(100.15)  # paper's metric at the ideal field, not the truth's
    assert by["truth"].loc["calibrated field", "value [cm]"] == pytest.approx(3.15)
    for g in tables:  # every coalition's value comes from the game's own column
        v = eb.seed_values(table.assign(**{f"metric.{m}": np.nan for m in ("p", "t") if m != g.metric}), exp, g, cs)
        assert v.notna().all().all()
    with pytest.raises(ValueError, match="cannot be a player"):
        eb.Experiment(base="paper-gps", groups=["measure", "a"], measures={"paper": {"rows": "p"}})


def test_incomplete_runs_are_reported_not_averaged_in():
    """Seed 2 of coalition {a} did not complete (and reports a wild 1000 cm): it is listed and left
    out of the {a} cell's mean, so φ stays the clean game's 3 / 5 cm (averaged in, φ_a would be ~125)."""
    exp = eb.Experiment(base="paper-gps", groups=["a", "b"], measures={"truth": {"turns": "t"}})
    bad = lambda c, k: c == frozenset({"a"}) and k == 2  # noqa: E731
    table = _table(["a", "b"], range(4), {"t": lambda c, k: 1000.0 if bad(c, k) else 3 * ("a" in c) + 5 * ("b" in c)},
                   completed=lambda c, k: 0 if bad(c, k) else 1)
    cs, orders = eb.coalitions(exp.groups, 0, 0)
    (df,) = eb.budget_tables(table, "x", exp, cs, orders).values()
    df = df.set_index("row")
    assert df.loc[["a", "b"], "Shapley [cm]"].tolist() == pytest.approx([3.0, 5.0])
    assert df.loc[["a", "b"], "95% lo"].tolist() == pytest.approx([3.0, 5.0])  # no spread left once it is out
    inc = eb.incomplete_runs(table, exp)
    assert inc[["variant", "seed"]].values.tolist() == [["a", 2]]
    values = eb.seed_values(table, exp, eb.games("x", exp)[0], cs)
    assert np.isnan(values.loc[2, "a"]) and values["a"].notna().sum() == 3
    failed = table.copy()  # a run that raised counts as incomplete too
    failed.loc[(failed["variant"] == "b") & (failed["seed"] == 0), "status"] = "failed"
    assert len(eb.incomplete_runs(failed, exp)) == 2


def test_a_run_that_completed_the_route_counts_however_inaccurate():
    """Completion is driving the route to its end, not the 98 %-within-0.4 m accuracy threshold: a run
    of {a} that ran to the end but missed that threshold (its larger error is the point) is averaged
    in and counted in the report; one that stopped is left out. Dropping the inaccurate run (the old
    rule) would pull φ_a down from 3.5 to 3 cm: selection on the outcome."""
    exp = eb.Experiment(base="paper-gps", groups=["a", "b"], measures={"truth": {"turns": "t"}})
    wide = lambda c, k: c == frozenset({"a"}) and k == 1  # noqa: E731  ran to the end, 2 cm wider
    stopped = lambda c, k: c == frozenset({"b"}) and k == 3  # noqa: E731
    table = _table(["a", "b"], range(4), {"t": lambda c, k: 3 * ("a" in c) + 5 * ("b" in c) + 2 * wide(c, k) + 900 * stopped(c, k)},
                   completed=lambda c, k: 0 if stopped(c, k) else 1, accurate=lambda c, k: 0 if wide(c, k) or stopped(c, k) else 1)
    cs, orders = eb.coalitions(exp.groups, 0, 0)
    (df,) = eb.budget_tables(table, "x", exp, cs, orders).values()
    df = df.set_index("row")
    assert df.loc["a", "Shapley [cm]"] == pytest.approx(3.0 + 0.5 * 2 / 4)  # the wide run's +2 cm in 1 of 4 seeds, half to a
    assert df.loc["b", "Shapley [cm]"] == pytest.approx(5.0 - 0.5 * 2 / 4)
    assert eb.incomplete_runs(table, exp)[["variant", "seed"]].values.tolist() == [["b", 3]]
    assert eb.inaccurate_runs(table, exp) == 1
    block = eb.report_block("x", exp, {eb.games("x", exp)[0]: df.reset_index()}, eb.incomplete_runs(table, exp), len(table),
                            inaccurate=eb.inaccurate_runs(table, exp))
    assert "1 of the counted runs completed the route with < 98 % of it within 0.4 m" in block
    old_rule = exp.model_copy(update={"completed": eb.Completed(metric="trials_covered")})
    (old_df,) = eb.budget_tables(table, "x", old_rule, cs, orders).values()
    assert old_df.set_index("row").loc["a", "Shapley [cm]"] < df.loc["a", "Shapley [cm]"]


def test_phi_interval_is_students_t_over_seeds():
    from scipy import stats

    exp = eb.Experiment(base="paper-gps", groups=["a"], measures={"truth": {"rows": "t"}})
    effect = {0: 1.0, 1: 2.0, 2: 4.0, 3: 5.0}
    table = _table(["a"], range(4), {"t": lambda c, k: effect[k] * ("a" in c)})
    cs, orders = eb.coalitions(exp.groups, 0, 0)
    (df,) = eb.budget_tables(table, "x", exp, cs, orders).values()
    row = df.set_index("row").loc["a"]
    lo, hi = stats.t.interval(0.95, 3, loc=3.0, scale=stats.sem(list(effect.values())))
    assert (row["Shapley [cm]"], row["95% lo"], row["95% hi"]) == pytest.approx((3.0, lo, hi))


def test_a_bad_budget_file_is_refused_with_its_key(tmp_path):
    from optnav.config import ConfigError

    p = tmp_path / "b.toml"
    p.write_text('[groups.a]\nkeys = ["vehicle.antenna_z"]\n[experiments.x]\nbase = "paper-gps"\n'
                 'groups = ["a", "nope"]\n[experiments.x.measures]\npaper = { rows = "p" }\n')
    with pytest.raises(ConfigError, match="unknown group 'nope'"):
        eb.load_budget(p)
    p.write_text('[groups.measure]\nkeys = []\n[experiments]\n')
    with pytest.raises(ConfigError, match="measure.*not a player"):
        eb.load_budget(p)
    p.write_text('seedz = 2\n[groups.a]\nkeys = []\n[experiments]\n')
    with pytest.raises(ConfigError, match="seedz"):
        eb.load_budget(p)
    assert eb.main(["--config", str(p), "--out", str(tmp_path / "o")]) == 2
