"""Datasets: synthetic camera frames with ground-truth path masks, and the CRDLD real images.

Synthetic sets are written by :func:`optnav.sim2d.datasets.write_synthetic` (``optnav perception dataset``)::

    DIR/images/000000.png   RGB camera frame (camera.width × camera.height)
    DIR/masks/000000.png    path mask, 0 / 255
    DIR/meta/000000.json    pose, field and appearance conditions of the sample
    DIR/dataset.json        how the set was made (n, seed, conditions split, camera)

CRDLD (``$OPTNAV_DATA/crdld``, :func:`optnav.perception.config.crdld_root`): labels are crop-row centre lines; the path mask is derived
here — each labelled line is traced, fitted and extended to the image bottom, and the band
between the two lines either side of the bottom centre is filled (see :func:`path_mask_from_row_lines`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field as dc_field
from pathlib import Path

import cv2
import numpy as np

from optnav.models.camera import CameraConfig
from optnav.perception.config import PerceptionConfig


@dataclass
class ImageSet:
    """Images (N, H, W, 3) uint8 RGB, masks (N, H, W) bool, names, and the view they are in."""

    images: np.ndarray
    masks: np.ndarray
    names: list[str]
    view: str  # 'birdseye' or 'image'
    skipped: int = 0  # samples whose mask could not be derived
    unreadable: list[str] = dc_field(default_factory=list)  # files skipped as truncated or undecodable
    lines: list | None = None  # CRDLD: per sample the row lines as points (datasets.line_keypoints)

    def __len__(self) -> int:
        return int(self.images.shape[0])

    def subset(self, keep: np.ndarray) -> "ImageSet":
        """The samples where the boolean ``keep`` is True (counts of skipped files stay with the whole set)."""
        idx = np.nonzero(keep)[0]
        lines = None if self.lines is None else [self.lines[i] for i in idx]
        return ImageSet(self.images[idx], self.masks[idx], [self.names[i] for i in idx], self.view, lines=lines)


# how each image file ends when it is whole: a file cut short decodes half grey without an error
_END_MARKERS = {".png": b"IEND\xaeB`\x82", ".jpg": b"\xff\xd9", ".jpeg": b"\xff\xd9"}
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")  # a CRDLD-layout folder's image and label files


def _by_stem(folder: Path) -> dict[str, Path]:
    """The image files of ``folder`` (:data:`IMAGE_SUFFIXES`, any case) by file stem; two files
    of one stem (``7.jpg`` and ``7.png``) are refused: which one is meant is not known."""
    files: dict[str, Path] = {}
    for p in sorted(folder.iterdir()):
        if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file():
            if p.stem in files:
                raise ValueError(f"'{folder}' holds both '{files[p.stem].name}' and '{p.name}': keep one file per name")
            files[p.stem] = p
    return files


def read_image(path: Path, flags: int) -> tuple[np.ndarray | None, str]:
    """Decode ``path`` (PNG or JPEG) with OpenCV, or (None, why) for a missing, empty, truncated or
    undecodable file — checked before decoding, so the codec never prints its own warning."""
    if not Path(path).is_file():
        return None, "missing"
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        return None, f"unreadable: {exc.strerror}"
    if not data:
        return None, "empty file"  # cv2.imdecode asserts on an empty buffer
    end = _END_MARKERS.get(Path(path).suffix.lower())
    if end is not None and not data.rstrip(b"\0\r\n ").endswith(end):
        return None, "truncated"
    img = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    return (img, "") if img is not None else (None, "not a decodable image")


def path_mask(mask: np.ndarray, name: str) -> np.ndarray:
    """Boolean path mask of a stored label: 0/255 (optnav's) and 0/1 masks are both read, any
    other values are refused (a 0/1 mask thresholded at 127 would be all background)."""
    values = np.unique(mask)
    if values.size and values.max() <= 1:
        return mask == 1
    if np.isin(values, (0, 255)).all():
        return mask == 255
    shown = ", ".join(str(int(v)) for v in values[:6]) + (", …" if values.size > 6 else "")
    raise ValueError(f"mask '{name}' holds the values {shown}; a path mask must be 0/255 or 0/1")


def _dataset_info(root: Path) -> dict:
    info_p = root / "dataset.json"
    if not info_p.is_file():
        raise ValueError(f"'{root}' is not a synthetic dataset (no dataset.json); make one with `optnav perception dataset`")
    try:
        info = json.loads(info_p.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"'{info_p}' is not valid JSON ({exc}); rewrite it with `optnav perception dataset`") from None
    if not isinstance(info, dict) or not isinstance(info.get("camera"), dict):
        raise ValueError(f"'{info_p}' has no 'camera' table; rewrite it with `optnav perception dataset`")
    n = info.get("n")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"'{info_p}': n = {n!r} must be the number of samples (an integer ≥ 1)")
    return info


def load_synthetic(root: Path, view: str = "birdseye", perception: PerceptionConfig | None = None) -> ImageSet:
    """Load a synthetic set; ``view='birdseye'`` warps image and mask with the camera model.

    Refused (ValueError, one line): no or malformed ``dataset.json``, a folder holding another
    number of images than its ``n``, a missing, truncated or unreadable sample, a mask that is
    not 0/255 or 0/1."""
    from optnav.config import validate
    from optnav.perception.runtime.birdseye import BirdsEyeView
    from optnav.models.camera import CameraModel

    root = Path(root)
    info = _dataset_info(root)
    cam_cfg = validate(CameraConfig, info["camera"], prefix=f"{root / 'dataset.json'}: camera")
    names = sorted(p.stem for p in (root / "images").glob("*.png"))
    if not names:
        raise ValueError(f"'{root}/images' holds no .png images")
    if len(names) != info["n"]:
        raise ValueError(
            f"'{root}/images' holds {len(names)} images but its dataset.json says n = {info['n']}; "
            "the folder holds another set's files or lost some (rewrite it with `optnav perception dataset`)"
        )
    bev = BirdsEyeView.from_config(CameraModel.from_config(cam_cfg), perception or PerceptionConfig()) if view == "birdseye" else None
    imgs, masks = [], []
    for nm in names:
        im, why_im = read_image(root / "images" / f"{nm}.png", cv2.IMREAD_COLOR)
        mk, why_mk = read_image(root / "masks" / f"{nm}.png", cv2.IMREAD_GRAYSCALE)
        if im is None or mk is None:
            which, why = ("image", why_im) if im is None else ("mask", why_mk)
            raise ValueError(f"sample '{nm}' in '{root}': its {which} is {why}")
        if mk.shape != im.shape[:2]:
            raise ValueError(f"sample '{nm}' in '{root}': mask {mk.shape[1]}x{mk.shape[0]} differs from image {im.shape[1]}x{im.shape[0]}")
        mk = path_mask(mk, f"{root / 'masks' / nm}.png").astype(np.uint8) * 255
        im = cv2.cvtColor(im, cv2.COLOR_BGR2RGB)
        if bev is not None:
            im, mk = bev.warp(im), bev.warp(mk, nearest=True)
        imgs.append(im)
        masks.append(mk > 127)
    return ImageSet(np.stack(imgs), np.stack(masks), names, view)


# ----------------------------------------------------------------------------------------- CRDLD
def synthetic_for_crdld(root: Path, size: tuple[int, int]) -> ImageSet:
    """A synthetic set's perspective renders (:func:`load_synthetic`, ``view='image'``) at a CRDLD
    input ``size`` = (width, height), for mixed real + synthetic training: images resized by area,
    masks nearest. A render's mask is the path between the two rows the robot drives between;
    only renders whose path holds the bottom centre — the CRDLD labels' rule — are kept (the
    others are counted in ``skipped``)."""
    s = load_synthetic(root, view="image")
    W, H = size
    ims = np.stack([cv2.resize(im, (W, H), interpolation=cv2.INTER_AREA) for im in s.images])
    mks = np.stack([cv2.resize(m.astype(np.uint8), (W, H), interpolation=cv2.INTER_NEAREST) > 0 for m in s.masks])
    keep = mks[:, -1, (W - 1) // 2 : W // 2 + 1].any(axis=1)  # the bottom row's centre pixel(s), (W − 1)/2
    if not keep.any():
        raise ValueError(f"synthetic set '{root}': no render's path holds the image's bottom centre")
    out = ImageSet(ims, mks, s.names, "image").subset(keep)
    out.skipped = int((~keep).sum())
    return out


def trace_lines(label: np.ndarray, min_points: int = 12) -> list[np.ndarray]:
    """Trace the row lines of a binary centre-line label, scanning rows bottom → top.

    Returns a list of (K, 2) arrays of (x, y) run centres, one per line. A run claimed by
    two tracks (where lines meet toward the vanishing point) ends both.
    """
    H, W = label.shape
    tracks: list[list[tuple[float, float]]] = []
    active: list[int] = []
    merged: list[float] = []  # columns of merged blobs being followed upward
    padded = np.zeros((H, W + 2), np.int8)
    padded[:, 1:-1] = label
    dif = np.diff(padded, axis=1)
    for y in range(H - 1, -1, -1):
        starts = np.nonzero(dif[y] == 1)[0]
        ends = np.nonzero(dif[y] == -1)[0]
        if starts.size == 0:
            active = [t for t in active if y > tracks[t][-1][1] - 12]
            continue
        xs = (starts + ends - 1) / 2.0
        widths = ends - starts
        preds = []
        for t in active:
            pts = tracks[t]
            if len(pts) >= 6:
                (x1, y1), (x0, y0) = pts[-1], pts[-6]
                slope = (x1 - x0) / (y1 - y0) if y1 != y0 else 0.0
            else:
                slope = 0.0
            preds.append(pts[-1][0] + slope * (y - pts[-1][1]))
        claims: dict[int, list[int]] = {}
        for k, (x, w) in enumerate(zip(xs, widths)):
            tol = max(6.0, 0.6 * w + 3.0)
            near = [j for j, p in enumerate(preds) if abs(p - x) < tol]
            claims[k] = near
        used: set[int] = set()
        new_active = []
        for k, near in claims.items():
            if len(near) >= 2:  # lines meet: stop tracing both, follow the merged blob
                used.update(near)
                merged.append(float(xs[k]))
                continue
            if len(near) == 1 and near[0] not in used:
                j = near[0]
                used.add(j)
                tracks[active[j]].append((float(xs[k]), float(y)))
                new_active.append(active[j])
            elif len(near) == 0:
                tol = max(12.0, float(widths[k]))
                blob = [i for i, mx in enumerate(merged) if abs(mx - xs[k]) < tol]
                if blob:  # above a meeting point (toward the vanishing point): not a new line
                    merged[blob[0]] = float(xs[k])
                    continue
                tracks.append([(float(xs[k]), float(y))])
                new_active.append(len(tracks) - 1)
        # keep briefly-unmatched tracks alive across small breaks
        for j, t in enumerate(active):
            if j not in used and y > tracks[t][-1][1] - 12:
                new_active.append(t)
        active = list(dict.fromkeys(new_active))
    return [np.array(t) for t in tracks if len(t) >= min_points]


def join_collinear(lines: list[np.ndarray], width: int, max_gap: float, tol: float) -> list[np.ndarray]:
    """Join traced line pieces (:func:`trace_lines`, points bottom → top) that continue one
    another across a gap: piece B starts above piece A's top, at most ``max_gap`` rows higher,
    and each piece's straight fit, extended across the gap, meets the other's near end within
    ``tol`` · ``width`` + 5 % of the gap [px]. A predicted row line broken by a weed-free stretch
    is one line again (the labels are drawn whole). Greedy, nearest gap first."""
    pieces = [np.asarray(p, float) for p in lines]

    def end_fit(p: np.ndarray, lower: bool) -> np.poly1d:
        seg = p[: max(6, len(p) // 2)] if not lower else p[-max(6, len(p) // 2):]  # the half nearest the gap
        return np.poly1d(np.polyfit(seg[:, 1], seg[:, 0], 1)) if np.ptp(seg[:, 1]) > 0 else np.poly1d([seg[-1, 0]])

    while True:
        best = None
        tops, bottoms = [end_fit(p, True) for p in pieces], [end_fit(p, False) for p in pieces]  # once per pass
        for a, pa in enumerate(pieces):
            top_a = pa[-1]
            for b, pb in enumerate(pieces):
                bottom_b = pb[0]
                gap = top_a[1] - bottom_b[1]
                if a == b or not 0 < gap <= max_gap:
                    continue
                lim = tol * width + 0.05 * gap
                miss = max(abs(tops[a](bottom_b[1]) - bottom_b[0]), abs(bottoms[b](top_a[1]) - top_a[0]))
                if miss <= lim and (best is None or gap < best[0]):
                    best = (gap, a, b)
        if best is None:
            return pieces
        _, a, b = best
        pieces[a] = np.concatenate([pieces[a], pieces[b]])
        del pieces[b]


def fit_line(pts: np.ndarray) -> np.poly1d:
    """x(y) polynomial: straight, or 2nd order when the line bends over a long extent."""
    y, x = pts[:, 1], pts[:, 0]
    p1 = np.poly1d(np.polyfit(y, x, 1))
    if np.ptp(y) > 150 and np.sqrt(np.mean((p1(y) - x) ** 2)) > 2.5:
        return np.poly1d(np.polyfit(y, x, 2))
    return p1


def path_mask_from_row_lines(label: np.ndarray, min_points: int = 12, join: tuple[float, float] | None = None) -> tuple[np.ndarray | None, dict]:
    """Derive the path mask between the two row lines either side of the image's bottom centre.

    ``label``: (H, W) bool centre-line label (or a thresholded row-line prediction,
    :mod:`optnav.perception.runtime.row_lines`). ``min_points``: the fewest rows a traced line spans.
    ``join`` = (max gap [px], tolerance [fraction of the width]): pieces of one line broken by a
    gap are joined first (:func:`join_collinear`; for predictions — the labels are drawn whole).
    Returns (mask or None, info) where info has the two fitted lines as polynomial coefficients
    x(y) and the y range filled, and ``lines``: every traced line as (fit coefficients, first
    traced row, last traced row) [px].
    """
    H, W = label.shape
    if join is None:
        lines = trace_lines(label.astype(np.int8), min_points)
    else:
        lines = [p for p in join_collinear(trace_lines(label.astype(np.int8), 3), W, *join) if len(p) >= min_points]
    if len(lines) < 2:
        return None, {"reason": f"{len(lines)} row line(s) traced"}
    fits = [fit_line(p) for p in lines]
    mask, info = band_between_lines(fits, [float(p[:, 1].min()) for p in lines], H, W)
    info["lines"] = [(f.coeffs.tolist(), float(p[:, 1].min()), float(p[:, 1].max())) for f, p in zip(fits, lines)]
    return mask, info


def band_between_lines(fits: list, tops: list[float], H: int, W: int, centre: float | None = None) -> tuple[np.ndarray | None, dict]:
    """Fill the band between the two fitted lines x(y) (``fits``: np.poly1d) either side of the
    bottom centre of an H × W image, from the lower of their top rows (``tops`` [px]) to the bottom.
    ``centre`` [px]: another bottom-row point than the centre (the band either side of it)."""
    if len(fits) < 2:
        return None, {"reason": f"{len(fits)} row line(s) traced"}
    xb = np.array([f(H - 1) for f in fits])
    if centre is None:
        centre = (W - 1) / 2.0  # the bottom centre in pixel-centre coordinates: the same point at any resolution
    left = [i for i in range(len(fits)) if xb[i] < centre]
    right = [i for i in range(len(fits)) if xb[i] >= centre]
    if not left or not right:
        return None, {"reason": "no row line on one side of the bottom centre"}
    li = max(left, key=lambda i: xb[i])
    ri = min(right, key=lambda i: xb[i])
    y_top = int(max(tops[li], tops[ri], 0))
    ys = np.arange(y_top, H)
    xl, xr = fits[li](ys), fits[ri](ys)
    ok = xr > xl
    cols = np.arange(W)[None, :]
    band = (cols >= xl[:, None]) & (cols <= xr[:, None]) & ok[:, None]
    mask = np.zeros((H, W), bool)
    mask[y_top:] = band
    if mask.sum() < 0.01 * H * W:
        return None, {"reason": "derived path is too small"}
    return mask, {"left": fits[li].coeffs.tolist(), "right": fits[ri].coeffs.tolist(), "y_top": y_top}


def line_keypoints(lines: list, scale: tuple[float, float], step: float = 8.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points (K, 2) = (x, y) [px of the network input] along each fitted row line (``info['lines']``
    of :func:`path_mask_from_row_lines`, at ``scale`` = (sx, sy) input px per label px): every
    ``step`` label rows over the traced rows and at the last one; with each point's line index and
    each line's polynomial degree. Moved by the augmentation's geometry, they give the lines again."""
    pts, ids, degs = [], [], []
    for k, (coef, y0, y1) in enumerate(lines):
        ys = np.append(np.arange(y0, y1, step), y1)
        # pixel centres, as cv2.resize maps them: input px u = (label px + 0.5) · s − 0.5
        pts.append(np.stack([(np.polyval(coef, ys) + 0.5) * scale[0] - 0.5, (ys + 0.5) * scale[1] - 0.5], axis=1))
        ids.append(np.full(len(ys), k))
        degs.append(len(coef) - 1)
    return np.concatenate(pts), np.concatenate(ids), np.array(degs)


