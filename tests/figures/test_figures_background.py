"""Figures drawn in a worker beside the run (:mod:`optnav.figures.background`)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from optnav.figures import background


def _write(path: str, text: str) -> str:
    Path(path).write_text(f"{text} {os.getpid()}")
    return path


def _fail(path: str) -> None:
    raise ValueError(f"no figure for {path}")


def test_jobs_finish_before_the_context_closes(tmp_path):
    paths = [str(tmp_path / f"f{i}.txt") for i in range(4)]
    with background.drawing():
        first = background.draw(_write, paths[0], "drawn")
        assert first.result(timeout=120) == paths[0]  # the worker's
        for p in paths[1:]:  # the rest: the worker's or, not started when the context closes, the caller's
            background.draw(_write, p, "drawn")
    assert all(Path(p).read_text().startswith("drawn") for p in paths)  # every file there when the context closed
    assert Path(paths[0]).read_text().split()[1] != str(os.getpid())


def test_outside_or_disabled_draws_now(tmp_path):
    p = str(tmp_path / "now.txt")
    assert background.draw(_write, p, "now") == p and Path(p).read_text() == f"now {os.getpid()}"
    with background.drawing(enabled=False):
        assert background.draw(_write, p, "off") == p and Path(p).read_text() == f"off {os.getpid()}"


def test_a_failing_figure_fails_the_run(tmp_path):
    with pytest.raises(ValueError, match="no figure for"):
        with background.drawing():
            background.draw(_fail, str(tmp_path / "x"))
    assert background._state["pool"] is None  # closed: the next run starts clean


def test_a_daemonic_worker_draws_in_process(tmp_path, monkeypatch):
    """A sweep or pool worker (daemonic) may start no process: its figures are drawn where it runs."""
    from types import SimpleNamespace

    monkeypatch.setattr(background.multiprocessing, "current_process", lambda: SimpleNamespace(daemon=True))
    p = str(tmp_path / "d.txt")
    with background.drawing():
        assert background._state["pool"] is None
        assert background.draw(_write, p, "here") == p
    assert Path(p).read_text() == f"here {os.getpid()}"


def test_a_job_the_worker_cannot_rebuild_is_drawn_here(tmp_path):
    """A plug-in loaded from a file (no module the worker can import) in a job's arguments: drawn by the caller."""
    import importlib.util
    import sys

    src = tmp_path / "bg_plugin_mod.py"
    src.write_text("class Thing:\n    pass\n")
    spec = importlib.util.spec_from_file_location("bg_plugin_mod", src)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["bg_plugin_mod"] = mod  # importable here only (the worker's path has no tmp_path)
    spec.loader.exec_module(mod)
    p = str(tmp_path / "plugin.txt")
    with background.drawing():
        fut = background.draw(_write_with, p, mod.Thing())
        assert fut.result(timeout=120) == background.NOT_HERE  # the worker could not rebuild it ...
    assert Path(p).read_text() == f"thing {os.getpid()}"  # ... so the caller drew it


def _write_with(path: str, thing: object) -> str:
    return _write(path, type(thing).__name__.lower())
