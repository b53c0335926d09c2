"""Training augmentation (albumentations): one recipe for the real and the synthetic checkpoints.

Geometry (image and mask together, nearest-neighbour for the mask): horizontal flip, affine
(scale, rotation, shift — the camera's yaw, roll and position in the row), perspective (its
pitch and height). Photometric (image only; domain randomisation for the renders, field
conditions for CRDLD): brightness/contrast/gamma, hue/saturation, colour temperature, cast
shadows, sun flare, motion and Gaussian blur, sensor noise, JPEG compression. The field
conditions CRDLD lists (shadows, flare, blur from a moving robot) are the ones drawn here.

The ranges are albumentations' defaults or tighter unless noted; geometry is milder in the
bird's-eye view (±3° yaw, ±5 % shift, no scale or perspective: the homography fixes them);
measured synthetic held-out IoU 94.1 % with these, 93.5 % with ±8° rotation and ±10 % scale (README).

CRDLD's path masks can follow the geometry instead of being warped (:func:`augment_batch`
``lines``): the labelled row lines ride along as keypoints and the band either side of the
augmented image's bottom centre is derived again; the training then uses a black border, as a
mirrored one would show mirrored rows the masks would have to pair up.
"""

from __future__ import annotations

import albumentations as A
import cv2
import numpy as np


BORDERS = {"reflect": cv2.BORDER_REFLECT_101, "constant": cv2.BORDER_CONSTANT}


def make_augment(view: str, seed: int, min_scale: float = 0.95, border: str = "reflect") -> A.Compose:
    """A seeded albumentations pipeline for ``view`` ('image' = perspective, 'birdseye').

    ``min_scale``: the perspective view's smallest zoom (scale range ``min_scale`` .. 1.25; < 1
    zooms out: a narrower path and more rows in view). ``border``: what the geometry shows
    beyond the image's edge — ``"reflect"`` (mirrored content) or ``"constant"`` (black; no
    mirrored row lines, which a derived path mask would otherwise have to pair up). Keypoints
    (x, y) [px] with a ``line_id`` label move with the geometry (:func:`augment_batch` ``lines``)."""
    if border not in BORDERS:
        raise ValueError(f"augmentation border = {border!r}: expected {' or '.join(map(repr, BORDERS))}")
    bm = BORDERS[border]
    if view not in ("image", "birdseye"):
        raise ValueError(f"augmentation view = {view!r}: expected 'image' or 'birdseye'")
    if not 0.1 <= min_scale <= 1.25:
        raise ValueError(f"augmentation min_scale = {min_scale!r}: allowed 0.1 to 1.25")
    persp = view == "image"
    if persp:
        geometry = [
            A.HorizontalFlip(p=0.5),
            A.Affine(scale=(min_scale, 1.25), rotate=(-12, 12), translate_percent={"x": (-0.1, 0.1), "y": (0.0, 0.0)},
                     border_mode=bm, p=0.7),
            A.Perspective(scale=(0.02, 0.06), border_mode=bm, p=0.3),
        ]
    else:  # the homography fixes scale and pitch: only the robot's yaw and place in the row vary
        geometry = [
            A.HorizontalFlip(p=0.5),
            A.Affine(rotate=(-3, 3), translate_percent={"x": (-0.05, 0.05), "y": (0.0, 0.0)},
                     border_mode=bm, p=0.5),
        ]
    photometric = [
        A.RandomBrightnessContrast(brightness_limit=0.3, contrast_limit=0.3, p=0.7),
        A.RandomGamma(gamma_limit=(70, 140), p=0.3),
        A.HueSaturationValue(hue_shift_limit=12, sat_shift_limit=30, val_shift_limit=20, p=0.5),
        A.PlanckianJitter(p=0.3),
        A.RandomShadow(shadow_roi=(0, 0.2, 1, 1), num_shadows_limit=(1, 3), shadow_intensity_range=(0.3, 0.7), p=0.35),
        A.RandomSunFlare(flare_roi=(0, 0, 1, 0.4), src_radius=48, num_flare_circles_range=(2, 5), p=0.05),
        A.OneOf([A.MotionBlur(blur_limit=(3, 7)), A.GaussianBlur(sigma_limit=(0.3, 1.5))], p=0.3),
        A.GaussNoise(std_range=(0.01, 0.06), p=0.3),
        A.ImageCompression(quality_range=(40, 95), p=0.3),
    ]
    kp = A.KeypointParams(format="xy", label_fields=["line_id"], remove_invisible=False)
    return A.Compose(geometry + photometric, keypoint_params=kp, seed=seed)


