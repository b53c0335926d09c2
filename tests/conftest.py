"""The test tree mirrors optnav's packages (``tests/sim2d/`` tests ``optnav/sim2d/``; the top-level
modules' tests stand here; ``tests/studies/`` tests ``studies/``; ``tests/project/`` checks the repository
as a whole). Helpers every folder imports are modules of ``tests/helpers/`` (on ``sys.path`` through
pyproject's ``pythonpath``); fixtures shared by a folder are in its ``conftest.py``, by all, here.
Test modules are imported by their base name (pytest's default ``prepend`` mode, no ``__init__.py``:
a test folder named ``io`` must not become a package that hides the standard library's), so each
base name is used once across the tree.

Test selection: the modules below run whole episodes, experiments, sweeps, trainings or
subprocesses, and are marked ``integration`` — ``make test`` runs them, ``make test-fast`` (the
contributor loop: ``-m 'not slow and not integration'``) leaves them out. A single test elsewhere
can carry ``@pytest.mark.integration`` itself."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import settings

from repo_paths import helpers_env

# property tests draw the same examples every run (CI, reruns: same inputs, same verdict);
# HYPOTHESIS_PROFILE=explore draws new ones to hunt for counterexamples
settings.register_profile("repeatable", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))

INTEGRATION_MODULES = frozenset({
    "test_bad_input", "test_bench_sim", "test_camera_latency", "test_cli", "test_crdld", "test_ema",
    "test_envs", "test_episode", "test_error_budget", "test_error_model", "test_error_sources",
    "test_field_seed", "test_golden", "test_gps_navigation", "test_hybrid", "test_mixed_training",
    "test_mpc_tracker", "test_nmpc", "test_opencv_segmenter", "test_operator", "test_outputs",
    "test_perception_geometry", "test_plugins", "test_realism", "test_recording", "test_reference_driver",
    "test_row_lines", "test_seeds", "test_shareable_outputs", "test_sweep", "test_sweep_dask",
    "test_trials", "test_tune", "test_unet", "test_visual_navigation",
})


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    for item in items:
        if Path(str(item.fspath)).stem in INTEGRATION_MODULES:
            item.add_marker(pytest.mark.integration)


@pytest.fixture
def helpers_on_pythonpath(monkeypatch):
    """A sweep's worker processes and the subprocesses a test starts import the helpers (the toy run
    functions of ``sweep_toys``) by name: ``tests/helpers`` and the checkout first on ``PYTHONPATH``."""
    monkeypatch.setenv("PYTHONPATH", helpers_env()["PYTHONPATH"])
