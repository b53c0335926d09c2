"""What comes out of a sweep folder: the summary over seeds, its table (CSV + Markdown), the
standard figures (:func:`plot_dir`, also ``optnav plot DIR``), and a study script's main.

A study is then a few lines::

    from optnav.sweep.report import study_main
    study_main("sweep_pure_pursuit.toml", by=["pure_pursuit.lookahead", "pure_pursuit.speed_gain"])
"""

from __future__ import annotations

import argparse
import json
import warnings
import logging
import sys
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import pandas as pd

from optnav import figures
from optnav.config import validate
from optnav.files import markdown_table, write_table
from optnav.sweep.design import SweepConfig, load_sweep
from optnav.sweep.engine import ARTIFACTS_DIR, RUN_SPEC_FILE, SUMMARY_FILE, run_sweep
from optnav.sweep.table import META_COLUMNS, METRIC_PREFIX, load_results
from optnav.sweep.study import Objective, TuneConfig
from optnav.sweep.optuna_study import open_study, trials_frame
from optnav.sweep.tune import TUNE_FILE

log = logging.getLogger(__name__)

STUDIES_DIR = Path(__file__).resolve().parents[2] / "studies"
# the paper's measure first (the headline wherever a run has one), then the truth-based ones
PAPER_METRICS = ("paper_measure_mean_cm", "paper_measure_rows_mean_cm", "paper_measure_turns_mean_cm")
MAIN_METRICS = PAPER_METRICS + ("lateral_error_mean_cm", "lateral_error_rows_mean_cm", "lateral_error_turns_mean_cm", "crop_contacts", "route_completed", "route_covered")
PLOT_METRICS = tuple(m for m in MAIN_METRICS if m not in ("route_completed", "route_covered"))  # plot_dir's default (a share is no figure)


markdown = markdown_table  # the name the study scripts import (optnav.files.markdown_table)


def summarize(table: pd.DataFrame, by: Sequence[str], metrics: Sequence[str] = MAIN_METRICS) -> pd.DataFrame:
    """Mean and std over seeds of each metric per group of ``by`` columns, with run counts.

    Columns: ``by``…, ``runs``, ``failed``, then ``<metric>`` (mean) and ``<metric>_std``.
    Metrics absent from the table are left out.
    """
    by = [b for b in by if b in table.columns] or ["_all"]
    t = table.assign(_all="all") if by == ["_all"] else table
    cols = [METRIC_PREFIX + m for m in metrics if METRIC_PREFIX + m in t.columns]
    ok = t[t["status"] == "ok"].copy()
    for c in cols:  # booleans (route_completed, route_covered) average to the fraction of runs
        if ok[c].dtype == object or pd.api.types.is_bool_dtype(ok[c]):
            ok[c] = pd.to_numeric(ok[c].map(lambda v: float(v) if isinstance(v, (bool, int, float)) else None), errors="coerce")
    g_all = t.groupby(by, sort=False, dropna=False)
    out = pd.DataFrame({"runs": g_all.size(), "failed": g_all["status"].apply(lambda s: int((s != "ok").sum()))})
    if cols and len(ok):
        g = ok.groupby(by, sort=False, dropna=False)[cols]
        mean, std = g.mean(numeric_only=True), g.std(numeric_only=True)
        for c in cols:
            if c in mean:
                name = c[len(METRIC_PREFIX) :]
                out[name] = mean[c]
                out[f"{name}_std"] = std[c]
    out = out.reset_index()
    return out.drop(columns="_all") if "_all" in out.columns else out




# ---- figures of a sweep folder --------------------------------------------------------------


def _summary(out_dir: Path) -> dict[str, Any]:
    p = out_dir / SUMMARY_FILE
    return json.loads(p.read_text()) if p.exists() else {}


def _metrics(table: pd.DataFrame, wanted: list[str] | None) -> list[str]:
    cols = [c for c in table.columns if c.startswith(METRIC_PREFIX)]
    if wanted:
        return [figures.metric_column(table, m) for m in wanted]
    chosen = [METRIC_PREFIX + m for m in PLOT_METRICS if METRIC_PREFIX + m in cols]
    if not chosen:  # unknown experiment: the first few numeric metrics
        chosen = [c for c in cols if pd.api.types.is_numeric_dtype(table[c])][:4]
    return [c for c in chosen if table[c].notna().any()]


