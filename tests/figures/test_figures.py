"""Figures: each plot shows the numbers of the table it is given, in the paper style, as PDF + PNG."""

from __future__ import annotations

import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from optnav import figures
from repo_paths import ROOT

matplotlib = pytest.importorskip("matplotlib")


def sweep_table() -> pd.DataFrame:
    """A fake sweep: 3 look-aheads × 2 gains × 3 seeds × 2 methods, one failed run."""
    rows = []
    rng = np.random.default_rng(0)
    for method in ("pure_pursuit", "nmpc"):
        for la in (1.0, 1.5, 2.0):
            for k in (0.1, 0.2):
                for seed in range(3):
                    rows.append({
                        "run_id": f"{method}-{la}-{k}-{seed}", "variant": method, "seed": seed, "status": "ok", "error": None,
                        "pure_pursuit.lookahead": la, "pure_pursuit.speed_gain": k,
                        "metric.lateral_error_mean_cm": 10 * la + 5 * k + (2 if method == "nmpc" else 0) + rng.normal(0, 0.5),
                    })
    rows.append({**rows[0], "run_id": "bad", "status": "failed", "error": "boom", "metric.lateral_error_mean_cm": 1e6})
    return pd.DataFrame(rows)


def _check_saved(paths, width_in=figures.COLUMN_WIDTH):
    from PIL import Image

    assert [p.suffix for p in paths] == [".pdf", ".png"]
    assert paths[0].read_bytes()[:5] == b"%PDF-"
    w, h = Image.open(paths[1]).size
    # tight bounding box: within a few percent of the nominal width at 300 dpi
    assert 0.85 * width_in * figures.PNG_DPI <= w <= 1.05 * width_in * figures.PNG_DPI, w


def test_metric_vs_param_plots_seed_means_and_spread(tmp_path):
    t = sweep_table()
    fig = figures.metric_vs_param(t, "pure_pursuit.lookahead", "lateral_error_mean_cm", hue="variant")
    ax = fig.axes[0]
    ok = t[t["status"] == "ok"]
    lines = {l.get_label(): l for l in ax.get_lines()}
    nmpc = lines["variant = nmpc"]
    expect = ok[ok["variant"] == "nmpc"].groupby("pure_pursuit.lookahead")["metric.lateral_error_mean_cm"].mean()
    np.testing.assert_allclose(nmpc.get_xdata(), expect.index)
    np.testing.assert_allclose(nmpc.get_ydata(), expect.to_numpy())
    assert max(max(l.get_ydata()) for l in ax.get_lines()) < 1e3  # the failed run is not plotted
    assert ax.get_xlabel() == "pure_pursuit.lookahead" and ax.get_ylabel() == "lateral_error_mean_cm"
    assert len(ax.collections) == 4  # a spread band and the seed dots per method
    # band = mean ± std over the seeds (6 runs per look-ahead and method: 2 gains × 3 seeds)
    band = ax.collections[0].get_paths()[0].vertices  # methods in sorted order: nmpc first
    sd = ok[ok["variant"] == "nmpc"].groupby("pure_pursuit.lookahead")["metric.lateral_error_mean_cm"].std()
    assert band[:, 1].max() == pytest.approx((expect + sd).max(), rel=1e-9)
    _check_saved(figures.save(fig, tmp_path / "mvp"))


def test_heatmap_cells_are_the_means_over_seeds(tmp_path):
    t = sweep_table()
    t = t[t["variant"] == "pure_pursuit"]
    fig = figures.heatmap(t, "pure_pursuit.lookahead", "pure_pursuit.speed_gain", "metric.lateral_error_mean_cm")
    img = fig.axes[0].get_images()[0].get_array()
    ok = t[t["status"] == "ok"]
    pivot = ok.pivot_table(index="pure_pursuit.speed_gain", columns="pure_pursuit.lookahead", values="metric.lateral_error_mean_cm")
    np.testing.assert_allclose(np.asarray(img), pivot.to_numpy())
    texts = [tx.get_text() for tx in fig.axes[0].texts]
    assert f"{pivot.iloc[0, 0]:.3g}" in texts and len(texts) == 6
    _check_saved(figures.save(fig, tmp_path / "heat"))


def test_box_per_method_medians(tmp_path):
    t = sweep_table()
    fig = figures.box_per_method(t, "variant", "lateral_error_mean_cm", order=["pure_pursuit", "nmpc"])
    ax = fig.axes[0]
    medians = [l.get_ydata()[0] for l in ax.get_lines() if l.get_gid() == "median"]
    ok = t[t["status"] == "ok"]
    want = [ok.loc[ok["variant"] == m, "metric.lateral_error_mean_cm"].median() for m in ("pure_pursuit", "nmpc")]
    np.testing.assert_allclose(medians, want)
    # each box says how many runs it holds
    assert [tl.get_text() for tl in ax.get_xticklabels()] == [
        f"{m}\n(n = {int((ok['variant'] == m).sum())})" for m in ("pure_pursuit", "nmpc")
    ]
    _check_saved(figures.save(fig, tmp_path / "box"))


