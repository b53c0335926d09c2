"""What "completed" means, once for the project, and how a file written before says it.

**Completed** (``route_completed``): the navigator drove the route to its end. The episode
stopped because the end was reached — the end-of-route gate (:data:`ROUTE_END`), or the
navigator's own path ended (:data:`PATH_END`) with the robot's forward-only progress along the
route inside the gate's window (:attr:`~optnav.experiments.termination.EndGate.open`) — *and* the
driven path came within ``END_TOLERANCE`` of the route's end (``route_end_reached``). However far
it strayed on the way: a stuck, stopped or timed-out run is not completed, however accurate.

**Covered** (``route_covered``, :func:`optnav.metrics.trajectory_metrics`): the end reached and
≥ 98 % of the route's samples within 0.4 m of the driven path. That is a threshold on the tracking
error, this project's and not the paper's; it is reported beside, never a reason to drop a run.

A trial experiment's summary counts them as ``trials_completed`` and ``trials_covered``.

**Files written before this meaning** (sweep tables, a run's ``metrics.json``, calibration
caches) used ``route_completed`` / ``trials_completed`` for what is now *covered*, and some
carried ``trials_ran_to_end`` for what is now *completed*. :func:`migrate_table` (and
:func:`migrate_metrics` for one dict) reads them in the one meaning; the sweep table's reader
calls it, so every study sees one vocabulary. Nothing on disk is rewritten.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from optnav.experiments.termination import PATH_END, ROUTE_END

OLD_RAN_TO_END = "trials_ran_to_end"  # a key of files written before the one meaning (read by migrate_table only)


def route_completed(stop_reason: str, end_reached: bool, near_end: bool) -> bool:
    """The navigator drove the route to its end (module docstring). ``near_end``: the robot's
    forward-only progress along the route is within the end gate's window (``EndGate.open``)."""
    finished = stop_reason == ROUTE_END or (stop_reason == PATH_END and near_end)
    return bool(finished and end_reached)


def completion_counts(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """``n_trials``, ``trials_completed`` and ``trials_covered`` of a trial summary (any vintage)."""
    m = migrate_metrics(metrics)
    return {k: m.get(k) for k in ("n_trials", "trials_completed", "trials_covered")}


def completion_text(metrics: Mapping[str, Any]) -> str:
    """'C of N trials completed the route; V of N also covered ≥ 98 % of it within 0.4 m' for a run's summary."""
    c = completion_counts(metrics)
    n = c["n_trials"]
    return (f"{c['trials_completed']} of {n} trials completed the route; "
            f"{c['trials_covered']} of {n} also covered ≥ 98 % of it within 0.4 m")


def _prefixes(columns) -> list[str]:
    """The prefixes ('' , 'metric.', 'metric.nmpc.', …) under which a completion key sits."""
    out = set()
    for c in map(str, columns):
        for key in ("route_completed", "trials_completed", OLD_RAN_TO_END):
            if c.endswith(key):
                out.add(c[: -len(key)])
    return sorted(out)


def _num(col: pd.Series) -> pd.Series:
    return pd.to_numeric(col, errors="coerce")


def migrate_table(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` (rows of metrics, each key under any prefix) with every row written before the one
    meaning read in it; rows written since are left as they are. A row is old when its
    ``route_covered`` / ``trials_covered`` is missing:

    * a trial summary with ``trials_ran_to_end``: completed = ``trials_ran_to_end``, covered = the
      old ``trials_completed``; ``route_completed`` (every trial) likewise;
    * a trial summary without it (older still): covered = the old ``trials_completed``, completed
      unknown (NaN);
    * one episode: covered = the old ``route_completed``; completed = stop reason the gate's
      :data:`ROUTE_END` and the end reached (a navigator's :data:`PATH_END` cannot be checked
      against the route from such a file: not counted, as those files counted it).

    ``trials_ran_to_end`` is dropped.
    """
    df = table.copy()
    for p in _prefixes(df.columns):
        ran, tc, tv = p + OLD_RAN_TO_END, p + "trials_completed", p + "trials_covered"
        rc, rv, n = p + "route_completed", p + "route_covered", p + "n_trials"
        if tc in df or ran in df:  # a trial summary
            old = df[tv].isna() if tv in df else pd.Series(True, index=df.index)
            old &= (df[tc].notna() if tc in df else False) | (df[ran].notna() if ran in df else False)
            if not old.any():
                df = df.drop(columns=[ran], errors="ignore")
                continue
            covered = _num(df[tc]) if tc in df else pd.Series(np.nan, index=df.index)
            completed = _num(df[ran]) if ran in df else pd.Series(np.nan, index=df.index)
            df[tv] = _num(df[tv]).where(~old, covered) if tv in df else covered.where(old)
            df[tc] = (_num(df[tc]) if tc in df else pd.Series(np.nan, index=df.index)).where(~old, completed)
            if rc in df:
                was = df[rc].astype(object)
                all_done = (completed >= _num(df[n])) if n in df else pd.Series(np.nan, index=df.index)
                df[rv] = (df[rv].astype(object) if rv in df else pd.Series(None, index=df.index, dtype=object)).where(~old, was)
                df[rc] = was.where(~old, all_done.where(completed.notna()).astype(object))
            df = df.drop(columns=[ran], errors="ignore")
        elif rc in df:  # one episode
            old = (df[rv].isna() if rv in df else pd.Series(True, index=df.index)) & df[rc].notna()
            if not old.any():
                continue
            stop, reached = p + "stop_reason", p + "route_end_reached"
            was = df[rc].astype(object)
            if stop in df and reached in df:
                done = (df[stop] == ROUTE_END) & df[reached].astype(object).eq(True)
                done = done.astype(object).where(df[stop].notna() & df[reached].notna(), None)
            else:
                done = pd.Series(None, index=df.index, dtype=object)
            df[rv] = (df[rv].astype(object) if rv in df else pd.Series(None, index=df.index, dtype=object)).where(~old, was)
            df[rc] = was.where(~old, done)
    return df


def _plain(v: Any) -> Any:
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return None
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and v.is_integer():
        return int(v)
    return v


def migrate_metrics(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """One metrics dict (a trial's, a summary's, a table row's) read in the one meaning (:func:`migrate_table`);
    lists and nested dicts pass through untouched."""
    flat = {k: v for k, v in metrics.items() if not isinstance(v, (list, dict, tuple))}
    if not _prefixes(flat):
        return dict(metrics)
    row = migrate_table(pd.DataFrame([flat])).iloc[0].to_dict()
    changed = {k: _plain(v) for k, v in row.items() if k in _completion_keys(row)}
    out = {k: v for k, v in metrics.items() if k not in (set(flat) - set(row))}
    out.update(changed)
    return out


def _completion_keys(row: Mapping[str, Any]) -> set[str]:
    keys = ("route_completed", "route_covered", "trials_completed", "trials_covered")
    return {k for k in row if any(str(k).endswith(s) for s in keys)}