def fit_keypoint_lines(pts: np.ndarray, ids: np.ndarray, degs: np.ndarray, H: int, W: int) -> tuple[list, list[float]]:
    """Row lines given as points (:func:`line_keypoints`, possibly moved by an augmentation) in an
    H × W input, refitted each with its own degree: (fits x(y) as np.poly1d, top rows [px]).
    Only lines with points in view count, and only copies that keep their points' top-to-bottom
    order (:func:`line_keypoints` lists them downward): a copy mirrored about the bottom or top
    edge by a reflecting border would meet its original there and fill a sliver between them."""
    fits, tops = [], []
    inside = (pts[:, 0] >= 0) & (pts[:, 0] <= W - 1) & (pts[:, 1] >= 0) & (pts[:, 1] <= H - 1)
    for k, deg in enumerate(degs):
        p = pts[ids == k]
        if len(p) < deg + 2 or np.ptp(p[:, 1]) < 2.0 or inside[ids == k].sum() < deg + 2 or p[-1, 1] < p[0, 1]:
            continue
        fits.append(np.poly1d(np.polyfit(p[:, 1], p[:, 0], int(deg))))
        tops.append(float(p[:, 1].min()))
    return fits, tops


def row_line_mask(fits: list, tops: list[float], H: int, W: int, width: float) -> np.ndarray:
    """(H, W) bool: the fitted row lines x(y) (``fits``: np.poly1d) drawn ``width`` px wide from
    their top rows (``tops`` [px]) to the image bottom — the labels' drawing (lines from the
    bottom toward the vanishing point), at the network input: the row-line output's target."""
    out = np.zeros((H, W), np.uint8)
    shift = 4  # cv2 fixed point: 1/16 px
    for f, top in zip(fits, tops):
        ys = np.linspace(max(top, 0.0), H - 1, max(int(H - top), 2))
        pts = np.round(np.stack([f(ys), ys], axis=1) * (1 << shift)).astype(np.int32)
        cv2.polylines(out, [pts.reshape(-1, 1, 2)], False, 1, max(1, int(round(width))), cv2.LINE_8, shift)
    return out > 0