def test_lateral_error_along_path_and_trajectories(tmp_path):
    from optnav.metrics import lateral_errors

    s = np.linspace(0, 20, 401)
    desired = np.c_[s, np.zeros_like(s)]
    turn = s > 15
    driven = {"pure_pursuit": np.c_[s, 0.05 + 0 * s], "nmpc": np.c_[s, 0.02 * np.sin(s)]}
    curves = {k: lateral_errors(desired, v, turn) for k, v in driven.items()}
    fig = figures.lateral_error_along_path(curves)
    ax = fig.axes[0]
    pp = ax.get_lines()[0]
    np.testing.assert_allclose(pp.get_ydata(), 5.0, atol=1e-9)  # cm
    assert "mean 5.0 cm" in pp.get_label()
    assert ax.patches or ax.collections  # the turn is shaded
    _check_saved(figures.save(fig, tmp_path / "lat"), figures.PAGE_WIDTH)

    field = SimpleNamespace(row_lines=np.stack([np.c_[s, s * 0 + y] for y in (-0.5, 0.5)]), plants=np.zeros((0, 2)), bounds=(0, -1, 20, 1))
    fig = figures.trajectories(field, driven, route=SimpleNamespace(xy=desired))
    labels = [l.get_label() for l in fig.axes[0].get_lines()]
    assert labels[-2:] == ["pure_pursuit", "nmpc"] and "desired" in labels
    _check_saved(figures.save(fig, tmp_path / "traj"))


def test_bad_names_are_clear():
    t = sweep_table()
    with pytest.raises(ValueError, match="no metric 'lateral_eror'.*lateral_error_mean_cm"):
        figures.metric_vs_param(t, "pure_pursuit.lookahead", "lateral_eror")
    with pytest.raises(ValueError, match="no column 'pure_pursuit.look'"):
        figures.heatmap(t, "pure_pursuit.look", "pure_pursuit.speed_gain", "lateral_error_mean_cm")
    with pytest.raises(ValueError, match="spread"):
        figures.metric_vs_param(t, "pure_pursuit.lookahead", "lateral_error_mean_cm", spread="iqr")


def test_labels_keep_the_names_and_units_of_the_files():
    """A figure names a metric with its metrics.json key and a swept key with its dotted name and unit."""
    assert figures.label("metric.lateral_error_turns_mean_cm") == "lateral_error_turns_mean_cm"
    assert figures.label("metric.paper_measure_mean_cm") == "paper_measure_mean_cm"
    assert figures.label("pure_pursuit.lookahead", "m") == "pure_pursuit.lookahead [m]"
    assert figures.label("controller.params.k_e", "rad/m") == "controller.params.k_e [rad/m]"
    assert figures.label("controller.params.k_e") == "controller.params.k_e"


def test_plot_dir_makes_the_standard_figures(tmp_path):
    from optnav.sweep.report import plot_dir
    from optnav.sweep.table import RUNS_DIR, write_part

    t = sweep_table()
    for _, row in t.assign(index=range(len(t)), wall_s=1.0, worker="w", finished_at=0.0).iterrows():
        write_part(tmp_path / RUNS_DIR, row.to_dict())
    paths = plot_dir(tmp_path, runs=False)
    names = {p.name for p in paths}
    assert "lateral_error_mean_cm_vs_pure_pursuit-lookahead.pdf" in names
    assert "lateral_error_mean_cm_heatmap_pure_pursuit-lookahead_pure_pursuit-speed_gain_nmpc.png" in names
    assert "lateral_error_mean_cm_box_variant.pdf" in names
    assert all(p.exists() and p.stat().st_size > 1000 for p in paths)


def test_figures_use_the_tables_metric_prefix():
    from optnav.figures.style import METRIC_PREFIX
    from optnav.sweep.table import METRIC_PREFIX as TABLE_PREFIX

    assert METRIC_PREFIX == TABLE_PREFIX


def test_turn_shading_spans_the_turn_samples():
    from optnav.figures.runs import draw_turns

    fig, ax = figures.new_figure()
    s = np.arange(10.0)
    draw_turns(ax, s, np.array([0, 0, 1, 1, 1, 0, 0, 0, 1, 1], bool))
    spans = [(p.get_x(), p.get_x() + p.get_width()) for p in ax.patches]
    assert spans == [(2.0, 5.0), (8.0, 9.0)]  # [s_a, s_b), clipped at the path's end
    assert [p.get_label() for p in ax.patches] == ["turns", None]  # one legend entry


