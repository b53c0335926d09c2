"""Publication figures from sweep tables and runs (matplotlib, object API, no pyplot state).

One consistent style sized for a two-column paper: a figure is one column (3.5 in) or the
full page width (7.16 in) wide, 8 pt text, and is saved as PDF (vector, for the paper) and
PNG (300 dpi, for slides and READMEs) by :func:`save`.

Table functions take the sweep table (:func:`optnav.sweep.engine.load_results`): one row per run,
swept keys as columns, metrics as ``metric.*`` columns; only rows with ``status == "ok"``
are plotted. Units: metres in the world frame, metrics in the units their names carry.
"""

from __future__ import annotations

import re
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np
import pandas as pd

COLUMN_WIDTH = 3.5  # [in] one column of a two-column paper (IEEE / Elsevier)
PAGE_WIDTH = 7.16  # [in] both columns
PNG_DPI = 300
# Okabe–Ito: distinguishable with colour-vision deficiency and in greyscale print.
PALETTE = ["#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#F0E442", "#000000"]
MARKERS = ["o", "s", "^", "D", "v", "P", "X", "*"]

STYLE: dict[str, Any] = {
    "font.size": 8,
    "axes.titlesize": 8,
    "axes.labelsize": 8,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "legend.fontsize": 7,
    "legend.frameon": False,
    "lines.linewidth": 1.0,
    "lines.markersize": 3.5,
    "axes.linewidth": 0.6,
    "xtick.major.width": 0.6,
    "ytick.major.width": 0.6,
    "axes.grid": True,
    "grid.linewidth": 0.4,
    "grid.alpha": 0.35,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "pdf.fonttype": 42,  # embed TrueType: editable text, accepted by publishers
    "ps.fonttype": 42,
    "savefig.bbox": "tight",
    "savefig.pad_inches": 0.02,
}

OK = "ok"
METRIC_PREFIX = "metric."


@contextmanager
def paper_style() -> Iterator[None]:
    """Context in which new figures get the paper style (rcParams restored afterwards)."""
    import matplotlib as mpl
    from cycler import cycler

    rc = dict(STYLE)
    rc["axes.prop_cycle"] = cycler(color=PALETTE)
    with mpl.rc_context(rc):
        yield