def _method_column(table: pd.DataFrame, swept: list[str]) -> str | None:
    if "variant" in table.columns and table["variant"].notna().any():
        return "variant"
    for k in swept:
        if k in table.columns and not pd.api.types.is_numeric_dtype(table[k]):
            return k
    return None


def _slug(name: str) -> str:
    return name.replace(METRIC_PREFIX, "").replace(".", "-").replace("/", "-")


def _run_figures(out_dir: Path, table: pd.DataFrame, method: str, fig_dir: Path) -> list[Path]:
    """Lateral error along the path and trajectories per method, from the first seed's artefacts."""
    # the simulator only when there are runs to redraw (it is heavy to import)
    from optnav.scenario import scenario_from_dict
    from optnav.sim2d.field import generate_field
    from optnav.experiments.episode import field_seed
    from optnav.sim2d.route import coverage_route

    ok = table[table["status"] == "ok"]
    if not len(ok):
        return []
    seed = int(ok["seed"].min())
    curves: dict[str, Any] = {}
    paths: dict[str, np.ndarray] = {}
    field = route = None
    for name, g in ok[ok["seed"] == seed].groupby(method, sort=False):
        for run_id in g["run_id"]:
            art = out_dir / ARTIFACTS_DIR / str(run_id)
            logs = sorted(art.rglob("log.parquet")) if art.is_dir() else []
            spec_file = art / RUN_SPEC_FILE
            if not logs or not spec_file.exists():
                continue
            # an autonomous trial's log, not the reference driver's recording (gps_trials)
            log = sorted(logs, key=lambda f: (not f.parent.name.startswith("trial"), f.parent.name == "recording", str(f)))[0]
            scenario = scenario_from_dict(json.loads(spec_file.read_text())["scenario"])
            fld = generate_field(scenario.field, field_seed(scenario))  # every trial's ground
            rte = coverage_route(fld, scenario.route, scenario.vehicle)
            xy = pd.read_parquet(log, columns=["x", "y"]).to_numpy()
            curves[str(name)] = figures.route_lateral_errors(rte, xy)
            paths[str(name)] = xy
            if field is None:
                field, route = fld, rte
            break
    out: list[Path] = []
    if curves:
        out += figures.save(figures.lateral_error_along_path(curves, measure="lateral_error_mean_cm"), fig_dir / "lateral_error_along_path")
        out += figures.save(figures.trajectories(field, paths, route), fig_dir / "trajectories")
    return out


def swept_units(keys: Sequence[str], controller_kind: str | None = None) -> dict[str, str | None]:
    """Unit of each swept scenario key (from its field's description, :func:`optnav.config.key_unit`);
    a plug-in's ``controller.params.*`` from its ``config_model`` (``controller_kind``)."""
    from optnav.config import key_unit
    from optnav.scenario import Scenario

    units = {k: key_unit(Scenario, k) for k in keys}
    params = [k for k in keys if k.startswith("controller.params.") and units[k] is None]
    if params and controller_kind:
        try:
            from optnav.navigators import controller_factory

            model = getattr(controller_factory(controller_kind), "config_model", None)
        except Exception:  # a figure without the unit rather than none
            model = None
        if model is not None:
            units.update({k: key_unit(model, k[len("controller.params."):]) for k in params})
    return units


def _controller_kind(out_dir: Path, table: pd.DataFrame) -> str | None:
    """The controller kind of the first successful run (its run spec's scenario)."""
    if "controller.kind" in table.columns and table["controller.kind"].notna().any():
        return str(table["controller.kind"].dropna().iloc[0])
    for run_id in table.loc[table["status"] == "ok", "run_id"]:
        spec = out_dir / ARTIFACTS_DIR / str(run_id) / RUN_SPEC_FILE
        try:
            return str(json.loads(spec.read_text())["scenario"]["controller"]["kind"])
        except (OSError, KeyError, json.JSONDecodeError):
            continue
    return None


