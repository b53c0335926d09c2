"""Figures of a run: the field, the desired route and the driven path (matplotlib, no pyplot state).

Other modules add their own plots (lateral error along the path, comparisons); this one
draws the top-down map every run writes. World frame, metres.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _figure(figsize):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def draw_field(ax, field, plants: bool = True) -> None:
    """Row centrelines and (optionally) plants of ``field`` on ``ax``."""
    rows = np.asarray(field.row_lines)
    for i, line in enumerate(rows):
        ax.plot(line[:, 0], line[:, 1], color="#7a9a5a", lw=0.6, alpha=0.7, label="crop rows" if i == 0 else None)
    if plants and len(field.plants):
        ax.scatter(field.plants[:, 0], field.plants[:, 1], s=1.0, color="#2e7d32", lw=0, alpha=0.6)


def draw_route(ax, route) -> None:
    """Desired route: rows solid blue, turns dashed orange."""
    xy = np.asarray(route.xy)
    turn = np.asarray(route.is_turn, bool)
    row_xy = np.where(~turn[:, None], xy, np.nan)
    turn_xy = np.where(turn[:, None], xy, np.nan)
    ax.plot(row_xy[:, 0], row_xy[:, 1], color="#1565c0", lw=1.0, label="desired (rows)")
    ax.plot(turn_xy[:, 0], turn_xy[:, 1], color="#ef6c00", lw=1.0, ls="--", label="desired (turns)")
    ax.plot(*xy[0], marker="o", color="#1565c0", ms=5, ls="none", label="start")


def plot_run(result, path: str | Path | None = None, title: str | None = None):
    """Field, route and driven path of an :class:`~optnav.experiments.episode.EpisodeResult`.

    With ``path`` (``.png``), also writes ``.pdf`` beside it (atomically) and returns the paths;
    otherwise returns the Figure.
    """
    fld, route = result.field, result.route
    driven = result.driven_xy
    pts = np.vstack([np.asarray(fld.row_lines).reshape(-1, 2), np.asarray(route.xy), driven[np.isfinite(driven).all(axis=1)]])
    (xmin, ymin), (xmax, ymax) = pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5
    aspect = (ymax - ymin) / max(xmax - xmin, 1e-9)
    width = 10.0
    fig = _figure((width, float(np.clip(width * aspect * 0.8 + 1.0, 2.5, 14.0))))
    ax = fig.add_subplot()
    draw_field(ax, fld, plants=len(fld.plants) < 200_000)
    draw_route(ax, route)
    ax.plot(driven[:, 0], driven[:, 1], color="#c62828", lw=0.9, label="driven")
    contacted = getattr(result, "extras", {}).get("contacted_plants")
    if contacted is not None and len(contacted):
        pts = np.asarray(fld.plants)[np.asarray(contacted, int)]
        ax.scatter(pts[:, 0], pts[:, 1], s=18, marker="x", color="k", lw=0.8, label="crop contacts")
    ax.set_aspect("equal")
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    m = result.metrics
    mean = m.get("lateral_error_mean_cm")
    sub = f"mean lateral error {mean:.1f} cm" if mean is not None else ""
    sub += f", crop contacts {m.get('crop_contacts', 0)}"
    ax.set_title(title or f"{result.scenario.name}: {m.get('controller', '')} — {sub}", fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8, frameon=False)
    if path is None:
        return fig
    return save_figure(fig, path)


def save_figure(fig, path: str | Path, formats: tuple[str, ...] = ("png", "pdf")) -> list[Path]:
    """Save ``fig`` as ``path`` with each suffix in ``formats`` (atomic per file)."""
    from optnav.files import atomic_path

    base = Path(path).with_suffix("")
    out = []
    for fmt in formats:
        target = base.with_suffix(f".{fmt}")
        with atomic_path(target) as tmp:
            fig.savefig(tmp, format=fmt, dpi=150, bbox_inches="tight")
        out.append(target)
    return out
