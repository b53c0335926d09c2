"""Trajectory metrics of the paper (§2.5): lateral distance from the desired to the driven path.

The desired path is sampled every ``spacing`` = 0.05 m of arc length; at each sample the
lateral error is the Euclidean distance to the driven path taken as a polyline (distance to
the nearest segment, not the nearest logged vertex: :meth:`optnav.geometry.Polyline.distance`).
Samples inherit the route's row/turn label so the paper's rows-vs-turns split falls out of
the same array.

All inputs and outputs here are SI (metres); :func:`trajectory_metrics` reports centimetres
in keys ending ``_cm`` (the edge). Functions take plain arrays so studies can reuse them
on recorded (real) trajectories.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from pydantic import Field

from optnav.config import Section
from optnav.geometry import Polyline, arc_length

METRIC_PREFIX = "metric."
"""The prefix of a metric's column in a sweep or study table (``metric.lateral_error_mean_cm``):
defined here, below both the sweep engine that writes the tables and the figures that read them."""

SAMPLE_SPACING = 0.05  # [m] the paper's sampling of the desired path


def fmt_value(v: Any, spec: str = ".2f", missing: str = "–") -> str:
    """A metric value for a table cell or a log line: a float with ``spec``, None or a non-finite
    float as ``missing``, anything else as ``str``."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return missing
    return format(v, spec) if isinstance(v, float) else str(v)
COVERAGE_TOLERANCE = 0.40  # [m] a desired sample counts as driven when within this distance
END_TOLERANCE = 0.50  # [m] the route end counts as reached when the driven path comes this close
COVERAGE_FRACTION = 0.98  # coverage needed (with the end reached) for route_covered (an accuracy threshold)


def path_length(xy: np.ndarray) -> float:
    """Length of a polyline (N, 2) [m]."""
    xy = np.asarray(xy, dtype=float)
    if len(xy) < 2:
        return 0.0
    return float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))