def plot_dir(out_dir: str | Path, metrics: list[str] | None = None, runs: bool = True) -> list[Path]:
    """Make the standard figures of a sweep folder into ``DIR/figures/``; returns the written files.

    From the table: each metric against each numeric swept key with the seed spread (lines per
    method, or per value of a second key), a heat map over the first two numeric swept keys
    (per method), a box plot per method (variant or categorical key). With ``runs``, from the
    runs' artefacts when a sweep has methods: the lateral error along the path per method and
    the trajectories over the field, for the first seed. A tuning study's folder (``optnav tune``)
    gets its own figures instead (:func:`plot_tune`).
    """
    out_dir = Path(out_dir)
    if is_tune_dir(out_dir):
        return plot_tune(out_dir)
    table = load_results(out_dir)
    if not len(table) or not (table["status"] == "ok").any():
        raise ValueError(f"'{out_dir}' has no successful runs to plot")
    summary = _summary(out_dir)
    meta = set(META_COLUMNS)
    swept = summary.get("swept_keys") or [c for c in table.columns if c not in meta and not c.startswith(METRIC_PREFIX)]
    swept = [k for k in swept if k in table.columns]
    numeric = [k for k in swept if pd.api.types.is_numeric_dtype(table[k]) and table[k].nunique() > 1]
    method = _method_column(table, swept)
    units = swept_units(swept, _controller_kind(out_dir, table))
    fig_dir = out_dir / "figures"
    written: list[Path] = []
    for m in _metrics(table, metrics):
        for p in numeric:
            others = [k for k in numeric if k != p and table[k].nunique() <= 6]
            hue = method or (others[0] if others else None)
            written += figures.save(figures.metric_vs_param(table, p, m, hue=hue, units=units), fig_dir / f"{_slug(m)}_vs_{_slug(p)}")
        if len(numeric) >= 2:
            x, y = numeric[0], numeric[1]
            groups = [(None, table)] if method is None else list(table.groupby(method))
            for name, g in groups:
                suffix = "" if name is None else f"_{_slug(str(name))}"
                written += figures.save(figures.heatmap(g, x, y, m, units=units), fig_dir / f"{_slug(m)}_heatmap_{_slug(x)}_{_slug(y)}{suffix}")
        if method is not None:
            order = summary.get("variants") if method == "variant" else None
            order = [v for v in order if v in set(table[method].dropna())] if order else None
            written += figures.save(figures.box_per_method(table, method, m, order=order, units=units), fig_dir / f"{_slug(m)}_box_{_slug(method)}")
    if runs and method is not None:
        try:
            written += _run_figures(out_dir, table, method, fig_dir)
        except Exception as exc:  # the table figures stand on their own
            log.warning(f"optnav plot: skipped the per-run figures: {type(exc).__name__}: {exc}")
    return written


# ---- generated result pages (docs/results/) ----------------------------------------------------

RESULTS_DIR = STUDIES_DIR.parent / "docs" / "results"  # the docs' results pages, in a checkout
GENERATED = "<!-- generated by {script}: do not edit by hand; re-run it -->"


def machine() -> str:
    """The machine a result was measured on, in one line (host, CPU, cores, Python)."""
    import os
    import platform

    cpu = platform.processor() or platform.machine()
    return f"{platform.node()} ({platform.system()} {platform.machine()}, {cpu}, {os.cpu_count()} cores, Python {platform.python_version()})"


def scenario_hashes(table: pd.DataFrame, out_dir: str | Path) -> dict[str, list[str]]:
    """Each variant's (or ``"all"``) resolved-scenario hashes, in seed order, from its runs'
    ``metrics.json`` in ``out_dir/artifacts/`` (:func:`optnav.provenance.scenario_hash`)."""
    out: dict[str, list[str]] = {}
    ok = table[table["status"] == "ok"].sort_values("seed") if "status" in table.columns else table
    for _, row in ok.iterrows():
        f = Path(out_dir) / ARTIFACTS_DIR / str(row["run_id"]) / "metrics.json"
        try:
            h = json.loads(f.read_text()).get("scenario_hash")
        except (OSError, json.JSONDecodeError):
            continue
        if h:
            key = str(row["variant"]) if "variant" in row and pd.notna(row["variant"]) else "all"
            out.setdefault(key, []).append(str(h))
    return out


def results_stamp(table: pd.DataFrame | None, script: str, note: str = "", out_dir: str | Path | None = None) -> dict[str, str]:
    """What a generated result stands on: the commit (``code_version``), the scenario hash of
    each run (per variant, in seed order; from ``out_dir``'s artefacts), the seeds, the date, the
    machine, and ``note`` (e.g. fewer trials than the paper)."""
    import datetime

    from optnav.provenance import code_version

    stamp = {"generated by": f"`{script}`", "commit": f"`{code_version()}`"}
    if table is not None and out_dir is not None:
        hashes = scenario_hashes(table, out_dir)
        if hashes:
            stamp["scenario hash"] = "; ".join(f"{k}: " + ", ".join(f"`{h}`" for h in v) for k, v in hashes.items())
    if table is not None and "seed" in table.columns:
        seeds = sorted(int(x) for x in table["seed"].dropna().unique())
        stamp["seeds"] = f"{len(seeds)} ({', '.join(map(str, seeds))})"
    stamp["date"] = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    stamp["machine"] = machine()
    if note:
        stamp["note"] = note
    return stamp


