"""Configuration of the MPC trackers (NMPC on CasADi, LTV-MPC on OSQP) — scenario section ``mpc``.

Weights are on squared errors in SI units: lateral error [m], heading error [rad], speed
error [m/s], inputs a [m/s²] and δ̇ [rad/s], input rates Δa/Δt [m/s³] and Δδ̇/Δt [rad/s²].
"""

from __future__ import annotations

from typing import Literal, get_args

from pydantic import Field, model_validator

from optnav.config import Section

NMPCSolver = Literal["ipopt", "fatrop", "rti"]  # the CasADi solvers of optnav.planners.mpc.nmpc.NMPC
Solver = Literal[NMPCSolver, "rti_gn"]  # mpc.solver: an NMPC solver, or one Gauss-Newton QP on OSQP (optnav.planners.mpc.ltv.LTVMPC)
NMPC_SOLVERS: tuple[str, ...] = get_args(NMPCSolver)
SOLVERS: tuple[str, ...] = get_args(Solver)


class MPCConfig(Section):
    solver: Solver = Field(
        "fatrop", description="NMPC solver: ipopt | fatrop | rti (CasADi sqpmethod + OSQP, one iteration, exact Hessian) | rti_gn (one Gauss-Newton QP on OSQP about the shifted plan)")
    horizon: int = Field(30, ge=2, le=400, description="prediction steps N")
    dt: float = Field(0.1, gt=0.005, le=2.0, description="prediction step [s]")
    # cost
    w_lateral: float = Field(200.0, ge=0.0, le=1e6, description="weight on lateral error² [1/m²]")
    # w_lag = 50: standing still through one horizon (N = 30, dt = 0.1 s, terminal ×5) in a 0.3 m/s
    # turn costs 50 · 0.03² · (Σk² + 5·30²) ≈ 590, as much as holding a 0.29 m lateral error through
    # it (200 · 0.29² · 35): a stop never pays for an error below that (the operator's by-eye turns
    # are 5–30 cm off). 10 was tried first and still stopped in 2 of the 4 calibrated trials.
    w_lag: float = Field(50.0, ge=0.0, le=1e6, description="NMPC only (the LTV-MPC has no such term): weight on the along-track offset² from the reference point, which advances on the reference speed's schedule [1/m²]; > 0 makes lagging it, and standing still, cost (README 'MPC trackers')")
    w_heading: float = Field(4.0, ge=0.0, le=1e6, description="weight on heading error² [1/rad²]")
    w_speed: float = Field(2.0, ge=0.0, le=1e6, description="weight on speed error² [s²/m²]")
    w_steer: float = Field(0.0, ge=0.0, le=1e6, description="weight on (δ − δ_ref)², δ_ref = atan(κ L) [1/rad²]")
    w_accel: float = Field(0.5, ge=0.0, le=1e6, description="input effort on a² [s⁴/m²]")
    w_steer_rate: float = Field(0.02, ge=0.0, le=1e6, description="input effort on δ̇² [s²/rad²]")
    w_accel_rate: float = Field(0.1, ge=0.0, le=1e6, description="input rate on (Δa/dt)²")
    w_steer_rate_rate: float = Field(0.001, ge=0.0, le=1e6, description="input rate on (Δδ̇/dt)²")
    terminal_scale: float = Field(5.0, ge=0.0, le=1e4, description="terminal state cost = this × stage state cost")
    # limits (intersected with the vehicle's)
    v_max: float = Field(0.8, gt=0.0, le=30.0, description="speed upper bound [m/s] (≤ vehicle.max_speed)")
    v_min: float = Field(0.0, ge=0.0, le=30.0, description="speed lower bound [m/s]")
    v_progress: float = Field(
        0.1, ge=0.0, le=5.0,
        description="NMPC only: the plan's speed stays at or above min(v_progress, the reference speed) on z₁…z_N, so it "
        "never plans to stop before the path's end ramp (0: off, the plan may stop wherever that is cheapest) [m/s]")
    # the reference speed planned under the steering actuator's rate (optnav.navigators.mpc.steer_rate_cap)
    rate_margin: float = Field(0.8, ge=0.0, le=1.0, description="reference speed ≤ the speed at which this share of the steering rate keeps up with the path's curvature rate (0: off, the speed law alone) [-]")
    rate_smoothing: float = Field(0.3, ge=0.0, le=10.0, description="σ of the Gaussian that smooths the path's curvature before its rate is taken [m]")
    # corridor: footprint between the row boundaries (linearized half-planes from the reference)
    corridor: bool = Field(False, description="add the corridor constraint where the reference has one (rows)")
    corridor_margin: float = Field(0.02, ge=0.0, le=1.0, description="extra clearance inside the corridor [m]")
    # real time
    time_budget: float = Field(0.05, gt=0.0, le=10.0, description="a solve slower than this counts as late [s]")
    enforce_time_budget: bool = Field(True, description="treat late solves as failed (off: results do not depend on the machine's load)")
    max_iter: int = Field(30, ge=0, le=10000, description="NLP iteration cap (ipopt/fatrop); rti always does 1")
    tol: float = Field(1e-3, gt=0.0, le=1.0, description="NLP tolerance")
    jit: bool = Field(False, description="compile the NLP functions with the C compiler (faster solves, seconds to build)")
    fallback_steps: int = Field(10, ge=0, le=400, description="ticks the shifted previous plan may be replayed before pure pursuit")
    # LTV-MPC (OSQP) options
    osqp_eps: float = Field(1e-3, gt=0.0, le=1.0, description="OSQP eps_abs = eps_rel")
    osqp_max_iter: int = Field(1000, ge=1, le=100000, description="OSQP iteration cap")
    # tracker → actuators
    localization: Literal["ekf", "truth"] = Field("ekf", description="pose from the GPS navigator's EKF + recorded path ('ekf') or the ground truth + desired route ('truth', an oracle)")
    output: Literal["pid", "motor"] = Field("pid", description="speed plan feeds the PID set-point ('pid') or the motor command directly ('motor')")
    steer_lead: float | None = Field(None, ge=0.0, le=2.0, description="steering set-point = plan's δ this far beyond the next tick, to cancel the servo lag [s] (None = vehicle.steer_time_constant)")
    speed_reanchor: float = Field(0.5, ge=0.0, le=10.0, description="'pid' output: the plan starts from the last speed set-point, kept within this of the measured speed [m/s]")
    accel_gain: float = Field(0.3, ge=0.0, le=100.0, description="'motor' output: command per m/s² of planned acceleration, added to the feed-forward")

    @model_validator(mode="after")
    def _order(self) -> "MPCConfig":
        if self.v_min >= self.v_max:
            raise ValueError(f"mpc.v_min = {self.v_min} must be below mpc.v_max = {self.v_max}")
        if self.v_progress >= self.v_max:
            raise ValueError(f"mpc.v_progress = {self.v_progress} must be below mpc.v_max = {self.v_max}")
        return self
