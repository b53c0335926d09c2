"""Configuration of the rough ground (seeded, spatially correlated) and gullies."""

from __future__ import annotations

from pydantic import Field

from optnav.config import Section


class TerrainConfig(Section):
    """Rough ground. ``roughness`` scales everything; 0 gives flat, uniform ground."""

    roughness: float = Field(1.0, ge=0.0, le=10.0, description="overall roughness scale (0 = flat)")
    correlation_length: float = Field(1.5, gt=0.05, le=100.0, description="spatial correlation of the roughness [m]")
    rolling_resistance: float = Field(0.04, ge=0.0, le=1.0, description="base rolling-resistance coefficient [-]")
    rolling_resistance_sigma: float = Field(0.02, ge=0.0, le=1.0, description="std of the rolling-resistance field [-]")
    side_slope_sigma_deg: float = Field(1.5, ge=0.0, le=30.0, description="std of the local cross slope [deg]")
    gullies_per_100m: float = Field(4.0, ge=0.0, le=200.0, description="washed-out gullies per 100 m of row")
    gully_width: float = Field(0.4, gt=0.0, le=10.0, description="gully width along the row [m]")
    gully_depth: float = Field(0.06, ge=0.0, le=1.0, description="gully depth [m]")
    friction: float = Field(0.8, gt=0.0, le=2.0, description="tyre–ground friction coefficient [-]")
    gully_rolling_resistance: float = Field(0.08, ge=0.0, le=2.0, description="extra rolling resistance at a gully's bed [-]")
    gully_max_angle_deg: float = Field(30.0, ge=0.0, le=80.0, description="gullies run across the rows at up to this angle from the row normal [deg]")
    grid_resolution: float | None = Field(None, gt=0.005, le=5.0, description="terrain grid cell [m] (None = from correlation length and gully width)")
    margin: float = Field(6.0, ge=0.0, le=200.0, description="terrain grid extends this far beyond the field bounds [m]")
    bumps_per_m2: float = Field(0.0, ge=0.0, le=50.0, description="random bumps (clods, stones, residue) per m^2 of ground; independent of roughness; 0 = none")
    bump_height: float = Field(0.03, ge=0.0, le=0.5, description="mean bump height [m] (each bump: uniform 0.5-1.5 x this)")
    bump_radius: float = Field(0.15, gt=0.01, le=2.0, description="radius of a bump's footprint as the tyre rolls over it (tyre-enveloped profile, ~ obstacle radius + sqrt(2 R h)) [m]")
