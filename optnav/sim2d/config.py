"""Configuration of the simulator (validated, immutable): the field layout and coverage route,
the pymunk physics step and tyre/motor model, the simulated sensors (RTK-GPS, two IMUs,
rear-wheel encoders) and the rough ground (seeded, spatially correlated) with gullies."""

from __future__ import annotations

from typing import Any, Literal, NamedTuple

from pydantic import Field, field_validator

from optnav.config import Section
from optnav.models.vehicle import VehicleParams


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
    seed: int | None = Field(
        None, ge=0, le=2**31 - 1,
        description="the field's seed: plants, gaps, weeds, terrain and gullies come from it, so the recording and "
        "every trial drive one ground (None = the scenario's seed); a trial's own seed changes only sensor noise, "
        "the operator and the camera",
    )
    row_wander_sigma: float = Field(0.0, ge=0.0, le=0.5, description="planter wander: std of each row's smooth random lateral deviation from its nominal curve [m] (field: 0.0125, RTK-guided planting is +-2.5 cm pass to pass, 95 %); 0 = exact parallel curves")
    row_wander_length: float = Field(5.0, gt=0.1, le=1000.0, description="correlation length of the planter wander along the row [m] (assumption)")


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


class PhysicsConfig(Section):
    substeps: int = Field(2, ge=1, le=50, description="physics steps per control tick")
    motor_force: float = Field(400.0, gt=0.0, le=1e5, description="drive force at full command, at standstill [N]")
    motor_back_emf: float = Field(200.0, ge=0.0, le=1e5, description="back-EMF: drive force lost per m/s of wheel rim speed, F = motor_force*u - back_emf*v_wheel [N s/m]")
    cornering_stiffness: float = Field(3000.0, gt=0.0, le=1e7, description="lateral force per rad of slip, per axle [N/rad]")
    yaw_inertia_scale: float = Field(1.0, gt=0.0, le=10.0, description="multiplies the box inertia of the chassis")
    slip_stiffness: float = Field(3000.0, gt=0.0, le=1e7, description="longitudinal tyre force per unit slip ratio, per wheel [N]")
    min_slip_speed: float = Field(0.05, gt=0.0, le=5.0, description="speed floor in the slip-ratio / slip-angle denominators [m/s]")
    com_ahead_of_rear_axle: float = Field(0.5, ge=0.0, le=1.0, description="centre of mass position as a fraction of the wheelbase [-]")
    chassis_hits_plants: bool = Field(True, description="count chassis-plant overlaps as crop contacts (False = high-clearance frame)")
    steer_backlash_deg: float = Field(0.0, ge=0.0, le=10.0, description="play between the steering servo and the wheels (total width of the dead band) [deg]; 0 = rigid linkage")
    steer_offset_deg: float = Field(0.0, ge=-10.0, le=10.0, description="constant steering misalignment: wheel angle at a zero servo angle, + = left [deg]")
    backend: Literal["numba", "python"] = Field(
        "numba",
        description="the world's tick: 'numba' = the compiled force code and ground sampling (optnav.sim2d.world_kernels), "
        "'python' = the reference; the same numbers to the last bit (tests/sim2d/test_world_kernels.py)",
    )


class Outage(Section):
    """A window with no GPS fix [s of simulated time]."""

    start: float = Field(ge=0.0)
    duration: float = Field(gt=0.0)


class GPSConfig(Section):
    """RTK-GPS receiver; where its antenna sits is a robot fact, ``vehicle.antenna_x``."""

    rate_hz: float = Field(10.0, gt=0.0, le=100.0, description="fix rate [Hz]")
    sigma_fix: float = Field(0.015, ge=0.0, le=10.0, description="noise std per horizontal axis (east, north) with RTK fix [m]")
    sigma_float: float = Field(0.25, ge=0.0, le=50.0, description="noise std per horizontal axis with RTK float [m]")
    float_probability: float = Field(0.02, ge=0.0, le=1.0, description="chance per second of dropping to float")
    float_duration: float = Field(3.0, ge=0.0, le=600.0, description="mean float episode length [s]")
    float_model: Literal["white", "drift"] = Field(
        "white",
        description="error while floating: 'white' = a per-episode offset plus white noise, together of std sigma_float "
        "per axis (fix-to-fix jumps of decimetres); 'drift' = a Gauss-Markov offset of std sigma_float and correlation "
        "time float_tau that starts at the fixed solution when the fix is lost and wanders smoothly, plus sigma_fix "
        "white noise (a float ambiguity solution drifts, it does not jump: Takasu & Yasuda 2009, RTKLIB)",
    )
    float_tau: float = Field(30.0, gt=0.0, le=3600.0, description="correlation time of the 'drift' float offset [s] (assumption: 10-60 s)")
    multipath_rate: float = Field(0.0, ge=0.0, le=10.0, description="multipath jumps per minute")
    multipath_magnitude: float = Field(2.0, ge=0.0, le=100.0, description="jump size [m]")
    multipath_duration: float = Field(1.0, ge=0.0, le=60.0, description="jump length [s]")
    outages: tuple[Outage, ...] = Field((), description="scheduled outages")
    nan_probability: float = Field(0.0, ge=0.0, le=1.0, description="chance that a fix is reported as NaN (receiver glitch; consumers must drop it)")
    correlated_sigma: float = Field(0.0, ge=0.0, le=10.0, description="std per axis of the slowly wandering (first-order Gauss-Markov) error added to every fix [m]; 0 = off")
    correlated_tau: float = Field(60.0, gt=0.0, le=86400.0, description="correlation time of the wandering error [s]")
    latency: float = Field(0.0, ge=0.0, le=2.0, description="age of a fix when it is delivered: the fix given at time t is where the antenna was at t - latency [s] (field: 0.1, range 0.02-0.5, see README 'Field error sources'); 0 = none")


