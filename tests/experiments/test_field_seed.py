"""One field, many trials: the ground comes from the field's seed, a trial's seed changes only noise."""

import numpy as np
import pytest

from optnav.config import ConfigError
from optnav.experiments.episode import field_seed, run_episode
from optnav.scenario import load_scenario
from optnav.sim2d import world as world_mod

SHORT = ["field.row_length=6", "route.n_paths=1", "field.n_plots=1", "sim.max_time=4", "terrain.gullies_per_100m=30"]


@pytest.fixture
def worlds(monkeypatch):
    """Every World the runner builds, kept."""
    built = []
    real = world_mod.World

    class Kept(real):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            built.append(self)

    monkeypatch.setattr(world_mod, "World", Kept)
    return built


def test_two_trials_of_one_field_see_identical_plants_and_gullies_and_other_noise(worlds):
    sc = load_scenario("default", SHORT)
    a, b = (run_episode(sc, controller="reference", seed=sc.seed + i) for i in (1, 2))
    assert np.array_equal(a.field.plants, b.field.plants) and np.array_equal(a.field.weeds, b.field.weeds)
    ta, tb = worlds[0].terrain, worlds[1].terrain
    assert len(ta.gullies) > 0 and np.array_equal(ta.gullies, tb.gullies) and np.array_equal(ta.grid, tb.grid)
    # ... and the trials differ in what differs between runs: the GPS noise
    fa, fb = a.gps_fixes[["lat", "lon"]].to_numpy(), b.gps_fixes[["lat", "lon"]].to_numpy()
    n = min(len(fa), len(fb))
    assert n > 10 and not np.allclose(fa[:n], fb[:n], rtol=0, atol=1e-9)


def test_field_seed_key_sets_the_ground_and_defaults_to_the_scenario_seed(worlds):
    sc = load_scenario("default", SHORT)
    assert field_seed(sc) == sc.seed
    other = load_scenario("default", SHORT + ["seed=7"])
    pinned = load_scenario("default", SHORT + ["seed=7", f"field.seed={sc.seed}"])
    assert field_seed(other) == 7 and field_seed(pinned) == sc.seed
    base, moved, kept = (run_episode(s, controller="reference") for s in (sc, other, pinned))
    assert not np.array_equal(base.field.plants, moved.field.plants)  # another field
    assert np.array_equal(base.field.plants, kept.field.plants)  # field.seed pins it
    assert np.array_equal(worlds[0].terrain.grid, worlds[2].terrain.grid)
    assert not np.array_equal(worlds[0].terrain.grid, worlds[1].terrain.grid)


def test_field_seed_is_validated():
    with pytest.raises(ConfigError, match="field.seed"):
        load_scenario("default", ["field.seed=-1"])
