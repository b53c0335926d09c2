"""``hybrid.map_rows_in_gps_mode``: in the gps mode the rover inside a mapped row, aligned with it, follows the map's
row (row_goal 'map'), not the recording, unless a planned turn starts ahead."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from optnav.estimation.row_map import RowMap
from optnav.navigators.hybrid import HybridNavigator


def nav(on: bool = True, spans=((20.0, 30.0),)):
    row = np.column_stack([np.linspace(0.0, 10.0, 101), np.zeros(101)])
    cfg = SimpleNamespace(map_rows_in_gps_mode=on, row_goal="map", entry_heading_deg=10.0, turn_lookahead=1.5)
    return SimpleNamespace(cfg=cfg, row_map=RowMap([row]), path_width=0.97,
                           gps=SimpleNamespace(tracking=SimpleNamespace(turn_spans=np.array(spans, float))))


def on_row(n, x, y=0.03, yaw=0.0, s=5.0) -> bool:
    return HybridNavigator._on_map_row(n, np.array([x, y, yaw]), s)


def test_inside_an_aligned_row_the_map_row_drives():
    assert on_row(nav(), 5.0)
    assert on_row(nav(), 5.0, yaw=math.pi)  # driven the other way
    assert on_row(nav(spans=((2.0, 4.5),)), 5.0)  # a turn's exit behind the rover (its blend) does not count


def test_not_past_the_row_ends_nor_crooked_nor_before_a_turn_nor_switched_off():
    assert not on_row(nav(), 10.5)  # in the headland
    assert not on_row(nav(), 5.0, yaw=math.radians(15.0))  # not aligned with the row
    assert not on_row(nav(spans=((6.0, 9.0),)), 5.0)  # a planned turn starts 1 m ahead
    assert not on_row(nav(on=False), 5.0)
