"""Writing run artefacts: the per-tick log as Parquet, JSON files, all written atomically.

Every writer goes through a temporary file in the target directory and ``os.replace``, so
an interrupted run never leaves a half-written file in place of a good one.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import numpy as np


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success it replaces ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f"{path.suffix}.tmp")
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    finally:
        tmp_path.unlink(missing_ok=True)


def _jsonable(v: Any) -> Any:
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.bool_, bool)):
        return bool(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None  # JSON has no NaN
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    return v


def write_json(path: str | Path, data: dict[str, Any]) -> Path:
    """Write ``data`` as sorted, indented JSON (NaN/inf → null), atomically."""
    text = json.dumps(_jsonable(data), indent=2, sort_keys=True) + "\n"
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_log_parquet(path: str | Path, log, events=None, metadata: dict[str, Any] | None = None) -> Path:
    """Write the per-tick log DataFrame to Parquet; events and metadata go in the file's metadata.

    Read back with ``pandas.read_parquet(path)``; ``read_log_metadata(path)`` gives the extras.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(log, preserve_index=False)
    meta = dict(table.schema.metadata or {})
    extra = {"events": [[float(t), str(e)] for t, e in (events or [])], **(metadata or {})}
    meta[b"optnav"] = json.dumps(_jsonable(extra)).encode()
    table = table.replace_schema_metadata(meta)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)
    return Path(path)


def read_log_metadata(path: str | Path) -> dict[str, Any]:
    """The ``optnav`` metadata (events, scenario, …) stored in a log Parquet file."""
    import pyarrow.parquet as pq

    meta = pq.read_schema(path).metadata or {}
    raw = meta.get(b"optnav")
    return json.loads(raw) if raw else {}
