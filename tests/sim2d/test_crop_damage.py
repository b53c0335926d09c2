"""Crop damage as agronomists count it: distinct plants, run over by a wheel or brushed by the chassis."""

import numpy as np

from optnav.metrics import crop_damage
from optnav.scenario import Scenario
from optnav.sim2d.world import World
from world_stubs import drive, stub_field


def test_crop_damage_counts_distinct_plants_and_a_wheel_wins_over_the_chassis():
    m = crop_damage({1, 2, 3}, np.array([3, 4, 4]))
    assert m == {"plants_touched": 4, "plants_run_over": 3, "plants_brushed": 1}
    assert crop_damage(set(), set()) == {"plants_touched": 0, "plants_run_over": 0, "plants_brushed": 0}


def test_world_tells_run_over_plants_from_brushed_ones():
    sc = Scenario()
    xs = np.arange(3.0, 11.0, 0.5)  # 16 plants under the left wheels, 16 on the centreline
    wheel_line = np.column_stack([xs, np.full_like(xs, sc.vehicle.track_width / 2.0)])
    centre_line = np.column_stack([xs, np.zeros_like(xs)])
    w = World(sc.world, stub_field(np.vstack([wheel_line, centre_line])), seed=0)
    w.reset((0.0, 0.0, 0.0), 0.0)
    drive(w, 0.5, 0.0, 400)
    # contact events: two wheels and the chassis per wheel-line plant, the chassis per centre plant
    assert w.crop_contacts == 3 * len(xs) + len(xs)
    m = crop_damage(w.plants_by_kind["wheel"], w.plants_by_kind["chassis"])
    assert m == {"plants_touched": 2 * len(xs), "plants_run_over": len(xs), "plants_brushed": len(xs)}
    assert w.plants_by_kind["wheel"] == set(range(len(xs)))
    w.reset((0.0, 0.0, 0.0), 0.0)
    assert w.plants_by_kind == {"wheel": set(), "chassis": set()}
