"""Configuration of the Dynamic Window Approach planner (scenario section ``[dwa]``)."""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, model_validator

from optnav.config import Section


class HeadingCriticConfig(Section):
    """``[dwa.critics.heading]``: π − |angle between the arc's end heading and the line to the goal| [rad]."""

    weight: float = Field(2.0, ge=0.0, le=1e3, description="α, gain of the heading-to-goal critic")


class ClearanceCriticConfig(Section):
    """``[dwa.critics.clearance]``: distance footprint → nearest obstacle over the arc, capped [m]."""

    weight: float = Field(0.2, ge=0.0, le=1e3, description="β, gain of the obstacle-clearance critic")
    cap: float = Field(0.5, gt=0.0, le=100.0, description="clearance beyond this counts as free [m] (Fox's constant for no obstacle)")


class VelocityCriticConfig(Section):
    """``[dwa.critics.velocity]``: forward speed v [m/s]."""

    weight: float = Field(0.2, ge=0.0, le=1e3, description="γ, gain of the forward-velocity critic")


class DWACriticsConfig(Section):
    """One section per critic of :mod:`optnav.planners.dwa.critics` (``[dwa.critics.<name>]``), each
    with its gain and its own parameters; the terms are added in this field order.

    Gains follow Fox et al. (1997): G = α heading + β clearance + γ velocity, each term
    normalised to [0, 1] over the admissible candidates.
    """

    heading: HeadingCriticConfig = HeadingCriticConfig()
    clearance: ClearanceCriticConfig = ClearanceCriticConfig()
    velocity: VelocityCriticConfig = VelocityCriticConfig()


MAX_CANDIDATES = 1_000_000  # (v, δ) pairs per plan (the README's heaviest bench: 20,000)
MAX_DISTANCES = 20_000_000  # footprint-to-point distances per plan (default window: 435,000)
MAX_FIELD_CELLS = 4_000_000  # distance-field grid (default: 24,000)


