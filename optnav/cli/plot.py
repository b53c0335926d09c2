"""``optnav plot DIR``: the standard figures of a sweep folder (PDF + PNG in DIR/figures/).

From the table (``DIR/results.parquet``): each metric against each swept key with the seed
spread (lines per method or per value of a second key), a heat map over the first two
numeric swept keys, box plots per method (variant or categorical key). From the runs' own
artefacts (``DIR/artifacts/<run_id>/run_spec.json`` + its ``log.parquet``), when a sweep has
methods: the lateral error along the path per method and the trajectories over the field,
for the first seed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

DEFAULT_METRICS = (
    "lateral_error_mean_cm",
    "lateral_error_rows_mean_cm",
    "lateral_error_turns_mean_cm",
    "crop_contacts",
)


def _summary(out_dir: Path) -> dict[str, Any]:
    p = out_dir / "sweep.json"
    return json.loads(p.read_text()) if p.exists() else {}


def _metrics(table: pd.DataFrame, wanted: list[str] | None) -> list[str]:
    from optnav.figures import metric_column

    cols = [c for c in table.columns if c.startswith("metric.")]
    if wanted:
        return [metric_column(table, m) for m in wanted]
    chosen = [f"metric.{m}" for m in DEFAULT_METRICS if f"metric.{m}" in cols]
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
    return name.replace("metric.", "").replace(".", "-").replace("/", "-")


def _run_figures(out_dir: Path, table: pd.DataFrame, method: str, fig_dir: Path) -> list[Path]:
    """Lateral error along the path and trajectories per method, from the first seed's artefacts."""
    from optnav import figures
    from optnav.files import read_log_metadata
    from optnav.metrics import lateral_errors
    from optnav.scenario import scenario_from_dict

    ok = table[table["status"] == "ok"]
    if not len(ok):
        return []
    seed = int(ok["seed"].min())
    curves: dict[str, Any] = {}
    paths: dict[str, np.ndarray] = {}
    field = route = None
    for name, g in ok[ok["seed"] == seed].groupby(method, sort=False):
        for run_id in g["run_id"]:
            art = out_dir / "artifacts" / str(run_id)
            logs = sorted(art.rglob("log.parquet")) if art.is_dir() else []
            spec_file = art / "run_spec.json"
            if not logs or not spec_file.exists():
                continue
            # an autonomous trial's log, not the reference driver's recording (gps_trials)
            log = sorted(logs, key=lambda f: (not f.parent.name.startswith("trial"), f.parent.name == "recording", str(f)))[0]
            seed = read_log_metadata(log).get("seed")
            from optnav.sim2d.field import generate_field
            from optnav.sim2d.route import coverage_route

            scenario = scenario_from_dict(json.loads(spec_file.read_text())["scenario"])
            fld = generate_field(scenario.field, int(seed) if seed is not None else scenario.seed)
            rte = coverage_route(fld, scenario.route, scenario.vehicle)
            xy = pd.read_parquet(log, columns=["x", "y"]).to_numpy()
            curves[str(name)] = lateral_errors(rte.xy, xy, rte.is_turn, rte.path_index)
            paths[str(name)] = xy
            if field is None:
                field, route = fld, rte
            break
    out: list[Path] = []
    if curves:
        out += figures.save(figures.lateral_error_along_path(curves), fig_dir / "lateral_error_along_path")
        out += figures.save(figures.trajectories(field, paths, route), fig_dir / "trajectories")
    return out


def plot_dir(out_dir: str | Path, metrics: list[str] | None = None, runs: bool = True) -> list[Path]:
    """Make the standard figures of a sweep folder; returns the written files."""
    from optnav import figures
    from optnav.sweep.engine import META_COLUMNS, load_results

    out_dir = Path(out_dir)
    table = load_results(out_dir)
    if not len(table) or not (table["status"] == "ok").any():
        raise ValueError(f"'{out_dir}' has no successful runs to plot")
    summary = _summary(out_dir)
    meta = set(META_COLUMNS)
    swept = summary.get("swept_keys") or [c for c in table.columns if c not in meta and not c.startswith("metric.")]
    swept = [k for k in swept if k in table.columns]
    numeric = [k for k in swept if pd.api.types.is_numeric_dtype(table[k]) and table[k].nunique() > 1]
    method = _method_column(table, swept)
    fig_dir = out_dir / "figures"
    written: list[Path] = []
    for m in _metrics(table, metrics):
        for p in numeric:
            others = [k for k in numeric if k != p and table[k].nunique() <= 6]
            hue = method or (others[0] if others else None)
            written += figures.save(figures.metric_vs_param(table, p, m, hue=hue), fig_dir / f"{_slug(m)}_vs_{_slug(p)}")
        if len(numeric) >= 2:
            x, y = numeric[0], numeric[1]
            groups = [(None, table)] if method is None else list(table.groupby(method))
            for name, g in groups:
                suffix = "" if name is None else f"_{_slug(str(name))}"
                written += figures.save(figures.heatmap(g, x, y, m), fig_dir / f"{_slug(m)}_heatmap_{_slug(x)}_{_slug(y)}{suffix}")
        if method is not None:
            order = summary.get("variants") if method == "variant" else None
            order = [v for v in order if v in set(table[method].dropna())] if order else None
            written += figures.save(figures.box_per_method(table, method, m, order=order), fig_dir / f"{_slug(m)}_box_{_slug(method)}")
    if runs and method is not None:
        try:
            written += _run_figures(out_dir, table, method, fig_dir)
        except Exception as exc:  # the table figures stand on their own
            print(f"optnav plot: skipped the per-run figures: {type(exc).__name__}: {exc}", file=sys.stderr)
    return written


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("dir", help="a sweep results folder (written by `optnav sweep`)")
    p.add_argument("--metric", action="append", default=None, help="metric to plot (repeatable; default: lateral errors and crop contacts)")
    p.add_argument("--no-runs", action="store_true", help="only the table figures (skip trajectories / lateral error along the path)")


def main(args: argparse.Namespace) -> int:
    try:
        paths = plot_dir(args.dir, metrics=args.metric, runs=not args.no_runs)
    except (ValueError, FileNotFoundError) as exc:
        print(f"optnav plot: {exc}", file=sys.stderr)
        return 2
    for p in paths:
        print(p)
    print(f"{len(paths)} files in {Path(args.dir) / 'figures'}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Add the ``plot`` sub-command; its handler is ``args.func``."""
    p = subparsers.add_parser(
        "plot",
        help="figures of a sweep folder (metric vs parameter, heat maps, box plots, trajectories)",
        description="Make the standard publication figures (PDF + PNG, two-column paper style) of a sweep folder into DIR/figures/.",
    )
    add_arguments(p)
    p.set_defaults(func=main)
    return p


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="optnav plot")
    add_arguments(parser)
    sys.exit(main(parser.parse_args()))