def test_mean_curve_averages_runs_on_the_same_samples():
    from optnav.metrics import lateral_errors

    s = np.linspace(0, 5, 101)
    desired = np.c_[s, 0 * s]
    a, b = (lateral_errors(desired, np.c_[s, 0 * s + d]) for d in (0.02, 0.04))
    s_out, err, turn = figures.mean_curve([a, b])
    np.testing.assert_allclose(err, 0.03, atol=1e-12)
    np.testing.assert_array_equal(s_out, a.s)
    short = lateral_errors(desired[:50], np.c_[s, 0 * s + 0.04])
    np.testing.assert_allclose(figures.mean_curve([a, short])[1], a.error)  # samples differ: the first


def test_a_plugins_swept_gain_keeps_its_name_and_unit(monkeypatch):

    from optnav.sweep.report import swept_units

    monkeypatch.chdir(ROOT)
    units = swept_units(["controller.params.k_lateral", "pure_pursuit.lookahead"], "examples/my_controller.py:MyController")
    assert units == {"controller.params.k_lateral": "rad/m", "pure_pursuit.lookahead": "m"}
    assert figures.label("controller.params.k_lateral", units["controller.params.k_lateral"]) == "controller.params.k_lateral [rad/m]"


def test_trajectory_figure_is_sized_to_the_field():
    """A wide field fills the figure: the map's axes take most of its height (no blank band)."""
    rows = np.stack([np.stack([np.linspace(0, 30, 20), np.full(20, y)], 1) for y in np.arange(8) * 0.97])
    field = SimpleNamespace(row_lines=rows, plants=np.zeros((0, 2)))
    path = np.stack([np.linspace(-2, 32, 50), np.full(50, 0.5)], 1)
    route = SimpleNamespace(xy=path, is_turn=np.zeros(50, bool))
    fig = figures.trajectories(field, {"trial 1": path}, route, width="page", title="t")
    fig.canvas.draw()
    ax = fig.axes[0]
    ax.apply_aspect()
    box = ax.get_position()
    assert box.height > 0.55 and box.width > 0.85, box  # the old fixed aspect left the map 0.41 of the height
    assert fig.get_size_inches()[1] < 0.5 * fig.get_size_inches()[0]  # a wide field: a wide figure


def test_trial_figures_name_the_controller_and_the_paper_measure_the_console_prints(tmp_path, monkeypatch, capsys):
    """The lateral-error figure's legend and title carry `paper_measure_mean_cm` with the number
    the console prints for it (2 decimals), and the titles the controller's name."""
    import optnav.figures.paper as paper
    from optnav.cli import _print_summary, configure_logging

    x = np.linspace(0, 20, 200)
    rec = SimpleNamespace(xy=np.c_[x, np.zeros_like(x)])
    route = SimpleNamespace(xy=rec.xy, is_turn=x > 15, project=lambda q: SimpleNamespace(index=np.clip((np.asarray(q)[:, 0] / 20 * 199).astype(int), 0, 199)))
    field = SimpleNamespace(row_lines=np.stack([np.c_[x, np.full_like(x, y)] for y in (-0.5, 0.5)]), plants=np.zeros((0, 2)))
    trials = [SimpleNamespace(field=field, route=route, driven_xy=np.c_[x, np.full_like(x, d)], antenna_xy=np.c_[x, np.full_like(x, d)],
                              reference_xy=np.c_[x, np.full_like(x, d)], metrics={"paper_measure_mean_cm": 100 * d})
              for d in (0.05, 0.0712)]
    figs = []
    monkeypatch.setattr(paper, "save", lambda fig, stem: figs.append(fig) or [Path(str(stem))])
    paper.trial_figures(trials, rec, tmp_path / "gps", "front_axle_stanley", "8.3 cm")
    traj, lat = figs
    assert traj.axes[0].get_title(loc="left") == "front_axle_stanley: trajectories"
    title = lat.axes[0].get_title(loc="left")
    assert title == "front_axle_stanley: paper_measure_mean_cm 6.06 over 2 trial(s) (paper: 8.3 cm)"
    legend = [t.get_text() for t in lat.legends[0].get_texts()]
    assert legend[:2] == ["trial 1 (paper_measure_mean_cm 5.00)", "trial 2 (paper_measure_mean_cm 7.12)"]
    configure_logging()
    scenario = SimpleNamespace(name="paper-gps", seed=0, controller=SimpleNamespace(kind="examples/front_axle_stanley.py:FrontAxleStanley"))
    out = tmp_path / "run"
    out.mkdir()
    _print_summary(scenario, out, {"controller": "front_axle_stanley", "paper_measure_mean_cm": 6.06})
    printed = capsys.readouterr().out
    assert "controller front_axle_stanley)" in printed and "front_axle_stanley.py" not in printed
    assert re.search(r"paper_measure_mean_cm\s+6\.06", printed)
