"""The same rough-ground world built on both physics backends (``physics.backend`` python | numba), for the
tests that hold the compiled world to the reference one step for step."""

from __future__ import annotations

from optnav.scenario import load_scenario
from optnav.sim2d.field import generate_field
from optnav.sim2d.terrain import Terrain
from optnav.sim2d.world import World

# rough ground, gullies, side slopes, loose soil, a linkage with play
ROUGH = ["terrain.roughness=1.0", "terrain.side_slope_sigma_deg=3.0", "terrain.loose_soil_fraction=0.3",
         "terrain.bumps_per_m2=0.2", "physics.steer_backlash_deg=2.0", "physics.steer_offset_deg=0.7",
         "field.n_plots=1", "field.row_length=12.0", "route.n_paths=2"]


def backend_worlds(overrides: list[str]) -> list[World]:
    """[python world, numba world] on one field (seed 3) and terrain (seed 5), reset to the same pose."""
    sc = load_scenario("default", overrides)
    fld = generate_field(sc.field, 3)
    ter = Terrain(sc.terrain, fld.bounds, 5, getattr(fld, "row_direction", (1.0, 0.0)))
    out = []
    for backend in ("python", "numba"):
        s2 = sc.model_copy(update={"physics": sc.physics.model_copy(update={"backend": backend})})
        w = World(s2, fld, 5, terrain=ter)
        w.reset(pose=(-1.0, 0.485, 0.02), speed=0.3)
        out.append(w)
    return out