def mask_from_keypoints(pts: np.ndarray, ids: np.ndarray, degs: np.ndarray, H: int, W: int) -> np.ndarray | None:
    """The path band (:func:`band_between_lines`) of the lines :func:`fit_keypoint_lines` gives."""
    return band_between_lines(*fit_keypoint_lines(pts, ids, degs, H, W), H, W)[0]


def crdld_lane(info: dict, H: int, W: int):
    """The labelled centre lane (:func:`optnav.perception.runtime.lane.lane_from_boundaries`) between the two
    fitted row lines of :func:`path_mask_from_row_lines` (``info``), over the rows they were traced."""
    from optnav.perception.runtime.lane import lane_from_boundaries

    return lane_from_boundaries(info["left"], info["right"], H, W, info["y_top"])


# CRDLD train/ holds 500 base frames cropped and rotated into 750 (its README); nearby file
# numbers look alike (a thumbnail nearest neighbour lies within 9 numbers for a quarter of the
# images), so model selection holds out whole blocks of consecutive numbers, not random images
SELECTION_BLOCK, SELECTION_EVERY = 25, 6


def crdld_selection(names: list[str]) -> np.ndarray:
    """Boolean: which CRDLD ``train/`` samples are kept aside for model selection — the file
    numbers n with (n // 25) % 6 == 5, i.e. every 6th block of 25 (125 of 750 images)."""
    return np.array([int(n) // SELECTION_BLOCK % SELECTION_EVERY == SELECTION_EVERY - 1 if n.isdigit() else False
                     for n in names])


