"""The command line as the tests drive it: ``optnav ARGS`` in a fresh interpreter or in this process,
the one-line error a bad input must give, and a folder's contents to show that nothing already written changed."""

from __future__ import annotations

import hashlib
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from optnav.cli import main

# a short run of the default scenario: one 5 m row, no plots
SHORT = ["--no-progress", "--set", "field.row_length=5", "--set", "route.n_paths=1", "--set", "experiment.plots=false"]


def optnav_subprocess(*args: str, env: dict[str, str] | None = None, cwd: Path | None = None, timeout: float = 900,
                      check: bool = False) -> subprocess.CompletedProcess:
    """``optnav args`` in a fresh interpreter, as a user types it (stdout and stderr as text)."""
    return subprocess.run([sys.executable, "-m", "optnav.cli", *args], capture_output=True, text=True, env=env, cwd=cwd,
                          timeout=timeout, check=check)


def in_process(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str]:
    """Run ``optnav args`` here, expecting it to exit: (exit code, stderr)."""
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    return exc.value.code, capsys.readouterr().err


def assert_one_line_error(code: int, err: str, needle: str) -> str:
    """Exit code 2 and one line ``optnav: error: …`` holding ``needle``, no traceback: that line."""
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("optnav: error: ") and needle in lines[0], lines[0]
    return lines[0]


def one_line(capsys: pytest.CaptureFixture[str], args: list[str], needle: str) -> str:
    """``optnav args`` in this process refuses in one line holding ``needle``: that line."""
    return assert_one_line_error(*in_process(capsys, *args), needle)


def snapshot(folder: Path) -> dict[str, tuple[str, int]]:
    """Every file under ``folder`` (hidden ones too): relative path → (SHA-256 of its bytes, mode)."""
    return {str(p.relative_to(folder)): (hashlib.sha256(p.read_bytes()).hexdigest(), stat.S_IMODE(p.stat().st_mode))
            for p in sorted(folder.rglob("*")) if p.is_file()}
