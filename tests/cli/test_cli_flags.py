"""The command line's global flags and its first line of defence: ``-q`` / ``-v`` before or after
the sub-command, and a clear message when the package is shadowed by a folder named optnav."""

from __future__ import annotations

import logging
import os
import subprocess
import sys

import pytest

from optnav.cli import build_parser, verbosity_level
from repo_paths import ROOT


@pytest.mark.parametrize(
    "argv,quiet,verbose",
    [
        (["-q", "run", "default"], 1, 0),
        (["run", "default", "-q"], 1, 0),
        (["run", "-qq", "default"], 2, 0),
        (["-v", "scenarios"], 0, 1),
        (["scenarios", "-v"], 0, 1),
        (["sweep", "x.toml", "--out", "o", "-q"], 1, 0),
        (["perception", "eval", "-q"], 1, 0),
        (["run", "default"], 0, 0),
    ],
)
def test_verbosity_flags_before_or_after_the_subcommand(argv, quiet, verbose):
    args = build_parser().parse_args(argv)
    assert (args.log_quiet, args.log_verbose) == (quiet, verbose)


def test_a_subcommands_own_quiet_keeps_its_long_name():
    """``perception dataset --quiet`` is the sub-command's own switch; ``-q`` there is the global one."""
    args = build_parser().parse_args(["perception", "dataset", "--out", "o", "--n", "1", "--quiet"])
    assert args.quiet is True and args.log_quiet == 0
    args = build_parser().parse_args(["perception", "dataset", "--out", "o", "--n", "1", "-q"])
    assert args.log_quiet == 1


def test_quiet_after_the_subcommand_silences_the_status_lines():
    assert verbosity_level(0, build_parser().parse_args(["run", "default", "-q"]).log_quiet) == logging.WARNING


def test_a_folder_named_optnav_above_the_package_is_named_in_the_error(tmp_path):
    """Python started above a checkout named ``optnav`` imports that folder as a namespace
    package; the first import that needs the real package says so in one line."""
    (tmp_path / "optnav").symlink_to(ROOT, target_is_directory=True)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, "-c", "import optnav.provenance"], cwd=tmp_path, capture_output=True, text=True, env=env)
    assert proc.returncode != 0
    last = proc.stderr.strip().splitlines()[-1]
    assert "'optnav' is shadowed by the folder" in last and str(tmp_path / "optnav") in last, proc.stderr
    ok = subprocess.run([sys.executable, "-c", "import optnav.provenance"], cwd=ROOT, capture_output=True, text=True, env=env)
    assert ok.returncode == 0, ok.stderr
