"""The results table of a sweep folder: one row per run, streamed as parts, consolidated.

Layout of ``DIR``: each finished run's row is its own Parquet part ``DIR/runs/<run_id>.parquet``
(written atomically, so a part is whole or absent); :func:`consolidate` gathers the parts into
``DIR/results.parquet``. A row holds the meta columns (:data:`META_COLUMNS`; ``trial`` only in a
tuning study's table), every swept value
under its dotted key, and every scalar metric as ``metric.<dotted key>``
(:func:`flatten_metrics`; completion keys of rows written before they had one meaning are read
in it, :func:`optnav.experiments.completion.migrate_table`). ``seed`` is the run's scenario seed (trial i of a run drives with
seed + i; each trial's own seed is in its ``metrics.json``, not in the table).
:func:`tidy` gives the table with query-friendly names (``lateral_error_mean_cm``,
``pure_pursuit_lookahead``).

Reading never deletes: a file in ``runs/`` that is not a readable part of one run (a stray
Parquet file, a damaged part, anything else) is reported with a warning line and skipped;
the sweep then runs that point again and its new part replaces a damaged one.
:func:`load_results` (what ``optnav plot`` reads) writes nothing either.
"""

from __future__ import annotations

import io
import json
import logging
import math
import time
import warnings
from pathlib import Path
from typing import Any, Iterable, Mapping

import pandas as pd

from optnav.experiments.completion import migrate_table
from optnav.files import atomic_path
from optnav.metrics import METRIC_PREFIX
from optnav.provenance import code_version
from optnav.sweep.design import RunSpec

RUNS_DIR = "runs"
RESULTS_FILE = "results.parquet"
META_COLUMNS = ["run_id", "index", "trial", "variant", "seed", "status", "error", "wall_s", "worker", "finished_at", "code_version", "scenario_digest"]
PART_COLUMNS = ("run_id", "status", "finished_at")  # what every part written by write_part holds

log = logging.getLogger(__name__)


NOT_METRICS = frozenset({"seed", "code_version", "scenario_hash"})
"""Keys of a metrics.json that are no metric column: the table's own ``seed`` (the run's
scenario seed) and ``code_version`` say it once; a trial's seed (seed + i) is in its metrics.json."""


def flatten_metrics(metrics: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Scalar metrics as flat ``a.b`` keys; lists (e.g. per-trial entries) and the keys in
    :data:`NOT_METRICS` (at any depth) are left out."""
    out: dict[str, Any] = {}
    for k, v in metrics.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if str(k) in NOT_METRICS:
            continue
        if isinstance(v, Mapping):
            out.update(flatten_metrics(v, key))
        elif isinstance(v, bool) or v is None or isinstance(v, str):
            out[key] = v
        elif isinstance(v, (int, float)):
            out[key] = float(v) if isinstance(v, float) else int(v)
        elif hasattr(v, "item") and getattr(v, "ndim", 1) == 0:  # numpy scalar
            out[key] = v.item()
    return out


def query_name(column: str) -> str:
    """A column's query-friendly name: ``metric.`` dropped, every other dot an underscore
    (``metric.lateral_error_mean_cm`` → ``lateral_error_mean_cm``, ``pure_pursuit.lookahead`` →
    ``pure_pursuit_lookahead``, ``metric.nmpc.crop_contacts`` → ``nmpc_crop_contacts``)."""
    name = column[len(METRIC_PREFIX) :] if column.startswith(METRIC_PREFIX) else column
    return name.replace(".", "_")


def tidy(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` with :func:`query_name` column names, for ``DataFrame.query``, attribute access,
    SQL and R: ``tidy(t).query("pure_pursuit_lookahead > 1 and lateral_error_mean_cm < 3")``.

    The file keeps the dotted names (they are the scenario's keys, as ``--set`` and sweep files
    write them). Two columns that would share a name are refused (ValueError naming both).
    """
    names = [query_name(str(c)) for c in table.columns]
    seen: dict[str, str] = {}
    for col, name in zip(table.columns, names):
        if name in seen:
            raise ValueError(f"columns '{seen[name]}' and '{col}' would both be named '{name}'")
        seen[name] = str(col)
    return table.set_axis(names, axis=1)


def _cell(v: Any) -> Any:
    """A value Parquet can hold in a column (lists and dicts as JSON text)."""
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v, sort_keys=True, default=str)
    return v


def row_for(spec: RunSpec, result: Mapping[str, Any]) -> dict[str, Any]:
    """The full table row: meta columns, swept values (by dotted key), seed, metrics."""
    row = {
        "run_id": spec.run_id,
        "index": spec.index,
        "variant": spec.variant,
        "seed": spec.seed,
        "status": result.get("status", "failed"),
        "error": result.get("error"),
        "wall_s": float(result.get("wall_s", math.nan)),
        "worker": result.get("worker"),
        "finished_at": time.time(),
        "code_version": code_version(),
        "scenario_digest": spec.scenario_digest,
    }
    if spec.trial is not None:  # a tuning candidate's run (optnav.sweep.tune)
        row["trial"] = spec.trial
    row.update({k: _cell(v) for k, v in spec.values.items()})
    row.update({k: _cell(v) for k, v in result.items() if k.startswith(METRIC_PREFIX)})
    return row


def write_part(runs_dir: Path, row: Mapping[str, Any]) -> Path:
    """Write one run's row to ``runs_dir/<run_id>.parquet`` atomically."""
    final = runs_dir / f"{row['run_id']}.parquet"
    with atomic_path(final) as tmp:
        pd.DataFrame([dict(row)]).to_parquet(tmp, index=False)
    return final