CENTRE_MAX_SHIFT = 0.25  # the largest sideways shift that centres a row line [fraction of the width]


def augment_batch(aug: A.Compose, images: np.ndarray, masks: np.ndarray, lines: list | None = None,
                  centre: float = 0.0, centre_tol: float = 0.03, rng: np.random.Generator | None = None,
                  rows_width: float | None = None) -> tuple[np.ndarray, ...]:
    """(N, H, W, 3) uint8 and (N, H, W) bool → augmented copies (library call per sample).

    ``lines`` (CRDLD, :func:`optnav.perception.network.datasets.line_keypoints` per sample): the row
    lines move with the image and the path mask is derived again from them — the band either
    side of the *augmented* image's bottom centre, as the labels define it — instead of warping
    the mask (a shifted or zoomed view can put another band at the bottom centre). Where the
    moved lines give no band, the warped mask is kept.

    ``centre`` (with ``lines``): the probability that a sample is then shifted sideways (black
    border) so that its row line nearest the bottom centre lies within ``centre_tol`` [fraction
    of the width] of it — a camera riding over a crop row, where the side of the line decides the
    band; drawn from ``rng`` (seeded by the caller); only samples with a line within
    ``CENTRE_MAX_SHIFT`` of the centre are shifted.

    ``rows_width`` [px] (with ``lines``): also return the moved row lines drawn that wide
    (:func:`optnav.perception.network.datasets.row_line_mask`), the row-line output's target: then
    (images, masks, rows)."""
    from optnav.perception.network.datasets import band_between_lines, fit_keypoint_lines, row_line_mask

    if centre and (lines is None or rng is None):
        raise ValueError("augment_batch: centre > 0 needs lines and rng")
    if rows_width is not None and lines is None:
        raise ValueError("augment_batch: rows_width needs lines (the row lines to draw)")
    ims, mks, rws = [], [], []
    for k, (im, mk) in enumerate(zip(images, masks)):
        pts, ids, degs = lines[k] if lines is not None else (np.zeros((0, 2)), np.zeros(0, int), None)
        o = aug(image=im, mask=mk.astype(np.uint8), keypoints=pts, line_id=ids)
        img, m = o["image"], o["mask"].astype(bool)
        if degs is not None:
            H, W = m.shape
            # with a reflecting border albumentations adds the mirrored copies of the points (the
            # rows mirrored into view), in blocks of len(pts): each copy of a line is a line of its own
            q, lid = np.asarray(o["keypoints"], float).reshape(-1, 2), np.asarray(o["line_id"], int)
            copy = np.arange(len(q)) // max(len(pts), 1)
            fits, tops = fit_keypoint_lines(q, copy * len(degs) + lid, np.tile(degs, int(copy.max(initial=0)) + 1), H, W)
            xb = np.array([f(H - 1) for f in fits])
            near = np.abs(xb - W / 2) <= CENTRE_MAX_SHIFT * W  # a larger shift would show mostly black
            if centre and near.any() and rng.random() < centre:
                dx = W / 2 - xb[np.argmin(np.abs(xb - W / 2))] + rng.uniform(-centre_tol, centre_tol) * W
                shift = np.float32([[1, 0, dx], [0, 1, 0]])
                img = cv2.warpAffine(img, shift, (W, H), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
                m = cv2.warpAffine(m.astype(np.uint8), shift, (W, H), flags=cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT) > 0
                fits = [f + dx for f in fits]
            moved = band_between_lines(fits, tops, H, W)[0]
            m = moved if moved is not None else m
            if rows_width is not None:
                rws.append(row_line_mask(fits, tops, H, W, rows_width))
        ims.append(img)
        mks.append(m)
    if rows_width is not None:
        return np.stack(ims), np.stack(mks), np.stack(rws)
    return np.stack(ims), np.stack(mks)
