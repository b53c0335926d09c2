"""One recording's path built once for an experiment and its trials (:func:`optnav.navigators.path_tracking.recorded_path`)."""

from __future__ import annotations

import numpy as np
import pytest

from optnav.config import ConfigError
from optnav.experiments.trials import record
from optnav.navigators.path_tracking import recorded_path
from optnav.planners.global_path import GlobalPath
from optnav.scenario import load_scenario
from optnav.sim2d.field import field_geometry

SMALL = ["field.n_plots=1", "field.row_length=10.0", "route.n_paths=2"]


@pytest.fixture(scope="module")
def recording():
    sc = load_scenario("paper-gps", SMALL)
    return sc, record(sc).waypoints


def test_the_same_recording_gives_the_same_path(recording):
    sc, wp = recording
    geo = field_geometry(sc.field).geo
    a = recorded_path(wp, geo, sc.navigation.path)
    assert recorded_path(wp, field_geometry(sc.field).geo, sc.navigation.path) is a  # an equal georeference: reused
    fresh = GlobalPath.from_waypoints(wp, geo, sc.navigation.path)
    assert np.array_equal(a.xy, fresh.xy) and np.array_equal(a.s, fresh.s)  # what it stands for
    copy = list(wp)  # equal fixes, another object: built again
    assert recorded_path(copy, geo, sc.navigation.path) is not a
    other = sc.navigation.path.model_copy(update={"min_spacing": sc.navigation.path.min_spacing * 2})
    b = recorded_path(copy, geo, other)
    assert b is not a and recorded_path(copy, geo, other) is b  # another config: another path, then kept


def test_a_refused_recording_is_refused_every_time(recording):
    sc, wp = recording
    geo = field_geometry(sc.field).geo
    short = wp[:1]
    for _ in range(2):
        with pytest.raises((ConfigError, ValueError)):
            recorded_path(short, geo, sc.navigation.path)
