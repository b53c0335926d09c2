"""Error-model perception (``perception.mode = "error-model"``): the pipeline on the
ground-truth mask, then the errors a real camera + network makes, drawn over time. No torch.

The true lane of each frame (the oracle's :class:`~optnav.perception.runtime.pipeline.MaskToPath` on
the rendered ground-truth mask) is moved by a lateral offset o [m] and turned by a heading
error h [rad] about the pivot c = (``pivot_x_m``, 0), the ground point of the image's bottom
row where the real-image offsets were measured (every point p → c + R(h)(p − c) + (0, o):
goal, centreline, boundary obstacles), and a frame reports no path while a no-path episode lasts.

Where the numbers come from (the fitted JSON, :data:`DEFAULT_MODEL`; refit it with
``optnav perception error-model --fit DIR``, see :mod:`optnav.perception.modes.error_model_fit`):

* **size and tails**: o and h have exactly the empirical distributions (stored quantiles) of
  the real-image residuals of a checkpoint's CRDLD evaluation, mapped to the ground;
* **joint**: a Gaussian copula with the residuals' rank correlation;
* **persistence**: each latent normal is a stationary AR(1) (Ornstein–Uhlenbeck sampled at
  the frame times), φ = exp(−Δt / τ), τ = ``perception.error_model_tau``. Single images cannot
  give τ; it is an assumption (README "Perception error model"): an error caused by something
  on the ground (a shadow, a weed patch) lasts while it is in the bird's-eye view, whose
  2.56 m depth the robot crosses in 3.2 s at the paper's 0.8 m/s — on average half of that;
* **no path**: a two-state Markov chain with the evaluation's no-path rate as its stationary
  share and mean episode length ``perception.error_model_no_path_tau`` (same assumption);
* **scale** s = ``perception.error_model_scale`` (default 1, the fitted network): every offset
  and heading draw is multiplied by s, and so is the no-path rate (min(s·p, 1)). s is "a network
  s times as wrong as the fitted one on every frame" — same tails' shape, same persistence, same
  draws (common random numbers across s). The no-path rate is scaled too, not kept: a no-path
  frame is the same network's largest error (a mask too broken for two boundaries), it shrinks
  with the others (an assumption, the simplest one), and s = 0 is then exactly the oracle (no
  perturbation, no no-path episode; the draws are still made, so the stream does not depend on s).

Every frame draws 2 normals and 1 uniform from one stream seeded by the scenario seed, so
the sequence does not depend on the outcomes.
"""

from __future__ import annotations

import json
import math
from functools import lru_cache

import numpy as np
from scipy.special import ndtr

from optnav.models.camera import CameraConfig
from optnav.perception.config import DEFAULT_ERROR_MODEL, ERROR_MODEL_KEYS, PerceptionConfig, error_model_path
from optnav.perception.runtime.pipeline import mask_255, MaskToPath, PerceptionResult, no_path

DEFAULT_MODEL = DEFAULT_ERROR_MODEL  # the fit of the shipped CRDLD checkpoint


@lru_cache(maxsize=8)
def load_model(path: str = "") -> dict:
    """The fitted parameters (see :mod:`optnav.perception.modes.error_model_fit`) of the file ``path``
    names (:func:`optnav.perception.config.error_model_path`; '' = the shipped fit)."""
    p = error_model_path(path)
    try:
        params = json.loads(p.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"perception.error_model = '{p}': cannot read the error-model JSON ({e})") from None
    for key in ERROR_MODEL_KEYS:
        if key not in params:
            raise ValueError(f"perception.error_model = '{p}': missing key '{key}' (refit with `optnav perception error-model --fit`)")
    return params


class ErrorProcess:
    """The time-correlated (offset [m], heading [rad], no-path) sequence of the model."""

    def __init__(self, params: dict, tau: float, no_path_tau: float, seed: int = 0, scale: float = 1.0) -> None:
        if not (math.isfinite(scale) and scale >= 0.0):
            raise ValueError(f"error-model scale = {scale}: must be a finite number >= 0")
        self.levels = np.asarray(params["levels"], float)
        self.q_off = np.asarray(params["offset_m_quantiles"], float)
        self.q_head = np.asarray(params["heading_rad_quantiles"], float)
        rho = float(np.clip(params["copula_correlation"], -0.999, 0.999))
        self.chol = np.linalg.cholesky(np.array([[1.0, rho], [rho, 1.0]]))
        self.scale = float(scale)
        self.p_np = min(1.0, self.scale * float(params["no_path_rate"]))
        self.tau, self.no_path_tau = float(tau), float(no_path_tau)
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0xE1313]))
        self.z: np.ndarray | None = None
        self.t: float | None = None
        self.blind = False

    def step(self, t: float) -> tuple[float, float, bool]:
        """(offset [m], heading [rad], no path) of the frame at time ``t`` [s]."""
        n = self.chol @ self.rng.standard_normal(2)
        u = float(self.rng.random())
        p = self.p_np
        if self.z is None:
            self.z = n
            self.blind = u < p
        else:
            dt = max(t - self.t, 0.0)
            phi = math.exp(-dt / self.tau)
            self.z = phi * self.z + math.sqrt(1.0 - phi * phi) * n
            leave = 1.0 - math.exp(-dt / self.no_path_tau)
            enter = min(1.0, leave * p / (1.0 - p)) if p < 1.0 else 1.0
            self.blind = (u >= leave) if self.blind else (u < enter)
        self.t = t
        c = ndtr(self.z)
        off = self.scale * float(np.interp(c[0], self.levels, self.q_off))
        head = self.scale * float(np.interp(c[1], self.levels, self.q_head))
        return off, head, self.blind


