"""Fixtures of the command-line tests: one finished run whose files a later command must not touch."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from cli_runs import SHORT, snapshot
from optnav.cli import main


@pytest.fixture(scope="session")
def earlier_run(tmp_path_factory) -> Path:
    """A finished two-trial run (trial_0/, trial_1/ and the mean metrics.json): the results to protect."""
    out = tmp_path_factory.mktemp("earlier") / "run"
    assert main(["run", "default", "--out", str(out), *SHORT, "--set", "experiment.trials=2"]) == 0
    assert {"metrics.json", "trial_0", "trial_1"} <= {p.name for p in out.iterdir()}
    return out


@pytest.fixture
def earlier(earlier_run, tmp_path) -> tuple[Path, dict]:
    """A copy of the earlier run in a fresh folder, and its :func:`snapshot`."""
    out = tmp_path / "run"
    shutil.copytree(earlier_run, out)
    return out, snapshot(out)