def publish(
    name: str, title: str, sections: Sequence[tuple[str, pd.DataFrame | str]], stamp: Mapping[str, str],
    results_dir: str | Path | None = RESULTS_DIR, floatfmt: str = ".1f",
) -> Path | None:
    """Write ``results_dir/<name>.md``: ``title``, the ``stamp`` (commit, scenario hash, date,
    machine, …) as a table, then each section's heading and table (a DataFrame, as GitHub
    Markdown) or text. The docs include these files; nothing in them is typed by hand.
    ``results_dir=None`` writes nothing (returns None)."""
    if results_dir is None:
        return None
    out = Path(results_dir) / f"{name}.md"
    lines = [GENERATED.format(script=stamp.get("generated by", name).strip("`")), "", f"# {title}", ""]
    lines += ["| stamp | |", "|---|---|"] + [f"| {k} | {v} |" for k, v in stamp.items()] + [""]
    for heading, body in sections:
        if heading:
            lines += [f"## {heading}", ""]
        lines += [markdown_table(body, floatfmt) if isinstance(body, pd.DataFrame) else str(body).rstrip(), ""]
    out.parent.mkdir(parents=True, exist_ok=True)
    from optnav.files import write_text

    write_text(out, "\n".join(lines).rstrip() + "\n")
    return out


# ---- a study script -------------------------------------------------------------------------