def new_figure(width: str | float = "column", aspect: float = 0.72, nrows: int = 1, ncols: int = 1, **kw: Any):
    """A styled Figure and its axes. ``width``: "column", "page" or inches; height = width × aspect."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    w = {"column": COLUMN_WIDTH, "page": PAGE_WIDTH}.get(width, width) if isinstance(width, str) else float(width)
    if not isinstance(w, float | int):
        raise ValueError(f"width must be 'column', 'page' or inches, got {width!r}")
    with paper_style():
        fig = Figure(figsize=(w, w * aspect), layout="constrained")
        FigureCanvasAgg(fig)
        axes = fig.subplots(nrows, ncols, squeeze=True, **kw)
    return fig, axes


def save(fig, stem: str | Path, formats: Sequence[str] = ("pdf", "png")) -> list[Path]:
    """Write ``fig`` to ``stem.pdf`` and ``stem.png`` (atomically, 300 dpi PNG); returns the paths."""
    from optnav.files import atomic_path

    stem = Path(stem)
    if stem.suffix.lower() in (".pdf", ".png", ".svg"):
        stem = stem.with_suffix("")
    out = []
    with paper_style():
        for fmt in formats:
            path = stem.with_suffix(f".{fmt}")
            with atomic_path(path) as tmp:
                fig.savefig(tmp, format=fmt, dpi=PNG_DPI)
            out.append(path)
    return out


# ---- labels ---------------------------------------------------------------------------------

_UNITS = {"_cm": "cm", "_m": "m", "_s": "s", "_ms": "ms", "_deg": "°", "_mps": "m/s", "_pct": "%"}


def label(name: str) -> str:
    """Readable axis label of a column: ``metric.lateral_error_mean_cm`` → ``lateral error mean [cm]``."""
    n = name[len(METRIC_PREFIX) :] if name.startswith(METRIC_PREFIX) else name
    unit = ""
    for suffix, u in sorted(_UNITS.items(), key=lambda kv: -len(kv[0])):
        if n.endswith(suffix):
            n, unit = n[: -len(suffix)], u
            break
    section, dot, rest = n.partition(".")
    n = f"{section}: {rest}" if dot else section  # "pure_pursuit.lookahead" → "pure_pursuit: lookahead"
    n = re.sub(r"[_.]+", " ", n)
    return f"{n} [{unit}]" if unit else n


def metric_column(table: pd.DataFrame, metric: str) -> str:
    """Resolve ``metric`` to a table column (with or without the ``metric.`` prefix)."""
    for c in (metric, METRIC_PREFIX + metric):
        if c in table.columns:
            return c
    known = ", ".join(c[len(METRIC_PREFIX) :] for c in table.columns if c.startswith(METRIC_PREFIX))
    raise ValueError(f"no metric '{metric}' in the table; metrics: {known or '(none)'}")


def _ok(table: pd.DataFrame) -> pd.DataFrame:
    return table[table["status"] == OK] if "status" in table.columns else table


def _column(table: pd.DataFrame, name: str) -> str:
    if name not in table.columns:
        raise ValueError(f"no column '{name}' in the table; columns: {', '.join(map(str, table.columns))}")
    return name


def _numeric(col: pd.Series) -> bool:
    return pd.api.types.is_numeric_dtype(col) and not pd.api.types.is_bool_dtype(col)


# ---- figures from a sweep table -------------------------------------------------------------


def metric_vs_param(
    table: pd.DataFrame,
    param: str,
    metric: str,
    hue: str | None = None,
    spread: str = "std",
    ax=None,
    logx: bool = False,
):
    """Mean of ``metric`` over seeds against ``param``, with the seed spread as a band and each
    seed as a dot; one line per value of ``hue`` (e.g. another swept key, or ``variant``).

    ``spread``: "std" (±1 standard deviation), "minmax" or "ci95" (normal approx.).
    """
    m = metric_column(table, metric)
    _column(table, param)
    df = _ok(table)
    if hue is not None:
        _column(table, hue)
    fig, ax = (ax.figure, ax) if ax is not None else new_figure()
    groups = [(None, df)] if hue is None else list(df.groupby(hue, sort=True, dropna=False))
    categorical = not _numeric(df[param])
    cats = sorted(df[param].dropna().unique().tolist(), key=str) if categorical else None
    with paper_style():
        for i, (hv, g) in enumerate(groups):
            color = PALETTE[i % len(PALETTE)]
            xs = g[param].map({c: k for k, c in enumerate(cats)}) if categorical else g[param]
            stats = g.assign(_x=xs).groupby("_x")[m].agg(["mean", "std", "min", "max", "count"]).sort_index()
            x = stats.index.to_numpy(dtype=float)
            if spread == "std":
                lo, hi = stats["mean"] - stats["std"].fillna(0), stats["mean"] + stats["std"].fillna(0)
            elif spread == "minmax":
                lo, hi = stats["min"], stats["max"]
            elif spread == "ci95":
                half = 1.96 * stats["std"].fillna(0) / np.sqrt(stats["count"])
                lo, hi = stats["mean"] - half, stats["mean"] + half
            else:
                raise ValueError(f"spread must be 'std', 'minmax' or 'ci95', got {spread!r}")
            name = None if hue is None else f"{label(hue)} = {hv}"
            ax.fill_between(x, lo, hi, color=color, alpha=0.18, lw=0)
            ax.plot(x, stats["mean"], color=color, marker=MARKERS[i % len(MARKERS)], label=name)
            ax.scatter(xs, g[m], s=4, color=color, alpha=0.45, lw=0)
        if categorical:
            ax.set_xticks(range(len(cats)), [str(c) for c in cats])
        if logx:
            ax.set_xscale("log")
        ax.set_xlabel(label(param))
        ax.set_ylabel(label(m))
        if hue is not None:
            ax.legend()
    return fig


def heatmap(table: pd.DataFrame, x: str, y: str, metric: str, agg: str = "mean", ax=None, annotate: bool = True, cmap: str = "viridis"):
    """``agg`` (over seeds) of ``metric`` on the grid of two swept keys, with cell values written in."""
    m = metric_column(table, metric)
    _column(table, x), _column(table, y)
    df = _ok(table)
    grid = df.pivot_table(index=y, columns=x, values=m, aggfunc=agg).sort_index().sort_index(axis=1)
    fig, ax = (ax.figure, ax) if ax is not None else new_figure(aspect=0.8)
    with paper_style():
        vals = grid.to_numpy(dtype=float)
        im = ax.imshow(vals, origin="lower", aspect="auto", cmap=cmap, interpolation="nearest")
        ax.grid(False)
        ax.set_xticks(range(grid.shape[1]), [f"{v:g}" if isinstance(v, float) else str(v) for v in grid.columns])
        ax.set_yticks(range(grid.shape[0]), [f"{v:g}" if isinstance(v, float) else str(v) for v in grid.index])
        ax.set_xlabel(label(x))
        ax.set_ylabel(label(y))
        cb = fig.colorbar(im, ax=ax, shrink=0.9)
        cb.set_label(f"{label(m)}, {agg} over seeds")
        if annotate and vals.size <= 144:
            finite = vals[np.isfinite(vals)]
            mid = (finite.min() + finite.max()) / 2 if finite.size else 0.0
            for (r, c), v in np.ndenumerate(vals):
                if np.isfinite(v):
                    ax.text(c, r, f"{v:.3g}", ha="center", va="center", fontsize=6, color="white" if v < mid else "black")
    return fig


def box_per_method(table: pd.DataFrame, method: str, metric: str, ax=None, order: Sequence[Any] | None = None):
    """Distribution of ``metric`` over runs for each value of ``method`` (a variant or categorical key)."""
    m = metric_column(table, metric)
    _column(table, method)
    df = _ok(table)
    names = list(order) if order is not None else sorted(df[method].dropna().unique().tolist(), key=str)
    data = [df.loc[df[method] == n, m].dropna().to_numpy(dtype=float) for n in names]
    fig, ax = (ax.figure, ax) if ax is not None else new_figure()
    with paper_style():
        bp = ax.boxplot(data, widths=0.55, patch_artist=True, showfliers=True, medianprops={"color": "black", "lw": 1.0, "gid": "median"})
        for i, patch in enumerate(bp["boxes"]):
            patch.set_facecolor(PALETTE[i % len(PALETTE)])
            patch.set_alpha(0.55)
            patch.set_linewidth(0.6)
        rng = np.random.default_rng(0)  # fixed jitter: the same table gives the same picture
        for i, d in enumerate(data):
            ax.scatter(i + 1 + rng.uniform(-0.12, 0.12, len(d)), d, s=4, color="black", alpha=0.5, lw=0, zorder=3)
        ax.set_xticks(range(1, len(names) + 1), [str(n) for n in names])
        ax.set_xlabel(label(method))
        ax.set_ylabel(label(m))
        ax.grid(axis="x", visible=False)
    return fig


# ---- figures from runs ----------------------------------------------------------------------


def _curve(c: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(s [m], error [m], is_turn) from a LateralErrors, a DataFrame(s, error[, is_turn]) or a tuple."""
    if hasattr(c, "s") and hasattr(c, "error"):
        return np.asarray(c.s), np.asarray(c.error), (np.asarray(c.is_turn) if getattr(c, "is_turn", None) is not None else None)
    if isinstance(c, pd.DataFrame):
        return c["s"].to_numpy(), c["error"].to_numpy(), (c["is_turn"].to_numpy() if "is_turn" in c else None)
    s, e, *rest = c
    return np.asarray(s), np.asarray(e), (np.asarray(rest[0]) if rest else None)


