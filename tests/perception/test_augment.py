"""Training augmentation: seeded, image and mask moved together, the mask stays binary."""

import cv2
import numpy as np
import pytest

from optnav.perception.network.augment import augment_batch, make_augment


def _scene(n=6, size=64):
    """Images whose red channel is exactly the mask: a geometric transform must keep them equal."""
    rng = np.random.default_rng(0)
    masks = np.zeros((n, size, size), bool)
    for i in range(n):
        x0 = rng.integers(8, 24)
        masks[i, :, x0 : x0 + 20] = True
    ims = np.zeros((n, size, size, 3), np.uint8)
    ims[..., 0] = masks * 255
    return ims, masks


def test_seeded_and_geometry_shared_by_image_and_mask():
    ims, masks = _scene()
    a1, m1 = augment_batch(make_augment("image", 3), ims, masks)
    a2, m2 = augment_batch(make_augment("image", 3), ims, masks)
    assert np.array_equal(a1, a2) and np.array_equal(m1, m2)  # same seed, same draws
    a3, _ = augment_batch(make_augment("image", 4), ims, masks)
    assert not np.array_equal(a1, a3)
    assert m1.dtype == bool and not np.array_equal(m1, masks)  # geometry did move the masks
    # the photometric part changes the values, not where the stripe is: the mask follows the image
    bright = a1[..., 0].astype(float)
    inside, outside = bright[m1].mean(), bright[~m1].mean()
    assert inside > outside + 60


def test_unknown_view():
    with pytest.raises(ValueError, match="view"):
        make_augment("fisheye", 0)


def _line_set(xs=(40, 100, 160, 220), size=256, thick=7):
    """A CRDLD-like sample: vertical row lines at columns ``xs``, its derived mask and line points."""
    import cv2

    from optnav.perception.network.datasets import line_keypoints, path_mask_from_row_lines

    lab = np.zeros((size, size), np.uint8)
    for x in xs:
        cv2.line(lab, (x, size - 1), (x, 10), 255, thick)
    mask, info = path_mask_from_row_lines(lab > 127)
    return mask, line_keypoints(info["lines"], (1.0, 1.0))


def test_line_points_give_the_loaded_mask_back():
    from optnav.perception.network.datasets import mask_from_keypoints

    mask, (pts, ids, degs) = _line_set()
    again = mask_from_keypoints(pts, ids, degs, *mask.shape)
    assert (again & mask).sum() / (again | mask).sum() > 0.99
    assert mask[250, 101:160].all() and not mask[250, 95] and not mask[250, 165]  # the band 100..160


def test_lines_mode_derives_the_band_at_the_shifted_bottom_centre():
    import albumentations as A

    mask, lines = _line_set()  # band 100..160 holds the bottom centre 128
    im = np.zeros(mask.shape + (3,), np.uint8)
    kp = A.KeypointParams(format="xy", label_fields=["line_id"], remove_invisible=False)
    shift = A.Compose([A.Affine(translate_px={"x": (40, 40), "y": (0, 0)}, border_mode=cv2.BORDER_REFLECT_101, p=1)],
                      keypoint_params=kp, seed=0)
    _, warped = augment_batch(shift, im[None], mask[None])
    _, derived = augment_batch(shift, im[None], mask[None], [lines])
    # warping moves the old band to 140..200, off the bottom centre; the lines give the band 100..140 (lines 40 → 80 and 100 → 140)
    assert not warped[0, 250, 128] and warped[0, 250, 141:200].all()
    assert derived[0, 250, 128] and derived[0, 250, 101:140].all() and not derived[0, 250, 145]


def test_min_scale_zooms_out_and_is_checked():
    ims, masks = _scene(n=12)
    _, m_in = augment_batch(make_augment("image", 0, min_scale=1.0), ims, masks)
    _, m_out = augment_batch(make_augment("image", 0, min_scale=0.5), ims, masks)
    assert not np.array_equal(m_in, m_out)
    with pytest.raises(ValueError, match="min_scale"):
        make_augment("image", 0, min_scale=0.0)


def test_constant_border_is_black_and_border_is_checked():
    ims = np.full((16, 64, 64, 3), 200, np.uint8)
    masks = np.zeros((16, 64, 64), bool)

    def black(border):  # images showing pixels beyond the edge as black (the photometric part never makes 0, 0, 0 of 200s)
        out, _ = augment_batch(make_augment("image", 0, min_scale=0.5, border=border), ims, masks)
        return int((out.max(axis=-1) <= 5).any(axis=(1, 2)).sum())

    assert black("constant") >= 3 and black("reflect") == 0
    with pytest.raises(ValueError, match="border"):
        make_augment("image", 0, border="wrap")


def test_centre_shift_puts_a_row_line_at_the_bottom_centre():
    import albumentations as A

    mask, lines = _line_set(xs=(40, 90, 170, 220))  # no line near the bottom centre 128: band 90..170
    im = np.full(mask.shape + (3,), 120, np.uint8)
    ident = A.Compose([A.HorizontalFlip(p=0.0)], keypoint_params=A.KeypointParams(format="xy", label_fields=["line_id"], remove_invisible=False))
    rng = np.random.default_rng(0)
    _, m = augment_batch(ident, np.repeat(im[None], 8, 0), np.repeat(mask[None], 8, 0), [lines] * 8, centre=1.0, rng=rng)
    for mk in m:  # the line at 90 or 170 moved to 128 ± 3 % of 256 (7.7 px): the band starts or ends there
        cols = np.nonzero(mk[250])[0]
        edge = cols.min() if abs(cols.min() - 128) < abs(cols.max() - 128) else cols.max()
        assert abs(edge - 128) <= 9 and (abs(cols.size - 50) <= 3 or abs(cols.size - 80) <= 3)  # the 50 or 80 px wide band beside it
    _, again = augment_batch(ident, np.repeat(im[None], 8, 0), np.repeat(mask[None], 8, 0), [lines] * 8, centre=1.0, rng=np.random.default_rng(0))
    assert np.array_equal(m, again)  # seeded
    with pytest.raises(ValueError, match="centre"):
        augment_batch(ident, im[None], mask[None], None, centre=0.5, rng=rng)
