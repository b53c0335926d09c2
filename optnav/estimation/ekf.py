"""Extended Kalman filter for a planar ground robot (robot_localization's ekf_localization_node, 2D).

State (world frame, rear-axle midpoint): z = [x, y, ψ, v, ω, a] — position [m], yaw [rad],
forward speed [m/s], yaw rate [rad/s], forward acceleration [m/s²].

Prediction (constant turn rate and acceleration, Euler over dt):

    x⁺ = x + v cos ψ dt,  y⁺ = y + v sin ψ dt,  ψ⁺ = ψ + ω dt,  v⁺ = v + a dt,  ω⁺ = ω,  a⁺ = a
    P⁺ = F P Fᵀ + Q dt,    Q = diag(q²)  (q from ``ProcessNoiseConfig``, std per √s)

Updates are partial (each sensor observes a subset of the state, as robot_localization's
per-sensor boolean vectors). Every update is gated: with innovation ν and its covariance
S = H P Hᵀ + R, the measurement is rejected when √(νᵀ S⁻¹ ν) > gate (Mahalanobis). The
covariance update uses the Joseph form (vector updates) or the exact scalar form with
re-symmetrisation (direct observations of one state), keeping P symmetric positive definite.

Optional heading-bias state (``heading_bias_sigma0`` given): z = [x, y, ψ, v, ω, a, b] with
b the compass's constant offset (an unconfigured declination, hard iron), a random walk of
``heading_bias_q`` [rad/√s]. The compass then observes ψ + b (:meth:`update_compass`), GPS
course over ground observes ψ alone (:meth:`update_course`): b is observable while the robot
moves, as in loosely coupled INS/GNSS filters (Groves, *Principles of GNSS, Inertial, and
Multisensor Integrated Navigation Systems*, 2nd ed. 2013, §14.2 and §16.2: GNSS-aided heading).

Optional GNSS position-error states (``gps_bias_sigma0`` given): two more, g = (g_x, g_y) [m, world
frame], after b when both are carried: the slowly wandering error of RTK positions (residual
atmosphere, multipath, the base station's position) that a white-noise fix model cannot carry. GPS
then observes p + R(ψ) a + g (:meth:`update_position`), the camera's view of a mapped row observes p
alone (:meth:`update_row`), so g is observable across the rows while the camera sees them, and held
through the headland turns. g is a random walk of ``gps_bias_q`` [m/√s]: for a first-order
Gauss–Markov error of std σ and correlation time τ, the increment over dt ≪ τ has variance
2σ²dt/τ, so q = σ √(2/τ) (Groves 2013, §14.2.7 and §16.3.2: correlated GNSS range and position errors
as Markov states of a loosely coupled filter).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from optnav.estimation.config import ProcessNoiseConfig
from optnav.estimation.motion import advance
from optnav.geometry import wrap_angle

X, Y, YAW, V, W, A = range(6)
B = 6  # compass heading bias, when the filter carries it
N_STATE = 6


class EKF:
    """The filter; ``t`` is the time of the state [s]."""

    def __init__(self, process_noise: ProcessNoiseConfig, x0: Sequence[float], sigma0: Sequence[float], t0: float = 0.0,
                 heading_bias_sigma0: float | None = None, heading_bias_q: float = 0.0,
                 gps_bias_sigma0: float | None = None, gps_bias_q: float = 0.0) -> None:
        q = process_noise
        q2 = [q.x, q.y, math.radians(q.yaw_deg), q.v, q.yaw_rate, q.accel]
        x0, sigma0 = list(x0), list(sigma0)
        if len(x0) != N_STATE:
            raise ValueError(f"EKF: initial state must have {N_STATE} entries [x, y, yaw, v, yaw_rate, accel]")
        self.has_bias = heading_bias_sigma0 is not None
        if self.has_bias:  # b starts at 0 with the given std [rad]
            x0, sigma0, q2 = x0 + [0.0], sigma0 + [float(heading_bias_sigma0)], q2 + [float(heading_bias_q)]
        self.gps_bias_index: int | None = None  # index of g_x (g_y the next), when carried
        if gps_bias_sigma0 is not None:
            self.gps_bias_index = len(x0)
            g0, gq = float(gps_bias_sigma0), float(gps_bias_q)
            self._gps_bias_sigma0 = g0
            x0, sigma0, q2 = x0 + [0.0, 0.0], sigma0 + [g0, g0], q2 + [gq, gq]
        self.n = len(x0)
        self._eye = np.eye(self.n)
        self._diag = np.diag_indices(self.n)
        self.q2 = np.array(q2, dtype=float) ** 2
        self.x = np.asarray(x0, dtype=float)
        self.P = np.diag(np.asarray(sigma0, dtype=float) ** 2)
        self.t = float(t0)
        self.accepted = 0
        self.rejected = 0

    # ------------------------------------------------------------------ prediction

    def predict(self, t: float) -> None:
        """Propagate the state and covariance to time ``t`` [s] (no-op if t ≤ current time)."""
        dt = float(t) - self.t
        if dt <= 0.0:
            return
        x = self.x
        F = self._eye.copy()
        advance(x, F, dt)  # the motion model and its Jacobian (optnav.estimation.motion)
        x[YAW] = wrap_angle(x[YAW])
        P = F @ self.P @ F.T
        P[self._diag] += self.q2 * dt  # + diag(q² dt), in place
        self.P = P
        self.t = float(t)

    # ------------------------------------------------------------------ updates

    def update(
        self,
        residual: np.ndarray,
        H: np.ndarray,
        R: np.ndarray,
        gate: float = math.inf,
    ) -> tuple[bool, float]:
        """Fuse one measurement given its innovation ν = z − h(x) and Jacobian H.

        Returns (accepted, Mahalanobis distance). Angle components of ν must be wrapped by
        the caller.
        """
        nu = np.atleast_1d(np.asarray(residual, dtype=float))
        H = np.atleast_2d(H)
        S = H @ self.P @ H.T + R
        try:
            S_inv = np.linalg.inv(S)
        except np.linalg.LinAlgError:
            self.rejected += 1
            return False, math.inf
        d = math.sqrt(max(float(nu @ S_inv @ nu), 0.0))
        if not math.isfinite(d) or d > gate:
            self.rejected += 1
            return False, d
        K = self.P @ H.T @ S_inv
        self.x = self.x + K @ nu
        self.x[YAW] = wrap_angle(self.x[YAW])
        IKH = self._eye - K @ H
        self.P = IKH @ self.P @ IKH.T + K @ R @ K.T
        self.accepted += 1
        return True, d

    def update_state(self, idx: Sequence[int], z: Sequence[float], sigma: Sequence[float], gate: float = math.inf) -> tuple[bool, float]:
        """Direct observation of state components ``idx`` (yaw residuals are wrapped).

        With a diagonal R this equals the stacked update; it is done as sequential scalar
        updates (no matrix inverse: the hot path of the 20 Hz loop), each gated on its own.
        Returns (all accepted, largest Mahalanobis distance).
        """
        ok_all, d_max = True, 0.0
        P, x = self.P, self.x
        for i, zi, si in zip(idx, z, sigma):
            nu = float(zi) - x[i]
            if i == YAW:
                nu = wrap_angle(nu)
            S = P[i, i] + si * si
            d = abs(nu) / math.sqrt(S) if S > 0.0 else math.inf
            d_max = max(d_max, d)
            if not math.isfinite(d) or d > gate:
                self.rejected += 1
                ok_all = False
                continue
            K = P[:, i] / S
            x += K * nu
            P -= K[:, None] * P[i]  # (I − K Hᵢ) P = P − K ⊗ Pᵢ, exact for a scalar observation of state i
            P += P.T
            P *= 0.5  # keep it symmetric against round-off
            self.accepted += 1
        x[YAW] = wrap_angle(x[YAW])
        return ok_all, d_max

    def update_position(self, xy: Sequence[float], sigma: float, antenna_x: float = 0.0, gate: float = math.inf,
                        antenna_y: float = 0.0) -> tuple[bool, float]:
        """A position fix of an antenna at (``antenna_x``, ``antenna_y``) [m] from the rear axle in the
        body frame's ground plane (world frame fix): h = p + R(ψ) (a_x, a_y). A tilted mast's
        lever arm enters as that point (the caller projects the 3-D offset with roll and pitch)."""
        c, s = math.cos(self.x[YAW]), math.sin(self.x[YAW])
        ax, ay = antenna_x, antenna_y
        h = np.array([self.x[X] + ax * c - ay * s, self.x[Y] + ax * s + ay * c])
        H = np.zeros((2, self.n))
        H[0, X] = 1.0
        H[1, Y] = 1.0
        g = self.gps_bias_index
        if g is not None:  # the fix carries the GNSS error state
            h += self.x[g:g + 2]
            H[0, g] = H[1, g + 1] = 1.0
        H[0, YAW] = -ax * s - ay * c
        H[1, YAW] = ax * c - ay * s
        return self.update(np.asarray(xy, dtype=float) - h, H, np.eye(2) * sigma**2, gate)

    def update_compass(self, heading: float, sigma: float, gate: float = math.inf) -> tuple[bool, float]:
        """A compass heading [rad]: observes ψ, or ψ + b when the filter carries the bias state."""
        if not self.has_bias:
            return self.update_state([YAW], [heading], [sigma], gate=gate)
        H = np.zeros((1, self.n))
        H[0, YAW] = H[0, B] = 1.0
        nu = wrap_angle(float(heading) - self.x[YAW] - self.x[B])
        return self.update(np.array([nu]), H, np.array([[sigma * sigma]]), gate)

    def update_course(self, course: float, sigma: float, gate: float = math.inf) -> tuple[bool, float]:
        """GPS course over ground [rad] while driving straight forward: observes ψ (not b)."""
        return self.update_state([YAW], [course], [sigma], gate=gate)

    def update_row(self, offset: float, heading: float, p0: Sequence[float], row_yaw: float,
                   sigma_offset: float, sigma_heading: float, gate: float = math.inf) -> tuple[bool, float]:
        """The camera's view of a mapped row centreline through ``p0`` [m] with direction ``row_yaw``
        [rad] (world frame): ``offset`` = the centreline's y at the robot origin (robot frame, + left)
        [m], ``heading`` = its direction relative to the robot [rad] (PerceptionResult's
        lateral_offset, heading_error). With d = n·(p − p0) (n the line's left normal) and
        e = row_yaw − ψ: h = (−d / cos e, e)."""
        x = self.x
        cr, sr = math.cos(row_yaw), math.sin(row_yaw)
        d = -sr * (x[X] - p0[0]) + cr * (x[Y] - p0[1])
        e = wrap_angle(row_yaw - x[YAW])
        ce = math.cos(e)
        if abs(ce) < 0.5:  # > 60 deg off the row: not a row view
            self.rejected += 1
            return False, math.inf
        H = np.zeros((2, self.n))
        H[0, X], H[0, Y] = sr / ce, -cr / ce
        H[0, YAW] = d * math.sin(e) / (ce * ce)
        H[1, YAW] = -1.0
        nu = np.array([float(offset) + d / ce, wrap_angle(float(heading) - e)])
        return self.update(nu, H, np.diag([sigma_offset**2, sigma_heading**2]), gate)

    def reset_position(self, xy: Sequence[float], sigma: float, antenna_x: float = 0.0) -> None:
        """Re-anchor the position to a fix (after a long run of gated-out fixes). The GNSS error states, when
        carried, restart at 0 with their prior std: a run of rejected fixes means the filter has lost the fixes'
        error, and keeping an error state learned before (e.g. an RTK-float offset) would put the re-anchored
        estimate that far off the returning fixes, to be gated out again."""
        c, s = math.cos(self.x[YAW]), math.sin(self.x[YAW])
        self.x[X] = float(xy[0]) - antenna_x * c
        self.x[Y] = float(xy[1]) - antenna_x * s
        idx = [X, Y]
        g = self.gps_bias_index
        if g is not None:
            self.x[g] = self.x[g + 1] = 0.0
            idx += [g, g + 1]
        self.P[idx, :] = 0.0
        self.P[:, idx] = 0.0
        self.P[X, X] = self.P[Y, Y] = sigma**2
        if g is not None:
            self.P[g, g] = self.P[g + 1, g + 1] = self._gps_bias_sigma0**2

    # ------------------------------------------------------------------ read-out

    @property
    def pose(self) -> np.ndarray:
        return self.x[:3].copy()  # X, Y, YAW are the first three

    @property
    def heading_bias(self) -> float:
        """Estimated compass bias b [rad] (0 without the bias state)."""
        return float(self.x[B]) if self.has_bias else 0.0

    @property
    def gps_bias(self) -> tuple[float, float]:
        """Estimated GNSS position error (g_x, g_y) [m, world frame]; (0, 0) without the states."""
        g = self.gps_bias_index
        return (float(self.x[g]), float(self.x[g + 1])) if g is not None else (0.0, 0.0)

    @property
    def position_sigma(self) -> float:
        """√(trace of the position covariance) [m]."""
        return math.sqrt(max(self.P[X, X] + self.P[Y, Y], 0.0))
