"""Nonlinear MPC tracker on CasADi: multiple shooting, RK4, solver IPOPT | FATROP | RTI.

Model: :func:`optnav.models.bicycle.extended_rhs` (state [x, y, θ, v, δ], input [a, δ̇]),
discretized by :func:`optnav.models.bicycle.rk4_step` with ``backend="casadi"``. The NLP state
is augmented by the previous input (z = [x, y, θ, v, δ, a⁻, δ̇⁻]) so the input-rate cost stays
a stage cost — the NLP is then strictly stage-wise (variables ordered z₀, u₀, z₁, u₁, …, z_N;
constraints gap_k, [init], path_k per stage), the layout FATROP's structure detection needs.

Stage cost, with the reference (x_r, y_r, θ_r, v_r, δ_r) at the predicted arc length:

    e_lat = −sin θ_r (x − x_r) + cos θ_r (y − y_r),   e_lon = cos θ_r (x − x_r) + sin θ_r (y − y_r)
    ℓ_k  = w_lat e_lat² + w_lag e_lon² + w_head (θ − θ_r)² + w_v (v − v_r)² + w_δ (δ − δ_r)²
           + w_a a² + w_δ̇ δ̇² + w_Δa ((a − a⁻)/dt)² + w_Δδ̇ ((δ̇ − δ̇⁻)/dt)²

The reference points advance on the reference speed's schedule from the robot's projection
(:mod:`optnav.planners.mpc.receding_horizon`), so e_lon < 0 is how far the plan lags the
reference speed: the lag term makes standing still cost. Without it (w_lag = 0), in a recorded
turn tighter than the rover can drive, stopping was cheaper than driving on with a growing
lateral error, and the plan stopped for good (the calibrated field, README "MPC trackers").

Hard bounds: |δ| ≤ δ_max, |δ̇| ≤ δ̇_max, v_min ≤ v ≤ v_max, −a_brake ≤ a ≤ a_max (on z₁…z_N and
all u), and the progress floor v_k ≥ min(``mpc.v_progress``, v_ref,k) (v_ref,k ramps to 0 at the
path's end), reached from the measured speed at a_max. Without the floor the plan stopped for good
in the field set's headland turns (slow linear actuators, recorded turns tighter than the lock):
the time-indexed reference made standing still cheaper than a growing turn error, ~150 cm on
9 of 10 fields of the calibrated set. Optional corridor: the rear and front bumper points' lateral offsets, linearized in the
heading error, stay inside the per-stage corridor limits given at solve time.

Solvers: 'ipopt' (interior point, primal-dual warm start), 'fatrop' (structure-exploiting
interior point, ``structure_detection='auto'``), 'rti' (CasADi sqpmethod with OSQP as QP solver
and ``max_iter=1``: one SQP step per tick from the shifted plan, the real-time iteration; its
multipliers are kept at zero so the QP Hessian is the cost Hessian — Gauss–Newton, convex).
A plan is accepted only if it is finite, starts at x0, closes the dynamics gaps (ipopt/fatrop:
1e-3; rti: 0.5, since one iteration leaves gaps that close over the next ticks) and respects
the bounds to the solver tolerance; it is then clipped onto the bounds exactly.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from optnav.models.bicycle import extended_rhs, rk4_step
from optnav.models.vehicle import VehicleParams
from optnav.planners.mpc.config import NMPC_SOLVERS, MPCConfig
from optnav.planners.mpc.receding_horizon import NU, NX, MPCSolution, PlanBounds

NZ = NX + NU  # augmented NLP state
# compile the NLP's derivative functions with the system C compiler (build takes seconds)
_JIT = {"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O1"], "verbose": False}, "jit_temp_suffix": True}
_BUILD_CACHE: dict[Any, dict[str, Any]] = {}  # built solvers per configuration (sweeps reuse them)


def _build(cfg: MPCConfig, vehicle: VehicleParams, solver: str, corridor: bool) -> dict[str, Any]:
    """The NLP (:func:`_nlp`), its solver (:func:`_solver`) and the variables' bounds (:func:`_bounds`)."""
    nlp, equality = _nlp(cfg, vehicle, corridor)
    lbx, ubx = _bounds(cfg, vehicle)
    return {
        "solver": _solver(cfg, solver, nlp, equality),
        "lbx": lbx,
        "ubx": ubx,
        "ng": int(nlp["g"].shape[0]),
        "equality": np.array(equality),
        "nw": int(nlp["x"].shape[0]),
    }


