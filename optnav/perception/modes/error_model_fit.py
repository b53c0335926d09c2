"""Fit the perception error model (:mod:`optnav.perception.modes.error_model`) to a real-image evaluation.

From a checkpoint's CRDLD evaluation: the *signed* centre-lane residuals of every image
(prediction − label, with the same centre-lane definition and the same side-tolerant scoring of
tie frames as ``perception eval``'s headline, :func:`optnav.perception.network.evaluate.tolerant_truth`;
the strict residuals' statistics are stored beside) and the share of images with no path. The
image residuals (heading [deg] from the image vertical, bottom offset [fraction of width])
are carried to the ground through the paper's camera (:class:`~optnav.models.camera.CameraConfig`
defaults: ZED2, 1.5 m, 25° tilt): the lane through the bottom-row point and the mid-height
point is unprojected, and its lateral offset at the robot origin [m] and heading [rad] are the
ground residuals. *Assumption*, stated: CRDLD's camera is not the paper's; its pixels are read
as if they were (same field of view fractions), which keeps the error's share of the view.

Stored (JSON, :data:`optnav.perception.modes.error_model.DEFAULT_MODEL`): the empirical quantiles of
both ground residuals (their marginals, tails included), their rank correlation, the no-path
rate, the image-space statistics the fit came from, and where it came from (weights, images).
How long an error persists cannot be measured from single images: the persistence time is a
scenario key (``perception.error_model_tau``) with a stated assumption, not a fitted number.

torch is imported only by :func:`crdld_residuals` (the evaluation); fitting and storing are NumPy.
"""

from __future__ import annotations

import json
import math
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from optnav.models.camera import CameraConfig, CameraModel

N_QUANTILES = 101  # stored quantile levels, 0 … 1 (the extremes are the sample min / max)


def crdld_residuals(split_dir: Path, weights: Path, limit: int | None = None) -> dict:
    """Signed centre-lane residuals (prediction − label) of a CRDLD split with ``weights``.

    Returns {'heading_deg': (N,), 'offset_frac': (N,), 'heading_deg_strict': (N,), 'offset_frac_strict': (N,),
    'tie_frames': int, 'tie_scored_on_other_band': int, 'images': int, 'no_path': int, 'weights': str, 'dataset': str,
    'weights_sha256': str}; images whose prediction has no path are counted, not in the arrays. The residuals the model
    is fitted to are the side-tolerant ones (a tie frame scored on either band, :func:`~optnav.perception.network.evaluate.tolerant_truth`);
    the ``*_strict`` ones (the labels' band everywhere) are kept beside.
    """
    from optnav.perception.network.evaluate import evaluate_crdld

    res = evaluate_crdld(Path(split_dir), Path(weights), limit=limit)  # the centre-lane measure `perception eval` reports
    ok = [f for f in res["frames"] if f["ok"]]
    col = lambda k: np.asarray([f[k] for f in ok], float)  # noqa: E731
    return {"heading_deg": col("heading_residual_deg"), "offset_frac": col("offset_residual_frac"),
            "heading_deg_strict": col("heading_residual_strict_deg"), "offset_frac_strict": col("offset_residual_strict_frac"),
            "tie_frames": int(res["tie_frames"]), "tie_scored_on_other_band": int(res["tie_scored_on_other_band"]),
            "images": int(res["images"]), "no_path": int(res["no_path_frames"]), "weights": str(weights), "dataset": str(split_dir),
            "weights_sha256": file_sha256(weights)}


