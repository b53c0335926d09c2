"""Fixtures of the experiment tests: a short default scenario (two 8 m paths and their headland turn)."""

from __future__ import annotations

import pytest

from optnav.scenario import load_scenario

@pytest.fixture(scope="session")
def short_overrides() -> list[str]:
    return ["field.row_length=8", "route.n_paths=2"]


@pytest.fixture(scope="module")
def short_scenario(short_overrides):
    return load_scenario("default", short_overrides)
