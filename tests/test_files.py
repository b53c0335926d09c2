"""The one atomic writer and the JSON format every artefact goes through."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from optnav.files import atomic_path, jsonable, write_json, write_text


def test_a_failed_write_keeps_the_old_file_and_leaves_no_temp(tmp_path):
    p = tmp_path / "sub" / "a.json"
    write_text(p, "old\n")  # creates the missing folder
    with pytest.raises(RuntimeError):
        with atomic_path(p) as tmp:
            assert tmp.parent == p.parent and tmp.name.startswith(".a.") and tmp.name.endswith(".json.tmp")
            tmp.write_text("half a fi")
            raise RuntimeError("killed mid-write")
    assert p.read_text() == "old\n"
    assert [q.name for q in p.parent.iterdir()] == ["a.json"]


def test_write_json_is_sorted_indented_and_has_no_nan(tmp_path):
    p = write_json(tmp_path / "m.json", {"b": np.float64(math.nan), "a": (np.int64(3), np.bool_(True)), 1: np.arange(2)})
    assert p.read_text() == '{\n  "1": [\n    0,\n    1\n  ],\n  "a": [\n    3,\n    true\n  ],\n  "b": null\n}\n'
    assert json.loads(p.read_text()) == jsonable({"b": math.inf, "a": [3, True], "1": [0, 1]})


def test_markdown_tables_are_written_by_one_writer():
    """Issue 30: the table writer lives once (``optnav.files.markdown_table``: missing values as "—");
    no other module of optnav/ calls pandas' ``to_markdown`` itself."""
    from pathlib import Path

    import optnav

    root = Path(optnav.__file__).parent
    callers = sorted(str(p.relative_to(root)) for p in root.rglob("*.py") if ".to_markdown(" in p.read_text(encoding="utf-8"))
    assert callers == ["files.py"], callers
