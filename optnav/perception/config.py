"""Configuration of the visual path-perception pipeline (the camera itself: :mod:`optnav.models.camera`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator, model_validator

from optnav.config import Section, check_choice

CHECKPOINTS = Path(__file__).resolve().parent / "checkpoints"  # the shipped U-Net weights
DEFAULT_WEIGHTS = {"synthetic": CHECKPOINTS / "unet_small.pt", "crdld": CHECKPOINTS / "unet_crdld.pt"}
CRDLD = "crdld"  # the real images' folder under the data root (optnav.files.data_root: --data-root, $OPTNAV_DATA)
ERROR_MODELS = Path(__file__).resolve().parent  # the shipped error-model fits (error_model_crdld*.json)
DEFAULT_ERROR_MODEL = ERROR_MODELS / "error_model_crdld.json"  # the fit of the shipped unet_crdld.pt


@dataclass(frozen=True)
class PerceptionMode:
    """One way a navigator perceives the path: a value of ``perception.mode``."""

    title: str  # how figures and tables name it
    impl: str  # "module:Class", built as Class(camera, perception[, seed=…])
    seeded: bool  # draws its errors from a random stream (reseeded per episode)
    reads: str  # what its ``process`` takes: "frame" (a CameraFrame) or "image" (its pixels)
    error_scale: float | None  # its errors against the error model's fit: 1 = the fit's own, 0 = none, None = error_model_scale
    description: str


PERCEPTION_MODES: dict[str, PerceptionMode] = {
    "unet": PerceptionMode("U-Net", "optnav.perception.runtime.pipeline:PathPerception", False, "image", 1.0,
                           "the network on the camera image"),
    "oracle": PerceptionMode("oracle perception", "optnav.perception.modes.oracle:OraclePerception", True, "frame", 0.0,
                             "the ground-truth mask"),
    "error-model": PerceptionMode("error-model perception", "optnav.perception.modes.error_model:ErrorModelPerception", True, "frame",
                                  None, "the ground-truth mask + real-image errors, optnav.perception.modes.error_model; no torch"),
}
"""The perception modes, listed once: the config's choices, the navigators' dispatch, the figures' names."""


ERROR_MODEL_KEYS = ("levels", "offset_m_quantiles", "heading_rad_quantiles", "no_path_rate", "copula_correlation")
"""What a fitted error model JSON must hold (:func:`optnav.perception.modes.error_model.load_model`)."""


def error_model_path(value: str) -> Path:
    """The error-model JSON ``perception.error_model`` names: '' = :data:`DEFAULT_ERROR_MODEL`; a
    path (absolute, or relative to the working folder); else a bare file name of a shipped fit in
    ``optnav/perception/`` (e.g. ``error_model_crdld_b06af14.json``, the calibrated scenarios')."""
    if not value:
        return DEFAULT_ERROR_MODEL
    p = Path(value)
    if not p.is_file() and p.name == value and (ERROR_MODELS / value).is_file():
        return ERROR_MODELS / value
    return p


def crdld_root(data_root: str | Path | None = None) -> Path:
    """The CRDLD folder (``train/``, ``val/``) under the data root; ConfigError naming it if missing."""
    from optnav.files import dataset_dir

    return dataset_dir(CRDLD, data_root)


