"""Fixtures of the sweep and study tests: the toy run functions (``sweep_toys``) importable by
every worker process, and one Dask cluster for all the toy studies."""

from __future__ import annotations

import pytest

from repo_paths import helpers_env


@pytest.fixture(autouse=True)
def _toys_importable(helpers_on_pythonpath):
    """Every test here may start workers that import the toy run functions by name."""


@pytest.fixture(scope="session")
def cluster():
    """Scheduler address of one LocalCluster (2 worker processes) for the toy studies, passed as
    ``scheduler=`` (the path of ``--scheduler``): a cluster start per study would dominate their time."""
    from distributed import LocalCluster

    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PYTHONPATH", helpers_env()["PYTHONPATH"])  # the workers start with it
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as lc:
            yield lc.scheduler_address