def study_parser(name: str, description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"studies/{name}.py", description=description)
    p.add_argument("--out", default=f"results/studies/{name}", help="results folder (default: results/studies/%(prog)s)")
    p.add_argument("--results-dir", default=str(RESULTS_DIR), metavar="DIR",
                   help="where the generated results page <study>.md goes (default: the docs' results/ folder; 'none': nowhere)")
    p.add_argument("--workers", type=int, default=2, help="embedded LocalCluster worker processes")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address of an existing cluster")
    p.add_argument("--seeds", type=int, default=None, help="override the number of seeds (0..n-1)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="add to the study's [set] for every run, e.g. --set sim.ideal=true (the ideal field)")
    p.add_argument("--no-progress", action="store_true")
    return p


def load_study(sweep_file: str | Path, seeds: int | None = None, overrides: Sequence[str] = ()) -> tuple[SweepConfig, Path]:
    """The sweep of a study (``sweep_file`` relative to ``studies/``), optionally with other seeds
    and ``KEY=VALUE`` overrides added to its ``[set]`` (they win over the file's)."""
    from optnav.config import parse_override

    path = Path(sweep_file)
    if not path.is_absolute() and not path.exists():
        path = STUDIES_DIR / path
    cfg, root = load_sweep(path)
    if seeds is not None:
        cfg = cfg.model_copy(update={"seeds": list(range(seeds))})
    if overrides:
        extra = {".".join(k): v for k, v in (parse_override(item) for item in overrides)}
        cfg = SweepConfig.model_validate({**cfg.model_dump(), "set": {**cfg.set, **extra}})
    return cfg, root


def study_main(sweep_file: str | Path, by: Sequence[str], metrics: Sequence[str] = MAIN_METRICS, argv: list[str] | None = None) -> int:
    """Run a study end to end: sweep → ``table.csv/.md`` (mean ± std over seeds) → figures."""
    from optnav.config import ConfigError

    name = Path(sweep_file).stem
    args = study_parser(name, f"Study '{name}': sweep {sweep_file}, summary table and figures.").parse_args(argv)
    try:
        cfg, root = load_study(sweep_file, args.seeds, args.set)
        table, summary = run_sweep(cfg, args.out, scheduler=args.scheduler, workers=args.workers, progress=not args.no_progress, root=root)
    except ConfigError as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return 2
    print(summary.line())
    summ = summarize(table, list(by), metrics)
    written = write_table(summ, Path(args.out) / "table")
    print(markdown_table(summ))
    try:
        written += plot_dir(args.out, metrics=[m for m in metrics if METRIC_PREFIX + m in table.columns] or None)
    except ValueError as exc:  # e.g. every run failed: the table says so
        print(f"{name}: no figures: {exc}", file=sys.stderr)
    page = publish(name, f"Study: {name}", [(f"mean ± std over seeds, by {', '.join(by)}", summ)],
                   results_stamp(table, f"studies/{name}.py", out_dir=args.out), _results_dir(args), floatfmt=".2f")
    if page is not None:
        print(f"results page: {page}")
    print(f"{len(written)} files in {args.out}")
    failed = table[table["status"] != "ok"]
    if len(failed):
        print(f"{len(failed)} run(s) failed; first error: {failed['error'].iloc[0]}", file=sys.stderr)
    return 0


def _results_dir(args: argparse.Namespace) -> Path | None:
    d = getattr(args, "results_dir", None)
    return None if d in (None, "", "none") else Path(d)


def fmt_mean_std(mean: Any, std: Any, digits: int = 1) -> str:
    """``"8.3 ± 0.4"`` (or ``"—"`` when undefined)."""
    if mean is None or pd.isna(mean):
        return "—"
    return f"{mean:.{digits}f} ± {std:.{digits}f}" if std is not None and not pd.isna(std) else f"{mean:.{digits}f}"


# ---- a tuning study's figures --------------------------------------------------------------------------------


def is_tune_dir(out_dir: str | Path) -> bool:
    return (Path(out_dir) / TUNE_FILE).exists()


def stored_config(out_dir: str | Path) -> TuneConfig:
    """The study a folder was run with (from ``DIR/tune.json``)."""
    info = json.loads((Path(out_dir) / TUNE_FILE).read_text())
    return validate(TuneConfig, info["study"], prefix="")


def importances(study: Any, cfg: TuneConfig) -> dict[str, dict[str, float]]:
    """Parameter importances (Optuna's default evaluator, PED-ANOVA) per objective column;
    empty when the study has too few complete candidates or one parameter."""
    from optuna.importance import get_param_importances

    if len(cfg.space) < 2:
        return {}
    out: dict[str, dict[str, float]] = {}
    for i, col in enumerate(cfg.value_columns):
        try:
            target: Callable[[Any], float] | None = (lambda t, i=i: t.values[i]) if len(cfg.objective) > 1 else None
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                out[col] = dict(get_param_importances(study, target=target))
        except (ValueError, RuntimeError, ZeroDivisionError):  # too few trials for the evaluator
            continue
    return out


def plot_tune(out_dir: str | Path, reference: Mapping[str, float] | None = None) -> list[Path]:
    """The figures of a study folder into ``DIR/figures/``: optimisation history with the
    best-so-far (per objective), the Pareto front (two objectives), parameter importances and
    slice plots. ``reference``: labelled values drawn as lines on the history (e.g. a grid's best)."""
    from optnav import figures

    out = Path(out_dir)
    cfg = stored_config(out)
    study = open_study(out, cfg, create=False)
    df = trials_frame(study, cfg)
    if not len(df) or not (df["state"] == "COMPLETE").any():
        raise ValueError(f"'{out}' has no complete candidates to plot")
    fig_dir = out / "figures"
    written: list[Path] = []
    labels = [_objective_label(o) for o in cfg.objective]
    log_keys = {k: bool(p.log) for k, p in cfg.space.items()}
    for col, lab in zip(cfg.value_columns, labels):
        best = "best_so_far" if len(cfg.objective) == 1 else None
        fig = figures.optimisation_history(df, value=col, best=best, x="runs_total", ylabel=lab, reference=reference if col == cfg.value_columns[0] else None)
        written += figures.save(fig, fig_dir / f"history_{col}")
        written += figures.save(figures.slice_plots(df, list(cfg.space), value=col, log=log_keys, ylabel=lab, units=swept_units(list(cfg.space))), fig_dir / f"slices_{col}")
    if len(cfg.objective) == 2:
        fig = figures.pareto_front(df, x=cfg.value_columns[0], y=cfg.value_columns[1], xlabel=labels[0], ylabel=labels[1])
        written += figures.save(fig, fig_dir / "pareto_front")
    for col, imp in importances(study, cfg).items():
        written += figures.save(figures.param_importances(imp, title=labels[cfg.value_columns.index(col)]), fig_dir / f"importances_{col}")
    return written


def _objective_label(o: Objective) -> str:
    from optnav.figures import label

    name = label(o.column)
    if o.target is not None:
        return f"|{name} − {o.target:g}|, {o.aggregate}"
    return f"{name}, {o.aggregate} over seeds"
