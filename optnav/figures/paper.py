"""Figures of the GPS experiment, the paper's Figure 11: (a) trajectories, (b) lateral error along the path.

Paper style (:mod:`optnav.figures`: page width, 8 pt, Okabe–Ito colours), saved as PDF + PNG.
World frame, metres; lateral error in centimetres.
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from optnav.figures import PALETTE, new_figure, save
from optnav.metrics import lateral_errors


def plot_trajectories(results: Sequence, path=None, stem: str | Path | None = None):
    """Figure 11a: crop rows, the recorded GPS path and each trial's driven path."""
    fld = results[0].field
    rows = np.asarray(fld.row_lines)
    pts = [rows.reshape(-1, 2)] + [r.driven_xy[np.isfinite(r.driven_xy).all(axis=1)] for r in results]
    allp = np.vstack(pts)
    (xmin, ymin), (xmax, ymax) = allp.min(axis=0) - 0.5, allp.max(axis=0) + 0.5
    aspect = float(np.clip((ymax - ymin) / max(xmax - xmin, 1e-9), 0.25, 1.5))
    fig, ax = new_figure("page", aspect=aspect * 0.9 + 0.12)
    for i, line in enumerate(rows):
        ax.plot(line[:, 0], line[:, 1], color="#7a9a5a", lw=0.5, alpha=0.8, label="crop rows" if i == 0 else None)
    if path is not None:
        ax.plot(path.xy[:, 0], path.xy[:, 1], color="k", lw=0.8, ls="--", label="recorded GPS path")
    for i, r in enumerate(results):
        xy = r.driven_xy
        ax.plot(xy[:, 0], xy[:, 1], color=PALETTE[i % len(PALETTE)], lw=0.7, alpha=0.9, label=f"trial {i + 1}")
    ax.set_aspect("equal")
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_title("GPS + pure pursuit: trajectories")
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0))
    return save(fig, stem) if stem is not None else fig


def plot_lateral_error(results: Sequence, stem: str | Path | None = None):
    """Figure 11b: lateral error [cm] along the desired route (sampled every 5 cm), per trial;
    turn stretches shaded."""
    fig, ax = new_figure("page", aspect=0.32)
    route = results[0].route
    le0 = None
    for i, r in enumerate(results):
        driven = r.driven_xy[np.isfinite(r.driven_xy).all(axis=1)]
        le = lateral_errors(r.route.xy, driven, r.route.is_turn, r.route.path_index)
        le0 = le if le0 is None else le0
        mean = float(le.error.mean() * 100.0)
        ax.plot(le.s, le.error * 100.0, color=PALETTE[i % len(PALETTE)], lw=0.6, label=f"trial {i + 1} (mean {mean:.1f} cm)")
    if le0 is not None:
        turn = le0.is_turn.astype(int)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], turn, [0]])))
        for k, (a, b) in enumerate(zip(edges[::2], edges[1::2])):
            ax.axvspan(le0.s[a], le0.s[min(b, len(le0.s) - 1)], color="0.85", lw=0, zorder=0, label="turns" if k == 0 else None)
    ax.set_xlim(0.0, float(np.asarray(route.s)[-1] - np.asarray(route.s)[0]))
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("distance along the desired path [m]")
    ax.set_ylabel("lateral error [cm]")
    ax.set_title("GPS + pure pursuit: lateral error along the path")
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0))
    return save(fig, stem) if stem is not None else fig