def file_sha256(path: Path) -> str:
    """SHA-256 (hex) of a file: which checkpoint a model was fitted to, whatever its name."""
    import hashlib

    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def image_to_ground(heading_deg: np.ndarray, offset_frac: np.ndarray, camera: CameraConfig | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """Image centre-lane residuals → ground, through the camera model (see the module doc):
    (lateral offset [m], + = left, and heading [rad], + = turns left, of the residual lane at the
    pivot; the pivot's distance ahead of the robot origin [m]: where the image's bottom row
    meets the straight-ahead lane — the eval measures its offset there)."""
    model = CameraModel.from_config(camera or CameraConfig())
    W, H = model.width, model.height
    th = np.radians(np.asarray(heading_deg, float))
    f = np.asarray(offset_frac, float)
    yb, ym = H - 1.0, 0.5 * H
    ub = (W - 1) / 2.0 + f * W
    um = ub + np.tan(th) * (yb - ym)  # + heading leans right going up
    uv = np.stack([np.stack([ub, np.full_like(ub, yb)], -1), np.stack([um, np.full_like(um, ym)], -1)], axis=-2)
    xy, ok = model.unproject(uv)
    if not ok.all():
        raise ValueError("camera: the image's bottom and mid-height rows must both see the ground")
    # the straight-ahead lane (zero residual) maps to y = 0; the residual lane's line in the robot frame
    (x0, y0), (x1, y1) = np.moveaxis(xy[..., 0, :], -1, 0), np.moveaxis(xy[..., 1, :], -1, 0)
    heading = np.arctan2(y1 - y0, x1 - x0)
    pivot = float(model.unproject(np.array([(W - 1) / 2.0, yb]))[0][0])
    offset = y0 + (pivot - x0) * np.tan(heading)
    return offset, heading, pivot


def _abs_stats(a: np.ndarray) -> dict:
    a = np.abs(np.asarray(a, float))
    if a.size == 0:
        return {"mean": math.nan, "median": math.nan, "p90": math.nan}
    return {"mean": float(a.mean()), "median": float(np.median(a)), "p90": float(np.quantile(a, 0.9))}


def statistics(heading_deg, offset_frac, no_path: int, images: int) -> dict:
    """What ``perception eval`` reports, from signed residuals: |heading| [deg] and |offset|
    [fraction of width] mean / median / p90, signed means, and the no-path rate."""
    return {
        "heading_error_deg": _abs_stats(heading_deg), "offset_error_frac": _abs_stats(offset_frac),
        "heading_bias_deg": float(np.mean(heading_deg)) if len(heading_deg) else math.nan,
        "offset_bias_frac": float(np.mean(offset_frac)) if len(offset_frac) else math.nan,
        "no_path_rate": no_path / images if images else math.nan,
    }


def fit(residuals: dict, camera: CameraConfig | None = None) -> dict:
    """The error model's parameters (JSON-ready) from :func:`crdld_residuals`' output."""
    h, f = np.asarray(residuals["heading_deg"], float), np.asarray(residuals["offset_frac"], float)
    if h.size < 10:
        raise ValueError(f"{h.size} images with a path: too few to fit an error model (need ≥ 10)")
    off_m, head_rad, pivot = image_to_ground(h, f, camera)
    levels = np.linspace(0.0, 1.0, N_QUANTILES)
    from scipy.stats import spearmanr

    rho_s = float(spearmanr(off_m, head_rad).statistic)
    return {
        "kind": "optnav perception error model",
        "fitted": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "source": {"weights": Path(residuals["weights"]).name, "dataset": residuals["dataset"],
                   "images": residuals["images"], "with_path": int(h.size), "no_path": residuals["no_path"],
                   **({"weights_sha256": residuals["weights_sha256"]} if "weights_sha256" in residuals else {})},
        "camera": "optnav CameraConfig defaults (the paper's ZED2 at 1.5 m, 25 deg tilt) — assumed for CRDLD pixels",
        "no_path_rate": residuals["no_path"] / residuals["images"],
        "pivot_x_m": pivot,
        # Gaussian-copula correlation from Spearman's rho (Pearson of the latent normals)
        "copula_correlation": float(2.0 * math.sin(math.pi * rho_s / 6.0)),
        "levels": levels.tolist(),
        "offset_m_quantiles": np.quantile(off_m, levels).tolist(),
        "heading_rad_quantiles": np.quantile(head_rad, levels).tolist(),
        "scoring": ("side-tolerant: a frame whose labelled line lies within 3 % of the width of the bottom centre (a tie) "
                    "is scored on whichever band beside that line the prediction overlaps more"
                    + (f"; {residuals['tie_frames']} tie frames, {residuals['tie_scored_on_other_band']} on the other band"
                       if "tie_frames" in residuals else "")),
        "real_image_statistics": statistics(h, f, residuals["no_path"], residuals["images"]),
        **({"real_image_statistics_strict": statistics(np.asarray(residuals["heading_deg_strict"], float),
                                                       np.asarray(residuals["offset_frac_strict"], float), residuals["no_path"], residuals["images"])}
           if "heading_deg_strict" in residuals else {}),
        "real_ground_statistics": {"offset_m": _abs_stats(off_m), "heading_deg": _abs_stats(np.degrees(head_rad))},
    }


def save(params: dict, path: Path) -> Path:
    path = Path(path)
    path.write_text(json.dumps(params, indent=1) + "\n")
    return path
