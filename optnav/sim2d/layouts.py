"""Small row layouts for camera datasets and geometry tests.

:class:`RowLayout` carries the attributes of ``optnav.sim2d.field.Field`` that the camera
reads (``row_lines``, ``plants``, ``plant_row``, ``plant_radius``, ``weeds``, ``bounds``,
``row_direction``), so the renderer accepts either. Rows run along world +x, row ``i`` at
y = i · spacing, optionally with a lateral sine bend.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RowLayout:
    row_lines: np.ndarray  # (n_rows, M, 2) world [m]
    plants: np.ndarray  # (P, 2)
    plant_row: np.ndarray  # (P,) int, 0-based row index
    plant_radius: float
    weeds: np.ndarray  # (Q, 2)
    bounds: tuple[float, float, float, float]
    row_direction: np.ndarray  # (2,)
    row_spacing: float

    @property
    def n_rows(self) -> int:
        return int(self.row_lines.shape[0])


def row_layout(
    n_rows: int = 8,
    row_spacing: float = 0.97,
    row_length: float = 20.0,
    plant_spacing: float = 0.10,
    plant_sigma: float = 0.01,
    gap_probability: float = 0.02,
    gap_runs: int = 0,
    gap_run_length: float = 1.0,
    weed_density: float = 0.5,
    curvature_amplitude: float = 0.0,
    curvature_wavelength: float = 40.0,
    headland: float = 5.0,
    seed: int = 0,
) -> RowLayout:
    """Rows from x = 0 to ``row_length`` [m]; ``weed_density`` weeds per m² over the whole area."""
    if n_rows < 2:
        raise ValueError(f"n_rows = {n_rows}: need at least 2 rows")
    rng = np.random.default_rng(seed)
    xs = np.arange(0.0, row_length + 1e-9, 0.05)
    bend = curvature_amplitude * np.sin(2 * np.pi * xs / curvature_wavelength)
    lines = np.stack([np.stack([xs, i * row_spacing + bend], axis=-1) for i in range(n_rows)])

    px = np.arange(plant_spacing / 2, row_length, plant_spacing)
    plants, rows = [], []
    for i in range(n_rows):
        keep = rng.random(px.size) >= gap_probability
        for _ in range(gap_runs):
            a = rng.uniform(0, row_length)
            keep &= ~((px > a) & (px < a + gap_run_length))
        x = px[keep] + rng.normal(0, plant_sigma, keep.sum())
        y = i * row_spacing + curvature_amplitude * np.sin(2 * np.pi * x / curvature_wavelength)
        y = y + rng.normal(0, plant_sigma, keep.sum())
        plants.append(np.stack([x, y], axis=-1))
        rows.append(np.full(keep.sum(), i))
    plants_a = np.concatenate(plants) if plants else np.zeros((0, 2))
    xmin, xmax = -headland, row_length + headland
    ymin, ymax = -row_spacing, n_rows * row_spacing
    n_weeds = rng.poisson(weed_density * (xmax - xmin) * (ymax - ymin))
    weeds = np.stack([rng.uniform(xmin, xmax, n_weeds), rng.uniform(ymin, ymax, n_weeds)], axis=-1)
    return RowLayout(
        row_lines=lines,
        plants=plants_a,
        plant_row=np.concatenate(rows).astype(int),
        plant_radius=0.06,
        weeds=weeds,
        bounds=(xmin, ymin, xmax, ymax),
        row_direction=np.array([1.0, 0.0]),
        row_spacing=row_spacing,
    )