def _nlp(cfg: MPCConfig, vehicle: VehicleParams, corridor: bool) -> tuple[dict[str, Any], list[bool]]:
    """The stage-wise NLP (z₀, u₀, z₁, u₁, …, z_N; constraints gap_k, [init], [corridor]_k) and which
    constraints are equalities (FATROP's structure detection reads them)."""
    import casadi as ca

    n, h, L = cfg.horizon, cfg.dt, vehicle.wheelbase
    z = ca.SX.sym("z", NX)
    u = ca.SX.sym("u", NU)
    F = ca.Function("F", [z, u], [rk4_step(extended_rhs, z, u, h, L, backend="casadi")])

    def state_cost(zk: Any, rk: Any, scale: float) -> Any:
        th_r = rk[2]
        e_lat = -ca.sin(th_r) * (zk[0] - rk[0]) + ca.cos(th_r) * (zk[1] - rk[1])
        e_lon = ca.cos(th_r) * (zk[0] - rk[0]) + ca.sin(th_r) * (zk[1] - rk[1])  # > 0 ahead of the reference point
        return scale * (
            cfg.w_lateral * e_lat**2
            + cfg.w_lag * e_lon**2
            + cfg.w_heading * (zk[2] - th_r) ** 2
            + cfg.w_speed * (zk[3] - rk[3]) ** 2
            + cfg.w_steer * (zk[4] - rk[4]) ** 2
        )

    def input_cost(zk: Any, uk: Any) -> Any:
        da = (uk[0] - zk[5]) / h
        ddd = (uk[1] - zk[6]) / h
        return cfg.w_accel * uk[0] ** 2 + cfg.w_steer_rate * uk[1] ** 2 + cfg.w_accel_rate * da**2 + cfg.w_steer_rate_rate * ddd**2

    p_z0 = ca.SX.sym("z0", NZ)
    p_ref = ca.SX.sym("ref", 5, n + 1)
    w: list[Any] = []
    g: list[Any] = []
    equality: list[bool] = []
    Z = [ca.SX.sym(f"z{k}", NZ) for k in range(n + 1)]
    Uv = [ca.SX.sym(f"u{k}", NU) for k in range(n)]
    f = 0
    a_front = vehicle.length - vehicle.rear_overhang  # front bumper ahead of the rear axle [m]
    a_rear = -vehicle.rear_overhang

    def corridor_rows(zk: Any, rk: Any) -> list[Any]:
        th_r = rk[2]
        e_lat = -ca.sin(th_r) * (zk[0] - rk[0]) + ca.cos(th_r) * (zk[1] - rk[1])
        eh = zk[2] - th_r
        return [e_lat + a_rear * eh, e_lat + a_front * eh]

    for k in range(n):
        w += [Z[k], Uv[k]]
        f += state_cost(Z[k], p_ref[:, k], 1.0) + input_cost(Z[k], Uv[k])
        g.append(Z[k + 1] - ca.vertcat(F(Z[k][:NX], Uv[k]), Uv[k]))
        equality += [True] * NZ
        if k == 0:
            g.append(Z[0] - p_z0)
            equality += [True] * NZ
        if corridor:
            g += corridor_rows(Z[k], p_ref[:, k])
            equality += [False, False]
    w.append(Z[n])
    f += state_cost(Z[n], p_ref[:, n], cfg.terminal_scale)
    if corridor:
        g += corridor_rows(Z[n], p_ref[:, n])
        equality += [False, False]
    return {"x": ca.vertcat(*w), "f": f, "g": ca.vertcat(*g), "p": ca.vertcat(p_z0, ca.vec(p_ref))}, equality


def _solver(cfg: MPCConfig, solver: str, nlp: dict[str, Any], equality: list[bool]) -> Any:
    """The CasADi ``nlpsol`` of ``solver`` ('ipopt', 'fatrop' or 'rti') on ``nlp``, with its options."""
    import casadi as ca

    if solver == "ipopt":
        opts: dict[str, Any] = {
            "expand": True,
            "print_time": False,
            "ipopt": {
                "print_level": 0,
                "sb": "yes",
                "max_iter": cfg.max_iter,
                "tol": cfg.tol,
                "acceptable_tol": 10 * cfg.tol,
                "warm_start_init_point": "yes",
                "warm_start_bound_push": 1e-6,
                "warm_start_mult_bound_push": 1e-6,
                "mu_init": 1e-3,
            },
        }
        if cfg.enforce_time_budget:  # off: the iteration cap alone ends a solve, so results do not depend on load
            opts["ipopt"]["max_cpu_time"] = 10 * cfg.time_budget
        name, plugin = "nmpc_ipopt", "ipopt"
    elif solver == "fatrop":
        opts = {
            "expand": True,
            "print_time": False,
            "structure_detection": "auto",
            "equality": equality,
            "fatrop": {"print_level": 0, "max_iter": cfg.max_iter, "tol": cfg.tol, "mu_init": 1e-3},
        }
        name, plugin = "nmpc_fatrop", "fatrop"
    elif solver == "rti":
        opts = {
            "expand": True,
            "print_time": False,
            "print_header": False,
            "print_iteration": False,
            "print_status": False,
            "max_iter": 1,
            "qpsol": "osqp",
            # no convexification: with zero multipliers the Hessian is the PSD cost Hessian (see solve)
            "error_on_fail": False,
            "qpsol_options": {
                "osqp": {"verbose": False, "eps_abs": cfg.osqp_eps, "eps_rel": cfg.osqp_eps, "max_iter": cfg.osqp_max_iter, "polish": False},
                "warm_start_primal": True,
                "warm_start_dual": True,
                "error_on_fail": False,
            },
        }
        name, plugin = "nmpc_rti", "sqpmethod"
    else:
        raise ValueError(f"unknown NMPC solver '{solver}'; choose one of {', '.join(NMPC_SOLVERS)}")
    if cfg.jit:
        opts.update(_JIT)
    return ca.nlpsol(name, plugin, nlp, opts)


