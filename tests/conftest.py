"""Test selection: the modules below run whole episodes, experiments, sweeps, trainings or
subprocesses, and are marked ``integration`` — ``make test`` runs them, ``make test-fast`` (the
contributor loop: ``-m 'not slow and not integration'``) leaves them out. A single test elsewhere
can carry ``@pytest.mark.integration`` itself."""

from __future__ import annotations

from pathlib import Path

import os

import pytest
from hypothesis import settings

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