def __getattr__(name: str):
    if name == "CRDLD_ROOT":  # the old constant, resolved when read (where the data is may change)
        from optnav.files import data_root

        root, _ = data_root()
        return (root if root is not None else Path("data")) / CRDLD
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class PerceptionConfig(Section):
    """Mask → ground pipeline (bird's-eye view, Canny, 2nd-order boundaries, goal, obstacles)."""

    mode: str = Field("unet", description="; ".join(f"'{k}': {m.description}" for k, m in PERCEPTION_MODES.items()))
    weights: str = Field("", description="U-Net checkpoint path ('' = the shipped synthetic checkpoint)")
    backend: str = Field("opencv", pattern="^(opencv|onnx|torch|auto)$", description="U-Net inference: 'opencv' (cv2.dnn on the network exported to ONNX), 'onnx' (ONNX Runtime), 'torch', or 'auto' (ONNX Runtime when installed); optnav bench perception --backend compares them")
    bev_x_min: float = Field(-0.1, ge=-2.0, le=5.0, description="bird's-eye view near edge, ahead of the camera foot [m]")
    bev_x_max: float = Field(2.46, gt=0.0, le=20.0, description="bird's-eye view far edge, ahead of the camera foot [m]")
    bev_half_width: float = Field(1.2, gt=0.1, le=10.0, description="bird's-eye view half width [m]")
    bev_width: int = Field(96, ge=16, le=2048, description="bird's-eye view width [px] (network input)")
    bev_height: int = Field(128, ge=16, le=2048, description="bird's-eye view height [px] (network input)")
    goal_distance: float = Field(2.0, gt=0.0, le=20.0, description="goal on the centreline this far ahead of the robot [m] (paper: 2.0)")
    n_obstacles: int = Field(16, ge=2, le=512, description="obstacle points sampled along each boundary")
    max_obstacles: int = Field(64, ge=2, le=2048, description="fixed size of the padded obstacle array")
    min_edge_pixels: int = Field(20, ge=3, le=100000, description="fewer edge pixels on a side → no path")
    min_path_width: float = Field(0.45, gt=0.0, le=10.0, description="narrower mean path → no path [m]")
    max_path_width: float = Field(1.6, gt=0.0, le=20.0, description="wider mean path → no path [m]")
    canny_low: int = Field(50, ge=0, le=255, description="Canny lower hysteresis threshold")
    canny_high: int = Field(150, ge=0, le=255, description="Canny upper hysteresis threshold")
    threshold: float = Field(0.5, gt=0.0, lt=1.0, description="path probability threshold")
    fit_backend: Literal["compiled", "numpy"] = Field(
        "compiled", description="boundary fit of a mask: 'compiled' (the left / right edge pixels by a numba kernel, the same "
        "pixels; the parabolas by OpenCV's QR least squares, the same to round-off); 'numpy' (the reference: Sobel images, "
        "np.nonzero, np.polyfit's SVD least squares)")
    oracle_noise: float = Field(0.0, ge=0.0, le=1.0, description="oracle: lateral jitter of the mask boundaries [m]")
    oracle_dropout: float = Field(0.0, ge=0.0, le=1.0, description="oracle: probability a frame reports no path")
    error_model: str = Field("", description="error-model: fitted parameters JSON ('' = the shipped perception/error_model_crdld.json, the fit of the shipped CRDLD checkpoint; a bare name = a shipped fit in optnav/perception/, e.g. error_model_crdld_b06af14.json)")
    error_model_tau: float = Field(1.6, gt=0.0, le=600.0, description="error-model: persistence (OU time constant) of the offset / heading errors [s]; an assumption: half the 3.2 s the robot takes to cross the 2.56 m bird's-eye view at 0.8 m/s")
    error_model_no_path_tau: float = Field(1.6, gt=0.0, le=600.0, description="error-model: mean length of a no-path episode [s] (same assumption)")
    error_model_scale: float = Field(1.0, ge=0.0, le=10.0, description="error-model: how many times the fitted network's errors the camera makes (s); every offset and heading draw and the no-path rate are multiplied by s: 1 = the fitted network (CRDLD checkpoint), 0 = exactly the oracle, 0.5 = a network half as wrong on every frame")

    @field_validator("mode")
    @classmethod
    def _known_mode(cls, v: str) -> str:
        return check_choice(v, PERCEPTION_MODES, "perception mode")

    @property
    def error_scale(self) -> float:
        """How large this mode's errors are against the error model's fit (:data:`PERCEPTION_MODES`)."""
        own = PERCEPTION_MODES[self.mode].error_scale
        return self.error_model_scale if own is None else own

    @field_validator("weights")
    @classmethod
    def _weights_file(cls, v: str) -> str:
        if not v:
            return v
        p = Path(v).expanduser()
        if not p.is_file():
            raise ValueError("no such file (a checkpoint written by `optnav perception train`; '' = the shipped one)")
        try:
            with open(p, "rb") as fh:
                magic = fh.read(4)
        except OSError as exc:
            raise ValueError(f"cannot be read ({exc.strerror})") from None
        if magic != b"PK\x03\x04":  # torch.save writes a zip archive; anything else is not a checkpoint
            raise ValueError("is not a PyTorch checkpoint (not a torch.save zip archive)")
        return v

    @field_validator("error_model")
    @classmethod
    def _model_file(cls, v: str) -> str:
        if v and not error_model_path(v).is_file():
            raise ValueError("no such file (a JSON written by `optnav perception error-model --fit`, or a shipped fit's name)")
        if v:
            import json

            try:
                params = json.loads(error_model_path(v).read_text())
            except (OSError, ValueError) as exc:
                raise ValueError(f"is not a readable error-model JSON ({' '.join(str(exc).split())})") from None
            missing = [k for k in ERROR_MODEL_KEYS if not isinstance(params, dict) or k not in params]
            if missing:
                raise ValueError(f"lacks key(s) {', '.join(missing)} (refit with `optnav perception error-model --fit`)")
        return v

    @model_validator(mode="after")
    def _ranges(self) -> "PerceptionConfig":
        if self.bev_x_max <= self.bev_x_min:
            raise ValueError(f"perception.bev_x_max = {self.bev_x_max} must exceed bev_x_min = {self.bev_x_min}")
        if self.max_path_width <= self.min_path_width:
            raise ValueError("perception.max_path_width must exceed min_path_width")
        if 2 * self.n_obstacles > self.max_obstacles:
            raise ValueError(
                f"perception.max_obstacles = {self.max_obstacles} must hold 2 × n_obstacles = {2 * self.n_obstacles}"
            )
        if self.canny_low > self.canny_high:
            raise ValueError("perception.canny_low must not exceed canny_high")
        return self