def _clean_column(col: pd.Series) -> pd.Series:
    """Object columns of mixed types: numbers become float, anything else text (Parquet needs one type)."""
    if col.dtype != object:
        return col
    kinds = {type(v) for v in col.dropna()}
    if len(kinds) <= 1:
        return col
    if kinds <= {int, float}:
        return col.astype(float)
    return col.map(lambda v: None if v is None or (isinstance(v, float) and math.isnan(v)) else str(v))


def _part_problem(path: Path) -> tuple[pd.DataFrame | None, str | None]:
    """``(row, None)`` for a part written by :func:`write_part`, else ``(None, why not)``."""
    if not path.is_file() or path.suffix != ".parquet":
        return None, "not a run part (expected <run_id>.parquet)"
    try:
        df = pd.read_parquet(path)
    except Exception as exc:  # pyarrow raises several types for a damaged file
        return None, f"not readable as Parquet ({type(exc).__name__}); the run counts as not done"
    missing = [c for c in PART_COLUMNS if c not in df.columns]
    if missing:
        return None, f"not a run part (no column {', '.join(missing)})"
    if len(df) != 1 or str(df["run_id"].iloc[0]) != path.stem:
        return None, f"not a run part (holds {len(df)} row(s), run_id {df['run_id'].iloc[0] if len(df) else None!r})"
    return df, None


def read_parts(runs_dir: Path, report: bool = True) -> pd.DataFrame:
    """All finished runs in ``runs_dir`` (one row per run_id; a rerun's newer part wins).

    Files that are not a readable part are skipped and, with ``report``, each gets a warning
    line (logger ``optnav.sweep.table``); nothing is deleted. Hidden ``.*.tmp`` files are
    writes in progress (or left by a kill) and are passed over silently.
    """
    files = sorted(runs_dir.iterdir()) if runs_dir.is_dir() else []
    frames = []
    for f in files:
        if f.name.startswith(".") and f.name.endswith(".tmp"):
            continue
        df, why = _part_problem(f)
        if df is None:
            if report:
                log.warning("optnav: warning: skipped '%s': %s", f, why)
            continue
        frames.append(df)
    if not frames:
        return pd.DataFrame(columns=META_COLUMNS)
    with warnings.catch_warnings():  # all-NA columns (e.g. error of an ok run) are fine to concat
        warnings.simplefilter("ignore", FutureWarning)
        df = pd.concat(frames, ignore_index=True, sort=False)
    df = df.sort_values("finished_at").drop_duplicates("run_id", keep="last")
    return migrate_table(df)  # rows written before "completed" had one meaning, read in it (the parts stay as written)


def _assemble(df: pd.DataFrame, specs: Iterable[RunSpec] | None) -> pd.DataFrame:
    """The parts as the table: design order; columns meta, swept keys, metrics (sorted)."""
    if specs is not None and len(df):
        order = {s.run_id: s.index for s in specs}
        df["index"] = df["run_id"].map(order).fillna(df["index"]).astype(int)
    df = df.sort_values(["index", "run_id"]).reset_index(drop=True) if len(df) else df
    metrics = sorted(c for c in df.columns if c.startswith(METRIC_PREFIX))
    others = [c for c in df.columns if c not in META_COLUMNS and c not in metrics]
    df = df[[c for c in META_COLUMNS if c in df.columns] + others + metrics]
    return df.apply(_clean_column)


def consolidate(out_dir: Path, specs: Iterable[RunSpec] | None = None, report: bool = True) -> pd.DataFrame:
    """Rebuild ``out_dir/results.parquet`` from the part files (atomically); returns the table.

    Rows are in design order; columns: meta, swept keys, metrics (``metric.*``, sorted).
    ``report``: warn about files in ``runs/`` that are skipped (:func:`read_parts`).
    """
    out_dir = Path(out_dir)
    df = _assemble(read_parts(out_dir / RUNS_DIR, report), specs)
    with atomic_path(out_dir / RESULTS_FILE) as tmp:
        df.to_parquet(tmp, index=False)
    return pd.read_parquet(out_dir / RESULTS_FILE)  # the table exactly as a reader will see it


def _in_memory(df: pd.DataFrame) -> pd.DataFrame:
    """``df`` through Parquet without touching the disk: the table as :func:`consolidate` gives it."""
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    buf.seek(0)
    return pd.read_parquet(buf)


def load_results(out_dir: str | Path) -> pd.DataFrame:
    """The consolidated table of a sweep folder, read only (nothing in the folder is written).

    ``results.parquet`` when it is newer than every part; else (or if it cannot be read) the
    table is rebuilt from the parts in memory, as :func:`consolidate` would write it.
    """
    out_dir = Path(out_dir)
    res = out_dir / RESULTS_FILE
    runs = out_dir / RUNS_DIR
    parts = list(runs.glob("*.parquet")) if runs.is_dir() else []
    if not parts and not res.exists():
        raise FileNotFoundError(f"'{out_dir}' holds no sweep results ({RESULTS_FILE} or {RUNS_DIR}/)")
    if res.exists() and not any(p.stat().st_mtime > res.stat().st_mtime for p in parts):
        try:
            table = pd.read_parquet(res)
        except Exception as exc:  # damaged outside the engine: the parts still hold every run
            log.warning("optnav: warning: '%s' is unreadable (%s); rebuilt from %s/", res, type(exc).__name__, RUNS_DIR)
        else:
            return migrate_table(table)  # a table consolidated before "completed" had one meaning
    return _in_memory(_assemble(read_parts(runs), None))