def _bounds(cfg: MPCConfig, vehicle: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of the NLP's variables, stage-wise in its order (z₀ free: the
    initial-state constraint fixes it)."""
    big = 1e20
    zlo = np.array([-big, -big, -big, cfg.v_min, -vehicle.max_steer, -vehicle.max_decel, -vehicle.max_steer_rate])
    zhi = np.array([big, big, big, min(cfg.v_max, vehicle.max_speed), vehicle.max_steer, vehicle.max_accel, vehicle.max_steer_rate])
    ulo = np.array([-vehicle.max_decel, -vehicle.max_steer_rate])
    uhi = np.array([vehicle.max_accel, vehicle.max_steer_rate])
    lbx, ubx = [], []
    for k in range(cfg.horizon):
        lbx += [np.full(NZ, -big) if k == 0 else zlo, ulo]  # z₀ is fixed by the initial-state constraint
        ubx += [np.full(NZ, big) if k == 0 else zhi, uhi]
    lbx.append(zlo)
    ubx.append(zhi)
    return np.concatenate(lbx), np.concatenate(ubx)


class NMPC:
    """Nonlinear MPC; :meth:`solve` matches :class:`optnav.planners.mpc.receding_horizon.MPCSolver`."""

    def __init__(self, cfg: MPCConfig, vehicle: VehicleParams, solver: str | None = None, corridor: bool | None = None) -> None:
        self.cfg = cfg
        self.vehicle = vehicle
        self.name = solver or cfg.solver
        if self.name not in NMPC_SOLVERS:
            raise ValueError(f"unknown NMPC solver '{self.name}'; choose one of {', '.join(NMPC_SOLVERS)}")
        self.horizon = cfg.horizon
        self.dt = cfg.dt
        self.corridor = cfg.corridor if corridor is None else corridor
        key = (cfg.model_dump_json(), vehicle.model_dump_json(), self.name, self.corridor)
        if key not in _BUILD_CACHE:
            _BUILD_CACHE[key] = _build(cfg, vehicle, self.name, self.corridor)
        b = _BUILD_CACHE[key]
        self._S = b["solver"]
        self._lbx, self._ubx = b["lbx"], b["ubx"]
        self._ng, self._nw = b["ng"], b["nw"]
        self._eq = b["equality"]
        self._lbg = np.where(self._eq, 0.0, -np.inf)
        self._ubg = np.where(self._eq, 0.0, np.inf)
        self._p = np.zeros(NZ + 5 * (self.horizon + 1))
        self._lam_g = np.zeros(self._ng)
        self._lam_x = np.zeros(self._nw)
        n = self.horizon
        # index maps from the flat decision vector to (z_k) and (u_k)
        stage = NZ + NU
        self._iz = (np.arange(n + 1)[:, None] * stage + np.arange(NZ)[None, :])
        self._iu = (np.arange(n)[:, None] * stage + NZ + np.arange(NU)[None, :])
        if self.corridor:
            self._icorr = np.flatnonzero(~self._eq)  # rows 2k, 2k+1 per stage k
        self._w0 = np.zeros(self._nw)
        self.bounds = PlanBounds(cfg, vehicle)

    def reset(self) -> None:
        self._lam_g[:] = 0.0
        self._lam_x[:] = 0.0

    def solve(
        self,
        x0: np.ndarray,
        u_prev: np.ndarray,
        ref: np.ndarray,
        corridor: np.ndarray | None = None,
        warm: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> MPCSolution:
        """x0 (5,), u_prev (2,) last applied input, ref (N+1, ≥6) columns x, y, yaw, v, κ, δ_ref,
        corridor (N+1, 2) signed lateral limits (left, right) or None, warm (X, U) or None."""
        n = self.horizon
        p = self._p
        p[:NX] = x0
        p[NX:NZ] = u_prev
        r = np.empty((n + 1, 5))
        r[:, :4] = ref[:, :4]
        r[:, 4] = ref[:, 5]
        p[NZ:] = r.reshape(-1)  # column-major vec of the 5×(N+1) matrix = row-major of (N+1)×5
        w0 = self._w0
        if warm is not None:
            Xw, Uw = warm
            w0[self._iz[:, :NX]] = Xw
            w0[self._iz[:, NX:]] = np.vstack([u_prev[None, :], Uw])
            w0[self._iu] = Uw
        else:
            w0[self._iz[:, :NX]] = x0
            w0[self._iz[:, NX:]] = u_prev
            w0[self._iu] = 0.0
            self._lam_g[:] = 0.0
            self._lam_x[:] = 0.0
        lbg, ubg = self._lbg, self._ubg
        if self.corridor:
            lbg, ubg = lbg.copy(), ubg.copy()
            if corridor is None:
                lo, hi = np.full(n + 1, -1e20), np.full(n + 1, 1e20)
            else:
                half_w = 0.5 * self.vehicle.width + self.cfg.corridor_margin
                hi = np.where(np.isfinite(corridor[:, 0]), corridor[:, 0] - half_w, 1e20)
                lo = np.where(np.isfinite(corridor[:, 1]), corridor[:, 1] + half_w, -1e20)
                hi[0], lo[0] = 1e20, -1e20  # z₀ is the measurement: constraining it could only make the NLP infeasible
            ubg[self._icorr] = np.repeat(hi, 2)
            lbg[self._icorr] = np.repeat(lo, 2)
        lbx, ubx = self._lbx, self._ubx
        # the progress floor (mpc.v_progress): the plan keeps moving, down to the reference's own
        # end-of-path ramp — with a time-indexed reference, stopping is otherwise the optimum wherever
        # the path is tighter than the lock or turns faster than the actuator, and a stop there is for good
        v_floor = np.minimum(self.cfg.v_progress, ref[1:, 3]) if self.cfg.v_progress > 0.0 else None
        if v_floor is not None or np.any(x0[3:5] > self.bounds.x_hi) or np.any(x0[3:5] < self.bounds.x_lo):
            lo, hi = self.bounds.state_bounds(x0, n, self.dt, v_floor)
            lbx, ubx = lbx.copy(), ubx.copy()
            lbx[self._iz[1:, 3:5]], ubx[self._iz[1:, 3:5]] = lo, hi
        t0 = time.perf_counter()
        res = self._S(x0=w0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg, lam_g0=self._lam_g, lam_x0=self._lam_x)
        elapsed = time.perf_counter() - t0
        st = self._S.stats()
        w = np.asarray(res["x"]).reshape(-1)
        status = str(st.get("return_status", ""))
        ok = bool(st.get("success", False))
        if self.name == "rti":
            # one SQP iteration by design: 'maximum iterations' is the normal outcome
            ok = ok or status in ("Maximum_Iterations_Exceeded", "Solve_Succeeded", "Search_Direction_Becomes_Too_Small")
        elif status in ("Solved_To_Acceptable_Level", "Maximum_Iterations_Exceeded") and self.cfg.max_iter > 0:
            ok = True  # a usable iterate if the dynamics gaps are closed (checked next)
        if ok:
            gap = float(np.max(np.abs(np.asarray(res["g"]).reshape(-1)[self._eq])))
            # a real-time iteration leaves gaps by design (they close over the next ticks, which is
            # why its iterate must be kept); only a wild one is refused
            if gap > (0.5 if self.name == "rti" else 1e-3):
                ok, status = False, status + f" (dynamics gap {gap:.2g})"
        X = w[self._iz[:, :NX]]
        U = w[self._iu]
        if ok:
            ok = self.bounds.project(X, U, x0, tol=max(1e-3, 20 * self.cfg.osqp_eps) if self.name == "rti" else 1e-3, h=self.dt,
                                     v_floor=v_floor)
            if not ok:
                status += " (iterate infeasible)"
        if ok and self.name != "rti":
            # rti keeps zero multipliers: its Lagrangian Hessian is then the cost Hessian alone,
            # which is positive semidefinite here (e_lat is linear in x, y for a fixed reference
            # heading) — a Gauss–Newton real-time iteration, robust without convexification
            self._lam_g = np.asarray(res["lam_g"]).reshape(-1)
            self._lam_x = np.asarray(res["lam_x"]).reshape(-1)
        return MPCSolution(ok, X, U, status, int(st.get("iter_count", 0)), elapsed)