class DWAConfig(Section):
    """Window resolution, horizon, critics and footprint of :class:`optnav.planners.dwa.planner.DWA`.

    The candidate set is a ``v_samples × steer_samples`` grid over the dynamic window
    (speed reachable in ``interval`` under the vehicle's accel/decel limits × steering
    angle reachable under its rate limit); each (v, δ) is the Ackermann-feasible
    (v, ω = v tan δ / L). The objective's terms are in ``critics`` (:class:`DWACriticsConfig`).
    """

    backend: Literal["numba", "jax"] = Field(
        "numba", description="'numba': the compiled loop nest (float64, optnav.planners.dwa.kernel); 'jax': the JAX-vectorised "
        "planner (float32, XLA); the same plans to float32 round-off (tests/planners/test_dwa_numba.py)")
    v_samples: int = Field(20, ge=1, le=4096, description="speed samples across the dynamic window")
    steer_samples: int = Field(100, ge=1, le=65536, description="steering (curvature) samples across the window")
    interval: float = Field(0.2, gt=0.0, le=5.0, description="control interval of the dynamic window [s] (paper: camera rate, 5 fps)")
    horizon: float = Field(2.0, gt=0.0, le=20.0, description="rollout horizon [s]")
    clearance_ds: float = Field(0.1, gt=0.001, le=5.0, description="arc-length step of the footprint clearance samples [m]")
    critics: DWACriticsConfig = DWACriticsConfig()
    safety_margin: float = Field(0.02, ge=0.0, le=5.0, description="footprint-to-obstacle distance that counts as a collision [m]")
    ignore_inside: bool = Field(
        True, description="drop obstacles already within safety_margin of the footprint at planning time (they cannot be avoided and would freeze the robot)"
    )
    footprint: Literal["rectangle", "circles"] = Field(
        "rectangle", description="exact chassis rectangle (points mode) or a row of covering circles (needed by the field mode)"
    )
    footprint_circles: int = Field(3, ge=1, le=32, description="circles along the chassis length for footprint='circles'")
    obstacle_mode: Literal["points", "field"] = Field(
        "points", description="'points': exact distances to the padded point set; 'field': bilinear lookup in a distance grid"
    )
    obstacle_pad: int = Field(256, ge=1, le=65536, description="fixed obstacle array size (jit compiles once per size) [points]")
    field_resolution: float = Field(0.04, gt=0.001, le=1.0, description="distance-field cell size [m]")
    field_extent: tuple[float, float, float, float] = Field(
        (-2.0, 4.5, -3.0, 3.0), description="distance-field box in the robot frame (x_min, x_max, y_min, y_max) [m]"
    )
    v_max: float | None = Field(None, gt=0.0, le=30.0, description="speed cap [m/s] (None: vehicle.max_speed)")
    v_min: float = Field(0.0, ge=0.0, le=30.0, description="lowest forward speed considered [m/s]")

    @model_validator(mode="after")
    def _consistent(self) -> "DWAConfig":
        if self.v_max is not None and self.v_min >= self.v_max:
            raise ValueError(f"dwa.v_min = {self.v_min} must be below dwa.v_max = {self.v_max}")
        x0, x1, y0, y1 = self.field_extent
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"dwa.field_extent = {self.field_extent}: need x_max > x_min and y_max > y_min")
        if self.obstacle_mode == "field" and self.footprint != "circles":
            raise ValueError("dwa.obstacle_mode = 'field' needs dwa.footprint = 'circles' (a grid lookup per circle centre)")
        return self

    @property
    def n_candidates(self) -> int:
        return self.v_samples * self.steer_samples

    def speed_cap(self, vehicle_max_speed: float) -> float:
        """Highest speed in any window [m/s]."""
        return vehicle_max_speed if self.v_max is None else min(self.v_max, vehicle_max_speed)

    def n_arc_samples(self, vehicle_max_speed: float) -> int:
        """Clearance samples per curvature: s_j = j·ds, j = 0 … J, J·ds ≥ v_cap·T (the longest arc)."""
        return math.ceil(self.speed_cap(vehicle_max_speed) * self.horizon / self.clearance_ds - 1e-9) + 1

    def check_size(self, vehicle_max_speed: float) -> None:
        """Refuse (ValueError, bound in the message) a window whose arrays would not fit: more than
        :data:`MAX_CANDIDATES` (v, δ) pairs, or more than :data:`MAX_DISTANCES` footprint-to-obstacle
        distances per plan (steering samples × arc samples × obstacle pad), or a distance field of
        more than :data:`MAX_FIELD_CELLS` cells."""
        if self.n_candidates > MAX_CANDIDATES:
            raise ValueError(
                f"dwa.v_samples × dwa.steer_samples = {self.v_samples} × {self.steer_samples} = {self.n_candidates:,} "
                f"candidates; at most {MAX_CANDIDATES:,} are allowed"
            )
        arcs = self.n_arc_samples(vehicle_max_speed)
        pairs = self.steer_samples * arcs * self.obstacle_pad
        if self.obstacle_mode == "points" and pairs > MAX_DISTANCES:
            raise ValueError(
                f"dwa.steer_samples × arc samples × dwa.obstacle_pad = {self.steer_samples} × {arcs} × {self.obstacle_pad} "
                f"= {pairs:,} distances per plan; at most {MAX_DISTANCES:,} are allowed"
            )
        x0, x1, y0, y1 = self.field_extent
        cells = (x1 - x0) * (y1 - y0) / self.field_resolution**2
        if self.obstacle_mode == "field" and cells > MAX_FIELD_CELLS:
            raise ValueError(
                f"dwa.field_extent / dwa.field_resolution = {cells:,.0f} distance-field cells; at most {MAX_FIELD_CELLS:,} are allowed"
            )

    def with_samples(self, n: int) -> "DWAConfig":
        """Copy whose grid has exactly ``n`` candidates (v_samples = the largest divisor of n ≤ √n / 2)."""
        if n < 1:
            raise ValueError(f"samples = {n}: need at least 1 candidate")
        target = max(1, int(math.sqrt(n) / 2))
        nv = max(d for d in range(1, target + 1) if n % d == 0)
        return self.model_copy(update={"v_samples": nv, "steer_samples": n // nv})
