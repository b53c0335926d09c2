"""Labelled synthetic datasets: camera frames of random small fields with their ground-truth path masks.

Layout written by :func:`write_synthetic` (``optnav perception dataset``; read back by
:func:`optnav.perception.network.datasets.load_synthetic`)::

    DIR/images/000000.png   RGB camera frame (camera.width × camera.height)
    DIR/masks/000000.png    path mask, 0 / 255
    DIR/meta/000000.json    pose, field and appearance conditions of the sample
    DIR/dataset.json        how the set was made (n, seed, conditions split, camera)

Condition splits (held out by condition): ``train`` has mild shadows and sparse-to-moderate
weeds; ``heldout`` has only the strongest shadows (plant, robot, bands) and the densest weeds.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np

from optnav.models.camera import CameraConfig
from optnav.sim2d.camera import Conditions, SyntheticCamera
from optnav.sim2d.layouts import row_layout

SPLITS = ("train", "heldout", "all")


def sample_conditions(rng: np.random.Generator, split: str) -> tuple[dict, dict]:
    """Random (field kwargs, appearance kwargs) for one sample of condition split ``split``."""
    if split not in SPLITS:
        raise ValueError(f"conditions split '{split}': expected one of {', '.join(SPLITS)}")
    hard = split == "heldout" or (split == "all" and rng.random() < 0.3)
    field = dict(
        row_spacing=float(rng.uniform(0.9, 1.05)),
        row_length=14.0,
        gap_probability=float(rng.uniform(0.0, 0.2)),
        gap_runs=int(rng.integers(0, 4)),
        gap_run_length=float(rng.uniform(0.3, 1.5)),
        weed_density=float(rng.uniform(8.0, 16.0) if hard else rng.uniform(0.0, 5.0)),
        curvature_amplitude=float(rng.choice([0.0, rng.uniform(0.05, 0.4)])),
        curvature_wavelength=float(rng.uniform(12.0, 40.0)),
        plant_sigma=float(rng.uniform(0.005, 0.03)),
    )
    wb = rng.uniform(0.88, 1.12, 3)
    look = dict(
        growth_days=float(rng.uniform(5.0, 40.0)),
        plant_shadow=float(rng.uniform(0.5, 0.8) if hard else rng.uniform(0.0, 0.45)),
        robot_shadow=float(rng.uniform(0.5, 0.8) if hard else rng.choice([0.0, rng.uniform(0.0, 0.4)])),
        band_shadow=float(rng.uniform(0.45, 0.75) if hard else rng.choice([0.0, rng.uniform(0.0, 0.3)])),
        sun_azimuth=float(rng.uniform(0, 2 * np.pi)),
        sun_elevation=float(rng.uniform(0.45, 1.35)),
        brightness=float(rng.uniform(0.7, 1.3)),
        white_balance=(float(wb[0]), float(wb[1]), float(wb[2])),
        soil_tone=float(rng.uniform(-1.0, 1.0)),
        weed_scale=float(rng.uniform(1.0, 1.8) if hard else rng.uniform(0.6, 1.3)),
        noise=float(rng.uniform(1.0, 5.0)),
    )
    return field, look


def sample_pose(rng: np.random.Generator, field_kw: dict, n_rows: int) -> dict:
    """Random robot pose on a path of a :func:`row_layout` field (sometimes near a row end)."""
    path = int(rng.integers(1, n_rows - 2))
    sp = field_kw["row_spacing"]
    L = field_kw["row_length"]
    forward = bool(rng.random() < 0.5)
    r = rng.random()
    s = rng.uniform(L - 3.5, L - 0.5) if r < 0.15 else (rng.uniform(-1.5, 1.0) if r < 0.25 else rng.uniform(1.0, L - 3.5))
    if not forward:
        s = L - s
    y = (path + 0.5) * sp + rng.uniform(-0.2, 0.2)
    y += field_kw["curvature_amplitude"] * math.sin(2 * math.pi * s / field_kw["curvature_wavelength"])
    yaw = (0.0 if forward else math.pi) + float(np.clip(rng.normal(0, math.radians(7)), -0.35, 0.35))
    return dict(
        x=float(s), y=float(y), yaw=float(yaw),
        roll=float(rng.normal(0, math.radians(2.0))), pitch=float(rng.normal(0, math.radians(2.0))),
    )


def make_sample(seed: int, split: str, cam_cfg: CameraConfig) -> tuple[np.ndarray, np.ndarray, dict]:
    """One synthetic (image RGB uint8, mask bool, metadata) from ``seed``."""
    rng = np.random.default_rng(seed)
    field_kw, look = sample_conditions(rng, split)
    n_rows = 10
    fld = row_layout(n_rows=n_rows, seed=int(rng.integers(2**31)), **field_kw)
    pose = sample_pose(rng, field_kw, n_rows)
    cam = SyntheticCamera(fld, cam_cfg, seed=int(rng.integers(2**31)), conditions=Conditions(**look))
    img, mask = cam.render(pose["x"], pose["y"], pose["yaw"], pose["roll"], pose["pitch"])
    meta = dict(seed=int(seed), split=split, pose=pose, field=field_kw, conditions=cam.conditions.as_dict())
    return img, mask, meta


def _png(path: Path, image: np.ndarray) -> None:
    """Write ``image`` as PNG (``cv2.imencode``, then a Python write: a full disk raises its
    OSError, where ``cv2.imwrite`` would only return False)."""
    ok, buf = cv2.imencode(".png", image)
    if not ok:
        raise ValueError(f"cannot encode '{path}' as PNG")
    path.write_bytes(buf.tobytes())


def write_synthetic(out: Path, n: int, seed: int = 0, split: str = "all", cam_cfg: CameraConfig | None = None,
                    progress: bool = True) -> Path:
    """Write ``n`` samples to the new or empty folder ``out`` (layout in the module docstring).

    All or nothing (:func:`optnav.files.staged_dir`): the set is written beside ``out`` and
    moved into place when whole, so a full disk or an interrupt leaves ``out`` as it was. A
    folder that holds anything is refused (:class:`~optnav.config.ConfigError` naming what it
    holds) before anything is written: a dataset never replaces or mixes into other files.
    """
    from tqdm import tqdm

    from optnav.config import ConfigError
    from optnav.files import staged_dir

    if n < 1:
        raise ValueError(f"--n {n}: need at least one sample")
    out = Path(out)
    held = sorted(q.name for q in out.iterdir()) if out.is_dir() else []
    if held:
        shown = ", ".join(held[:3]) + (f", … ({len(held)} in all)" if len(held) > 3 else "")
        raise ConfigError(f"--out '{out}' is not empty ({shown}); a dataset is written into a new or empty folder")
    cam_cfg = cam_cfg or CameraConfig()
    seeds = np.random.default_rng(seed).integers(0, 2**31 - 1, n)
    with staged_dir(out) as stage:
        for sub in ("images", "masks", "meta"):
            (stage / sub).mkdir(parents=True, exist_ok=True)
        for i in tqdm(range(n), desc=f"dataset {split}", disable=not progress, unit="img"):
            img, mask, meta = make_sample(int(seeds[i]), split, cam_cfg)
            name = f"{i:06d}"
            _png(stage / "images" / f"{name}.png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
            _png(stage / "masks" / f"{name}.png", mask.astype(np.uint8) * 255)
            (stage / "meta" / f"{name}.json").write_text(json.dumps(meta))
        info = dict(kind="optnav-synthetic", n=n, seed=seed, split=split, camera=cam_cfg.model_dump())
        (stage / "dataset.json").write_text(json.dumps(info, indent=1))
    return out
