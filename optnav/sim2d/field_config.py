"""Configuration of the field layout and the coverage route (validated, immutable)."""

from __future__ import annotations

from pydantic import Field, model_validator

from optnav.config import Section

TIFTON_LAT = 31.471987
TIFTON_LON = -83.527951


class FieldConfig(Section):
    """Plots × rows, georeferenced. Rows run along the field's local +x' axis.

    The field frame is local ENU at (origin_lat, origin_lon); rows are rotated by
    ``row_heading_deg`` (counter-clockwise from east). Row 1 is the southern-most (lowest y')
    row of plot 1; paths between rows are numbered from 0 (between rows 1 and 2).
    """

    origin_lat: float = Field(TIFTON_LAT, ge=-80.0, le=84.0, description="field origin latitude [deg] (UTM range)")
    origin_lon: float = Field(TIFTON_LON, ge=-180.0, le=180.0, description="field origin longitude [deg]")
    row_heading_deg: float = Field(0.0, ge=-180.0, le=180.0, description="row direction, CCW from east [deg]")
    n_plots: int = Field(48, ge=1, le=500, description="plots side by side across the rows")
    rows_per_plot: int = Field(4, ge=2, le=64, description="crop rows in each plot")
    row_spacing: float = Field(0.97, gt=0.2, le=5.0, description="distance between row centrelines [m]")
    plot_gap: float = Field(0.0, ge=0.0, le=10.0, description="extra spacing between neighbouring plots [m]")
    row_length: float = Field(30.0, gt=1.0, le=2000.0, description="length of each row [m]")
    curvature_amplitude: float = Field(0.0, ge=0.0, le=2.0, description="lateral sine bend of the rows [m]")
    curvature_wavelength: float = Field(40.0, gt=1.0, le=5000.0, description="wavelength of the bend [m]")
    plant_spacing: float = Field(0.10, gt=0.01, le=2.0, description="seed spacing in a row [m]")
    plant_radius: float = Field(0.06, gt=0.005, le=0.6, description="stem/canopy collision radius [m]")
    plant_position_sigma: float = Field(0.01, ge=0.0, le=0.3, description="scatter of plant positions [m]")
    gap_probability: float = Field(0.02, ge=0.0, le=0.9, description="chance that a plant is missing")
    gap_runs: int = Field(0, ge=0, le=1000, description="extra multi-plant gaps per field (missing stretches)")
    gap_run_length: float = Field(1.0, ge=0.0, le=50.0, description="length of each missing stretch [m]")
    weed_density: float = Field(0.5, ge=0.0, le=200.0, description="weeds per m^2 between rows (visual only)")
    growth_days: float = Field(30.0, ge=0.0, le=120.0, description="crop age, sets canopy size in the camera [days]")
    headland_width: float = Field(5.0, gt=0.0, le=100.0, description="open ground beyond each row end [m]")


class RouteConfig(Section):
    """The paper's coverage pattern: start on path ``start_path``, skip ``skip`` paths at each
    headland, return through the skipped ones at the field's end."""

    start_path: int = Field(0, ge=0, description="first path (0 = between rows 1 and 2)")
    skip: int = Field(1, ge=0, le=20, description="paths skipped at each headland turn")
    n_paths: int | None = Field(None, ge=1, description="paths to cover (None = every path in the field)")
    turn_radius: float = Field(1.0, gt=0.0, le=100.0, description="radius of headland turn arcs [m]")
    row_entry: float = Field(0.5, ge=0.0, le=20.0, description="straight run beyond each row end before turning [m]")
    speed: float = Field(0.8, gt=0.0, le=10.0, description="reference driver speed in rows [m/s]")
    turn_speed: float = Field(0.5, gt=0.0, le=10.0, description="reference driver speed in turns [m/s]")
    resolution: float = Field(0.03, gt=0.001, le=1.0, description="route sample spacing [m] (paper: 3 cm)")

    @model_validator(mode="after")
    def _speeds(self) -> "RouteConfig":
        return self