def lateral_error_along_path(curves: Mapping[str, Any], ax=None, shade_turns: bool = True, width: str | float = "page"):
    """Lateral error [cm] against arc length along the desired path [m], one line per method.

    ``curves``: method → :class:`optnav.metrics.LateralErrors` (or a DataFrame with columns
    ``s``, ``error`` [m], optional ``is_turn``, or a tuple ``(s, error[, is_turn])``). The first
    curve's turns are shaded.
    """
    if not curves:
        raise ValueError("lateral_error_along_path needs at least one curve")
    own = ax is None
    fig, ax = (ax.figure, ax) if ax is not None else new_figure(width=width, aspect=0.32 if width == "page" else 0.65)
    with paper_style():
        for i, (name, c) in enumerate(curves.items()):
            s, e, turn = _curve(c)
            ax.plot(s, 100.0 * e, color=PALETTE[i % len(PALETTE)], lw=0.7, label=f"{name} (mean {100 * np.nanmean(e):.1f} cm)")
            if i == 0 and shade_turns and turn is not None and turn.any():
                edges = np.flatnonzero(np.diff(np.r_[0, turn.astype(int), 0]))
                for a, b in zip(edges[::2], edges[1::2]):
                    ax.axvspan(s[a], s[min(b, len(s)) - 1], color="0.85", lw=0, zorder=0, label="turns" if a == edges[0] else None)
        ax.set_xlabel("distance along the desired path [m]")
        ax.set_ylabel("lateral error [cm]")
        ax.set_ylim(bottom=0)
        handles, labels = ax.get_legend_handles_labels()
        order = sorted(range(len(labels)), key=lambda i: labels[i] == "turns")  # methods first
        handles, labels = [handles[i] for i in order], [labels[i] for i in order]
        if own:  # above the axes, so it never hides a peak
            fig.legend(handles, labels, loc="outside upper center", ncols=min(len(labels), 4))
        else:
            ax.legend(handles, labels, loc="upper right", ncols=min(len(labels), 4))
    return fig


