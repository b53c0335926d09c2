"""Where things are, for every test and helper: the checkout, the test tree, this helpers folder
(on ``sys.path`` through pyproject's ``[tool.pytest.ini_options] pythonpath``), the golden files
and the shared CRDLD images beside the checkout (never copied into it)."""

from __future__ import annotations

import os
from pathlib import Path

HELPERS = Path(__file__).resolve().parent
TESTS = HELPERS.parent
ROOT = TESTS.parent
GOLDEN = TESTS / "golden"
CRDLD = ROOT.parent / "shared" / "data" / "crdld"

# a sweep's worker process or a subprocess imports a helper (the toy run functions of
# ``sweep_toys``) by name, and this checkout's optnav: both go first on its PYTHONPATH
PYTHONPATH = os.pathsep.join([str(HELPERS), str(ROOT)])


def helpers_env(**extra: str) -> dict[str, str]:
    """``os.environ`` with :data:`PYTHONPATH` first on ``PYTHONPATH`` (and ``extra`` set), for a subprocess."""
    inherited = os.environ.get("PYTHONPATH", "")
    return {**os.environ, **extra, "PYTHONPATH": os.pathsep.join(p for p in (PYTHONPATH, inherited) if p)}