def resample_path(xy: np.ndarray, spacing: float = SAMPLE_SPACING) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points every ``spacing`` metres of arc length along polyline ``xy`` (N, 2).

    Returns ``(samples (K, 2), s (K,), src (K,))`` where ``src`` is the index of the input
    vertex that starts the segment holding each sample (for carrying labels over). The
    last vertex is always included.
    """
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) == 0:
        raise ValueError(f"path must be an (N, 2) array with N >= 1, got shape {xy.shape}")
    if not spacing > 0:
        raise ValueError(f"spacing must be > 0 m, got {spacing}")
    s_in = arc_length(xy)
    total = s_in[-1]
    s = np.arange(0.0, total, spacing)
    if len(s) == 0 or total - s[-1] > 1e-9:
        s = np.append(s, total)
    samples = np.column_stack([np.interp(s, s_in, xy[:, 0]), np.interp(s, s_in, xy[:, 1])])
    src = np.clip(np.searchsorted(s_in, s, side="right") - 1, 0, len(xy) - 1)
    return samples, s, src


@dataclass(frozen=True)
class LateralErrors:
    """Lateral error of the driven path at each sample of the desired path."""

    xy: np.ndarray  # (K, 2) desired-path samples [m]
    s: np.ndarray  # (K,) arc length along the desired path [m]
    error: np.ndarray  # (K,) distance to the driven path [m]
    is_turn: np.ndarray  # (K,) bool, label of the desired path at the sample
    path_index: np.ndarray  # (K,) int, row path of the sample (-1 in turns)


def lateral_errors(
    desired_xy: np.ndarray,
    driven_xy: np.ndarray,
    is_turn: np.ndarray | None = None,
    path_index: np.ndarray | None = None,
    spacing: float = SAMPLE_SPACING,
) -> LateralErrors:
    """Sample ``desired_xy`` (N, 2) every ``spacing`` m and measure the distance to ``driven_xy``.

    ``is_turn`` / ``path_index`` (N,) are per-vertex labels of the desired path (the route's);
    each sample takes the label of the desired-path segment it lies on.
    """
    desired_xy = np.asarray(desired_xy, dtype=float)
    samples, s, src = resample_path(desired_xy, spacing)
    err = Polyline(driven_xy).distance(samples)
    turn = np.zeros(len(s), bool) if is_turn is None else np.asarray(is_turn, bool)[src]
    pidx = np.full(len(s), -1, int) if path_index is None else np.asarray(path_index, int)[src]
    return LateralErrors(xy=samples, s=s, error=err, is_turn=turn, path_index=pidx)


def _stats_cm(e: np.ndarray) -> tuple[float | None, float | None]:
    if len(e) == 0:
        return None, None
    return float(np.mean(e) * 100.0), float(np.max(e) * 100.0)


def trajectory_metrics(
    desired_xy: np.ndarray,
    driven_xy: np.ndarray,
    is_turn: np.ndarray | None = None,
    path_index: np.ndarray | None = None,
    spacing: float = SAMPLE_SPACING,
    coverage_tolerance: float = COVERAGE_TOLERANCE,
    end_tolerance: float = END_TOLERANCE,
    crop_contacts: int | None = None,
) -> dict[str, Any]:
    """The paper's trajectory metrics as a flat dict (JSON-ready; ``None`` where undefined).

    Keys: ``lateral_error_{mean,max,rms,p95}_cm`` overall, ``lateral_error_rows_{mean,max}_cm``,
    ``lateral_error_turns_{mean,max}_cm``, ``route_coverage`` (fraction of desired samples
    within ``coverage_tolerance`` m of the driven path), ``route_end_reached`` (driven path
    within ``end_tolerance`` m of the desired end), ``route_covered`` (end reached and
    coverage ≥ 98 %: a threshold on the error, not completion — ``route_completed``, the route
    driven to its end, needs the stop reason and is the episode's:
    :mod:`optnav.experiments.completion`), ``distance_m`` (driven), ``desired_length_m``, ``crop_contacts``.
    """
    driven_xy = np.asarray(driven_xy, dtype=float)
    desired_xy = np.asarray(desired_xy, dtype=float)
    le = lateral_errors(desired_xy, driven_xy, is_turn, path_index, spacing)
    e = le.error
    mean, mx = _stats_cm(e)
    rows_mean, rows_max = _stats_cm(e[~le.is_turn])
    turns_mean, turns_max = _stats_cm(e[le.is_turn])
    coverage = float(np.mean(e <= coverage_tolerance))
    end_dist = float(Polyline(driven_xy).distance(desired_xy[-1:])[0])
    end_reached = end_dist <= end_tolerance
    out = {
        "lateral_error_mean_cm": mean,
        "lateral_error_rows_mean_cm": rows_mean,
        "lateral_error_turns_mean_cm": turns_mean,
        "lateral_error_max_cm": mx,
        "lateral_error_rows_max_cm": rows_max,
        "lateral_error_turns_max_cm": turns_max,
        "lateral_error_rms_cm": float(math.sqrt(np.mean(e**2)) * 100.0),
        "lateral_error_p95_cm": float(np.percentile(e, 95) * 100.0),
        "route_coverage": coverage,
        "route_end_reached": bool(end_reached),
        "route_covered": bool(end_reached and coverage >= COVERAGE_FRACTION),
        "distance_m": path_length(driven_xy),
        "desired_length_m": path_length(desired_xy),
        "samples": int(len(e)),
    }
    if crop_contacts is not None:
        out["crop_contacts"] = int(crop_contacts)
    return out


def rows_turns_means(error: np.ndarray, is_turn: np.ndarray, prefix: str) -> dict[str, float | None]:
    """Means [cm] of lateral errors ``error`` (K,) [m] at desired-path samples labelled ``is_turn`` (K,).

    ``{prefix}_rows_mean_cm`` / ``{prefix}_turns_mean_cm`` over the row / turn samples;
    ``{prefix}_mean_cm`` the overall *as the paper computes it*, the unweighted mean of the two
    (Mwitta & Rains 2024, §3: the hybrid's 12.1 cm = (9.5 + 14.6) / 2; the one that exists when
    the path has only rows or only turns); ``{prefix}_weighted_mean_cm`` the length-weighted mean
    over every sample (turns are ~10 % of a coverage route, so it sits near the rows' mean).
    """
    e = np.asarray(error, dtype=float) * 100.0
    turn = np.asarray(is_turn, bool)
    rows = float(e[~turn].mean()) if (~turn).any() else None
    turns = float(e[turn].mean()) if turn.any() else None
    parts = [v for v in (rows, turns) if v is not None]
    return {
        f"{prefix}_mean_cm": float(np.mean(parts)) if parts else None,
        f"{prefix}_weighted_mean_cm": float(e.mean()) if len(e) else None,
        f"{prefix}_rows_mean_cm": rows,
        f"{prefix}_turns_mean_cm": turns,
    }


def crop_damage(run_over: set[int] | np.ndarray, brushed: set[int] | np.ndarray) -> dict[str, int]:
    """Crop damage as an agronomist counts it: distinct plants, not contact events.

    ``run_over``: indices of the plants a wheel touched; ``brushed``: those the chassis touched.
    Keys: ``plants_touched`` (distinct plants touched by anything), ``plants_run_over`` (under a
    wheel: a crushed stem), ``plants_brushed`` (touched by the chassis only: bent, not run over).
    A plant first brushed and then run over counts once, as run over.
    """
    wheel = {int(k) for k in run_over}
    chassis = {int(k) for k in brushed}
    return {
        "plants_touched": len(wheel | chassis),
        "plants_run_over": len(wheel),
        "plants_brushed": len(chassis - wheel),
    }


def wait_metrics(waiting: np.ndarray, dt: float) -> dict[str, float | int]:
    """``waits`` (how many times the controller held for a lost source) and ``wait_time_s``
    (how long it held, [s]) from its per-tick ``info['waiting']`` (1 while holding; NaN and 0
    not), ticks of ``dt`` [s]."""
    w = np.nan_to_num(np.asarray(waiting, dtype=float), nan=0.0) > 0.5
    starts = int(np.count_nonzero(w[1:] & ~w[:-1]) + (1 if len(w) and w[0] else 0))
    return {"waits": starts, "wait_time_s": float(np.count_nonzero(w) * dt)}


def _mean(vals: list[int | float]) -> int | float:
    """The mean; an integer when every value is one and the mean is whole (a count stays a count)."""
    m = float(np.mean(vals))
    return int(m) if m.is_integer() and all(isinstance(v, (int, np.integer)) for v in vals) else m


def mean_over_trials(trials: list[dict[str, Any]]) -> dict[str, Any]:
    """Single-run keys holding the mean over trials.

    Numbers: the mean (None entries skipped), an integer where every trial's value is an
    integer and the mean is whole; booleans: all true; anything else: the value if every trial
    agrees, else the distinct values joined by ", ".
    """
    out: dict[str, Any] = {}
    for key in trials[0]:
        vals = [t.get(key) for t in trials]
        if all(isinstance(v, bool) for v in vals):
            out[key] = all(vals)
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            out[key] = _mean([v for v in vals if v is not None])
        elif all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)) for v in vals):
            nums = [v for v in vals if v is not None]
            out[key] = _mean(nums) if nums else None
        else:
            uniq = sorted({str(v) for v in vals})
            out[key] = uniq[0] if len(uniq) == 1 else ", ".join(uniq)
    return out


# ---- where on the robot the error is measured ---------------------------------------------

ReferencePoint = Literal["rear_axle", "front_axle", "antenna", "chassis_centre"]


class MetricsConfig(Section):
    """How a run's trajectory metrics are taken (scenario section ``metrics``)."""

    reference_point: ReferencePoint = Field(
        "rear_axle",
        description="the robot point whose driven path is compared with the route: rear_axle (midpoint; the "
        "kinematic reference pure pursuit steers), front_axle (midpoint; the point Stanley steers), antenna "
        "(vehicle.antenna_x on the body axis) or chassis_centre",
    )


def reference_offset(point: str, vehicle: Any) -> float:
    """How far ``point`` lies ahead of the rear-axle midpoint on the body x axis [m], for a
    ``vehicle`` with ``wheelbase``, ``antenna_x``, ``length`` and ``rear_overhang`` (VehicleParams)."""
    offsets = {
        "rear_axle": 0.0,
        "front_axle": float(vehicle.wheelbase),
        "antenna": float(vehicle.antenna_x),
        "chassis_centre": 0.5 * float(vehicle.length) - float(vehicle.rear_overhang),
    }
    if point not in offsets:
        raise ValueError(f"unknown reference point '{point}'; valid: {', '.join(offsets)}")
    return offsets[point]


def reference_track(xy: np.ndarray, yaw: np.ndarray, offset: float) -> np.ndarray:
    """The path (N, 2) [m] of the body point ``offset`` [m] ahead of the rear-axle midpoints
    ``xy`` (N, 2) with headings ``yaw`` (N,) [rad], world frame."""
    xy = np.asarray(xy, dtype=float)
    yaw = np.asarray(yaw, dtype=float)
    if offset == 0.0:
        return xy
    return np.asarray(xy + offset * np.column_stack([np.cos(yaw), np.sin(yaw)]))


def reference_point_metrics(
    desired_xy: np.ndarray,
    driven_xy: np.ndarray,
    driven_yaw: np.ndarray,
    offset: float,
    is_turn: np.ndarray | None = None,
    path_index: np.ndarray | None = None,
    crop_contacts: int | None = None,
) -> dict[str, Any]:
    """:func:`trajectory_metrics` of the body point ``offset`` [m] ahead of the rear-axle
    midpoints ``driven_xy`` (N, 2) with headings ``driven_yaw`` (N,) [rad].

    The robot starts with its rear axle on the route's start and the runs end with it at the
    route's end, so a point ahead of the axle (offset > 0) never passes the route's first
    ``offset`` metres and one behind it (offset < 0) never its last ``|offset|``: those desired
    samples are left out (with offset 0 nothing is), so a front-axle measure does not count the
    start as a 0.75 m error.
    """
    desired_xy = np.asarray(desired_xy, dtype=float)
    s = arc_length(desired_xy)
    keep = (s >= offset - 1e-9) if offset > 0 else (s <= s[-1] + offset + 1e-9)
    if keep.sum() < 2:
        keep[:] = True
    track = reference_track(driven_xy, driven_yaw, offset)
    return trajectory_metrics(
        desired_xy[keep], track,
        None if is_turn is None else np.asarray(is_turn)[keep],
        None if path_index is None else np.asarray(path_index)[keep],
        crop_contacts=crop_contacts,
    )