def trajectories(field: Any, paths: Mapping[str, np.ndarray], route: Any = None, ax=None, plants: bool = False, width: str | float = "column"):
    """Driven paths (method → (N, 2) world xy [m]) over the field's rows and the desired route."""
    own = ax is None
    fig, ax = (ax.figure, ax) if ax is not None else new_figure(width=width, aspect=_field_aspect(field, paths))
    with paper_style():
        for i, line in enumerate(np.asarray(field.row_lines)):
            ax.plot(line[:, 0], line[:, 1], color="#6b8e23", lw=0.5, alpha=0.8, label="crop rows" if i == 0 else None)
        if plants and len(getattr(field, "plants", [])):
            ax.scatter(field.plants[:, 0], field.plants[:, 1], s=0.5, color="#2e7d32", lw=0)
        if route is not None:
            xy = np.asarray(route.xy)
            ax.plot(xy[:, 0], xy[:, 1], color="0.45", lw=0.6, ls="--", label="desired")
        for i, (name, xy) in enumerate(paths.items()):
            xy = np.asarray(xy)
            ax.plot(xy[:, 0], xy[:, 1], color=PALETTE[i % len(PALETTE)], lw=0.8, label=name)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x east [m]")
        ax.set_ylabel("y north [m]")
        ax.grid(False)
        if own:  # below the axes, outside them (constrained layout makes room)
            fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncols=min(len(paths) + 2, 4))
        else:
            ax.legend(ncols=min(len(paths) + 2, 4))
    return fig


def _field_aspect(field: Any, paths: Mapping[str, np.ndarray]) -> float:
    """Figure height / width that fits the field and the paths at equal axis scales (+ legend)."""
    pts = [np.asarray(field.row_lines).reshape(-1, 2)] + [np.asarray(p).reshape(-1, 2) for p in paths.values()]
    allp = np.vstack(pts)
    span = np.nanmax(allp, axis=0) - np.nanmin(allp, axis=0)
    return float(np.clip(span[1] / max(span[0], 1e-9) + 0.3, 0.45, 1.6))