def perturbed(res: PerceptionResult, offset: float, heading: float, pivot_x: float = 0.0) -> PerceptionResult:
    """``res`` with every point turned by ``heading`` [rad] about (``pivot_x``, 0) [m, robot
    frame] and moved ``offset`` [m] to the left; ``res`` itself when both are 0 (bit-exact)."""
    if offset == 0.0 and heading == 0.0:
        return res
    c, s = math.cos(heading), math.sin(heading)

    def move(p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, float)
        x = p[..., 0] - pivot_x
        return np.stack([pivot_x + c * x - s * p[..., 1], s * x + c * p[..., 1] + offset], axis=-1)

    # one pass over every point (goal, centreline, boundary points, the lane's point at the origin):
    # the same element-wise operations as one call each
    n, k = res.n_obstacles, len(res.centerline)
    pts = np.concatenate([np.reshape(res.goal_xy, (1, 2)), res.centerline, res.obstacles[:n], [[0.0, res.lateral_offset]]])
    moved = move(pts)
    obs = res.obstacles.copy()
    obs[:n] = moved[1 + k : 1 + k + n]
    at_origin = moved[-1]
    return PerceptionResult(
        True, "", moved[0], moved[1 : 1 + k], obs, res.n_obstacles,
        float(at_origin[1] - at_origin[0] * math.tan(res.heading_error + heading)), res.heading_error + heading,
        res.width, res.timings, res.mask,
    )


class ErrorModelPerception:
    """Callable on a :class:`~optnav.messages.CameraFrame` (needs its ground-truth ``mask``)."""

    def __init__(self, camera: CameraConfig | None = None, cfg: PerceptionConfig | None = None, seed: int = 0):
        self.to_path = MaskToPath(camera, cfg)
        self.cfg = self.to_path.cfg
        self.params = load_model(self.cfg.error_model)
        self.pivot_x = float(self.params.get("pivot_x_m", 0.0))
        self.reseed(seed)

    def reseed(self, seed: int) -> None:
        """Start the error sequence afresh from ``seed`` (one per episode)."""
        self.process_ = ErrorProcess(self.params, self.cfg.error_model_tau, self.cfg.error_model_no_path_tau, seed,
                                     scale=self.cfg.error_model_scale)

    def process(self, frame) -> PerceptionResult:
        if frame.mask is None:
            raise ValueError("error-model perception needs CameraFrame.mask (render the camera with ground truth)")
        offset, heading, blind = self.process_.step(float(frame.t))
        m = np.asarray(frame.mask)
        bev = self.to_path.bev.warp(mask_255(m)) > 127
        res = self.to_path(bev)
        if not res.ok:
            return res
        if blind:
            return no_path("no path: error model (real-image no-path rate)", self.cfg.max_obstacles, res.timings, bev)
        return perturbed(res, offset, heading, self.pivot_x)


def model_statistics(params: dict, tau: float, no_path_tau: float, rate_hz: float = 10.0, seconds: float = 20_000.0,
                     seed: int = 0, scale: float = 1.0) -> dict:
    """Statistics of the model's own sequence (``seconds`` of frames at ``rate_hz``), in the
    terms of ``real_ground_statistics``: |offset| [m] and |heading| [deg] mean / median / p90,
    the no-path rate, and the lag correlation of the offset one τ apart (e⁻¹ for an OU latent);
    ``scale``: the model at ``perception.error_model_scale``."""
    proc = ErrorProcess(params, tau, no_path_tau, seed, scale=scale)
    n = int(seconds * rate_hz)
    out = np.array([proc.step(k / rate_hz) for k in range(n)])
    off, head, blind = out[:, 0], out[:, 1], out[:, 2] > 0.5

    def stats(a):
        a = np.abs(a)
        return {"mean": float(a.mean()), "median": float(np.median(a)), "p90": float(np.quantile(a, 0.9))}

    lag = max(1, int(round(tau * rate_hz)))
    ranks = np.argsort(np.argsort(off))  # rank (Spearman) correlation: the marginals are not normal
    return {
        "offset_m": stats(off), "heading_deg": stats(np.degrees(head)), "no_path_rate": float(blind.mean()),
        "offset_rank_correlation_at_tau": float(np.corrcoef(ranks[:-lag], ranks[lag:])[0, 1]),
        "frames": n, "rate_hz": rate_hz,
    }