def load_crdld(split_dir: Path, size: tuple[int, int] = (128, 128), limit: int | None = None,
               with_info: bool = False) -> ImageSet | tuple[ImageSet, list[dict]]:
    """Load a CRDLD split folder (``image/`` + ``label/``) at ``size`` = (width, height).

    Labels are thresholded at 127, resized (nearest) to the image, and turned into derived
    path masks; samples whose mask cannot be derived are skipped and counted in ``skipped``,
    truncated or undecodable files are skipped and listed in ``unreadable``.
    """
    split_dir = Path(split_dir)
    img_dir, lab_dir = split_dir / "image", split_dir / "label"
    if not split_dir.is_dir():
        raise ValueError(f"CRDLD split folder '{split_dir}' does not exist (set OPTNAV_DATA or --data-root to the folder that holds crdld/)")
    missing = [f"{d.name}/" for d in (img_dir, lab_dir) if not d.is_dir()]
    if missing:
        raise ValueError(f"CRDLD split '{split_dir}' has no {' or '.join(missing)} folder (a split holds image/ and label/)")
    images, labels = _by_stem(img_dir), _by_stem(lab_dir)
    names = sorted(images, key=lambda s: (len(s), s))
    if limit:
        names = names[:limit]
    if not names:
        raise ValueError(f"'{img_dir}' holds no images ({', '.join(IMAGE_SUFFIXES)})")
    imgs, masks, keep, infos, lines = [], [], [], [], []
    skipped, unreadable = 0, []
    for nm in names:
        lab_path = labels.get(nm, lab_dir / images[nm].name)  # the label shares the image's name (any of the suffixes)
        im, why_im = read_image(images[nm], cv2.IMREAD_COLOR)
        lab, why_lab = read_image(lab_path, cv2.IMREAD_GRAYSCALE)
        if im is None or lab is None:  # skipped and counted: one bad file of hundreds is not the set's end
            bad = f"image/{images[nm].name}" if im is None else f"label/{lab_path.name}"
            unreadable.append(f"{bad} ({why_im or why_lab})")
            continue
        h, w = im.shape[:2]
        lab = cv2.resize(lab, (w, h), interpolation=cv2.INTER_NEAREST) > 127
        mask, info = path_mask_from_row_lines(lab)
        if mask is None:
            skipped += 1
            continue
        im = cv2.cvtColor(im, cv2.COLOR_BGR2RGB)
        imgs.append(cv2.resize(im, size, interpolation=cv2.INTER_AREA))
        masks.append(cv2.resize(mask.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0)
        info = dict(info, height=h, width=w)
        infos.append(info)
        lines.append(line_keypoints(info["lines"], (size[0] / w, size[1] / h)))
        keep.append(nm)
    if not keep:
        raise ValueError(f"no usable CRDLD samples in '{split_dir}'")
    out = ImageSet(np.stack(imgs), np.stack(masks), keep, "image", skipped, unreadable, lines)
    return (out, infos) if with_info else out
