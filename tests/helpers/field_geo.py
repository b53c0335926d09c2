"""The test field's georeference (the scenarios' default origin, deg) and local points as lat/lon."""

from __future__ import annotations

import numpy as np

from optnav.geo import GeoReference

LAT0, LON0 = 31.471987, -83.527951
GEO = GeoReference(LAT0, LON0)


def latlon_of(xy, geo: GeoReference = GEO) -> np.ndarray:
    """(n, 2) local x, y (m, east / north of the origin) → (n, 2) lat, lon (deg)."""
    lat, lon = geo.to_latlon(np.asarray(xy)[:, 0], np.asarray(xy)[:, 1])
    return np.column_stack([lat, lon])