class IMUConfig(Section):
    gyro_sigma: float = Field(0.005, ge=0.0, le=10.0, description="gyro white noise std [rad/s]")
    gyro_bias_sigma: float = Field(0.002, ge=0.0, le=10.0, description="std of the constant gyro bias [rad/s]")
    accel_sigma: float = Field(0.05, ge=0.0, le=100.0, description="accelerometer noise std [m/s^2]")
    accel_bias_sigma: float = Field(0.02, ge=0.0, le=100.0, description="accelerometer bias std [m/s^2]")
    heading_sigma_deg: float = Field(2.0, ge=0.0, le=180.0, description="compass heading noise std [deg]")
    heading_bias_deg: float = Field(0.0, ge=-180.0, le=180.0, description="compass heading offset [deg]")
    rate_hz: float = Field(20.0, gt=0.0, le=1000.0, description="output rate [Hz]")
    tilt_gravity: bool = Field(False, description="accelerometer also feels gravity through chassis roll/pitch")
    declination_deg: float = Field(0.0, ge=-30.0, le=30.0, description="magnetic declination left uncorrected (site declination minus the one configured in the estimator), + = east; the compass heading is yaw + this [deg] (Tifton unconfigured: -5.4, NOAA WMM2025); 0 = configured correctly")
    deviation_b_deg: float = Field(0.0, ge=-30.0, le=30.0, description="hard-iron compass deviation, coefficient of sin(yaw) [deg] (Bowditch's B)")
    deviation_c_deg: float = Field(0.0, ge=-30.0, le=30.0, description="hard-iron compass deviation, coefficient of cos(yaw) [deg] (Bowditch's C)")
    deviation_d_deg: float = Field(0.0, ge=-30.0, le=30.0, description="soft-iron compass deviation, coefficient of sin(2 yaw) [deg] (Bowditch's D)")
    deviation_e_deg: float = Field(0.0, ge=-30.0, le=30.0, description="soft-iron compass deviation, coefficient of cos(2 yaw) [deg] (Bowditch's E)")
    attitude_sigma_deg: float = Field(0.2, ge=0.0, le=30.0, description="roll / pitch output noise std [deg] (AHRS class: 0.1-0.5 deg static, e.g. VectorNav VN-100 datasheet); its own stream, so it moves no other draw")


class EncoderConfig(Section):
    """Rear-wheel encoders; their resolution is a robot fact, ``vehicle.encoder_ticks_per_rev``."""

    rate_hz: float = Field(20.0, gt=0.0, le=1000.0, description="output rate [Hz]")


IMU2_DEFAULT = IMUConfig(gyro_sigma=0.008, heading_sigma_deg=3.0)


class SensorsConfig(Section):
    gps: GPSConfig = GPSConfig()
    imu1: IMUConfig = IMUConfig()
    imu2: IMUConfig = IMU2_DEFAULT
    imu2_enabled: bool = True
    encoders: EncoderConfig = EncoderConfig()

    @field_validator("imu2", mode="before")
    @classmethod
    def _imu2_own_defaults(cls, v: Any) -> Any:
        # a partial [sensors.imu2] table keeps imu2's own defaults for the keys it leaves out
        # (not IMUConfig's, which are imu1's)
        return {**IMU2_DEFAULT.model_dump(), **v} if isinstance(v, dict) else v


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
    loose_soil_fraction: float = Field(0.0, ge=0.0, lt=1.0, description="share of the ground in patches of loose (freshly tilled, dry sandy) soil [-]; 0 = none (assumption for a field: 0.3)")
    loose_soil_patch_length: float = Field(2.0, gt=0.05, le=100.0, description="correlation length of the loose-soil patches [m] (assumption)")
    loose_soil_friction: float = Field(0.5, gt=0.0, le=2.0, description="tyre-ground friction coefficient in loose soil [-] (tilled soil ~0.5 against ~0.8 on firm ground: Zoz & Grisso 2003, ASABE D497 traction data)")
    loose_soil_rolling_resistance: float = Field(0.08, ge=0.0, le=1.0, description="extra rolling resistance (motion resistance ratio) in loose soil [-] (tilled soil 0.1-0.2 against ~0.04 firm: Zoz & Grisso 2003)")
    bump_radius: float = Field(0.15, gt=0.01, le=2.0, description="radius of a bump's footprint as the tyre rolls over it (tyre-enveloped profile, ~ obstacle radius + sqrt(2 R h)) [m]")


class WorldConfig(NamedTuple):
    """The sections the rigid-body world reads (a scenario's ``world``): the robot's facts, the
    contact and drive physics, and the ground. The world takes these, never the whole scenario."""

    vehicle: VehicleParams
    physics: PhysicsConfig
    terrain: TerrainConfig
