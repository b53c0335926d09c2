"""The commands of docs/guide/ros.md and docs/guide/rl.md, run as a user types them (in a fresh
folder; ``optnav`` and ``python examples/…`` resolved to this checkout). Lines marked
``# long`` are the full recipes and are not run here."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from repo_paths import ROOT

BLOCK = re.compile(r"```bash\n(.*?)```", re.S)


def commands(page: str) -> list[str]:
    text = (ROOT / "docs" / "guide" / page).read_text()
    out = []
    for block in BLOCK.findall(text):
        for line in block.splitlines():
            line = line.strip()
            if not line or line.startswith("pip ") or "# long" in line:
                continue
            out.append(line.split("  #")[0].strip())
    return out


def _run(cmd: str, cwd: Path) -> subprocess.CompletedProcess:
    argv = shlex.split(cmd)
    if argv[0] == "nice":
        argv = argv[1:]
    if argv[0] == "optnav":
        argv = [sys.executable, "-m", "optnav.cli", *argv[1:]]
    elif argv[0] == "python":
        argv = [sys.executable, str(ROOT / argv[1]), *argv[2:]]
    return subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=900)


def test_the_guides_show_their_commands():
    ros, rl = commands("ros.md"), commands("rl.md")
    assert [c.split()[1] for c in ros] == ["run", "export", "export", "import-recording", "run"]
    assert any(c.startswith("optnav bench env --json") for c in rl)
    assert any("examples/train_ppo.py" in c for c in rl)


def test_ros_guide_commands_run(tmp_path):
    pytest.importorskip("rosbags")
    for cmd in commands("ros.md"):
        res = _run(cmd, tmp_path)
        assert res.returncode == 0, f"{cmd}\n{res.stderr[-2000:]}"
    assert (tmp_path / "runs" / "hybrid_trial_1.mcap").stat().st_size > 10_000
    assert (tmp_path / "runs" / "gps" / "metrics.json").is_file()
    assert not (tmp_path / "runs" / "gps" / "recording").exists()  # it followed the imported recording


def test_rl_guide_commands_run(tmp_path):
    pytest.importorskip("stable_baselines3")
    for cmd in commands("rl.md"):
        res = _run(cmd, tmp_path)
        assert res.returncode == 0, f"{cmd}\n{res.stderr[-2000:]}"
    assert (tmp_path / "runs" / "ppo-smoke" / "learning_curve.png").is_file()
    assert (tmp_path / "runs" / "ppo-smoke" / "evaluation.json").is_file()
