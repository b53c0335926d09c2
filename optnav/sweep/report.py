"""What a study script needs on top of the sweep engine: run a sweep file, summarize over
seeds, write the table (CSV + Markdown) and the standard figures.

A study is then a few lines::

    from optnav.sweep.report import study_main
    study_main("sweep_pure_pursuit.toml", by=["pure_pursuit.lookahead", "pure_pursuit.speed_gain"])
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Sequence

import pandas as pd

from optnav.sweep.engine import METRIC_PREFIX, run_sweep
from optnav.sweep.design import SweepConfig, load_sweep

STUDIES_DIR = Path(__file__).resolve().parents[2] / "studies"
MAIN_METRICS = ("lateral_error_mean_cm", "lateral_error_rows_mean_cm", "lateral_error_turns_mean_cm", "crop_contacts", "route_completed")


def summarize(table: pd.DataFrame, by: Sequence[str], metrics: Sequence[str] = MAIN_METRICS) -> pd.DataFrame:
    """Mean and std over seeds of each metric per group of ``by`` columns, with run counts.

    Columns: ``by``…, ``runs``, ``failed``, then ``<metric>`` (mean) and ``<metric>_std``.
    Metrics absent from the table are left out.
    """
    by = [b for b in by if b in table.columns] or ["_all"]
    t = table.assign(_all="all") if by == ["_all"] else table
    cols = [METRIC_PREFIX + m for m in metrics if METRIC_PREFIX + m in t.columns]
    ok = t[t["status"] == "ok"].copy()
    for c in cols:  # booleans (route_completed) average to the fraction of runs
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


def markdown(df: pd.DataFrame, floatfmt: str = ".2f") -> str:
    """GitHub Markdown of ``df``; missing values (None / NaN) print as "—"."""
    return df.astype(object).where(df.notna(), None).to_markdown(index=False, floatfmt=floatfmt, missingval="—")


def write_table(df: pd.DataFrame, stem: str | Path, floatfmt: str = ".2f") -> list[Path]:
    """Write ``df`` as ``stem.csv`` and ``stem.md`` (GitHub Markdown); returns the paths."""
    stem = Path(stem)
    stem.parent.mkdir(parents=True, exist_ok=True)
    csv, md = stem.with_suffix(".csv"), stem.with_suffix(".md")
    df.to_csv(csv, index=False)
    md.write_text(markdown(df, floatfmt) + "\n")
    return [csv, md]


def study_parser(name: str, description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"studies/{name}.py", description=description)
    p.add_argument("--out", default=f"results/studies/{name}", help="results folder (default: results/studies/%(prog)s)")
    p.add_argument("--workers", type=int, default=2, help="embedded LocalCluster worker processes")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address of an existing cluster")
    p.add_argument("--seeds", type=int, default=None, help="override the number of seeds (0..n-1)")
    p.add_argument("--no-progress", action="store_true")
    return p


def load_study(sweep_file: str | Path, seeds: int | None = None) -> tuple[SweepConfig, Path]:
    """The sweep of a study (``sweep_file`` relative to ``studies/``), optionally with other seeds."""
    path = Path(sweep_file)
    if not path.is_absolute() and not path.exists():
        path = STUDIES_DIR / path
    cfg, root = load_sweep(path)
    if seeds is not None:
        cfg = cfg.model_copy(update={"seeds": list(range(seeds))})
    return cfg, root


def study_main(sweep_file: str | Path, by: Sequence[str], metrics: Sequence[str] = MAIN_METRICS, argv: list[str] | None = None) -> int:
    """Run a study end to end: sweep → ``table.csv/.md`` (mean ± std over seeds) → figures."""
    from optnav.config import ConfigError
    from optnav.cli.plot import plot_dir

    name = Path(sweep_file).stem
    args = study_parser(name, f"Study '{name}': sweep {sweep_file}, summary table and figures.").parse_args(argv)
    try:
        cfg, root = load_study(sweep_file, args.seeds)
        table, summary = run_sweep(cfg, args.out, scheduler=args.scheduler, workers=args.workers, progress=not args.no_progress, root=root)
    except ConfigError as exc:
        print(f"{name}: {exc}", file=sys.stderr)
        return 2
    print(summary.line())
    summ = summarize(table, list(by), metrics)
    written = write_table(summ, Path(args.out) / "table")
    print(markdown(summ))
    try:
        written += plot_dir(args.out, metrics=[m for m in metrics if METRIC_PREFIX + m in table.columns] or None)
    except ValueError as exc:  # e.g. every run failed: the table says so
        print(f"{name}: no figures: {exc}", file=sys.stderr)
    print(f"{len(written)} files in {args.out}")
    failed = table[table["status"] != "ok"]
    if len(failed):
        print(f"{len(failed)} run(s) failed; first error: {failed['error'].iloc[0]}", file=sys.stderr)
    return 0


def fmt_mean_std(mean: Any, std: Any, digits: int = 1) -> str:
    """``"8.3 ± 0.4"`` (or ``"—"`` when undefined)."""
    if mean is None or pd.isna(mean):
        return "—"
    return f"{mean:.{digits}f} ± {std:.{digits}f}" if std is not None and not pd.isna(std) else f"{mean:.{digits}f}"
