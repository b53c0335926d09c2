"""``optnav perception {dataset, train, eval}``.

    optnav perception dataset --out DIR --n N [--split train|heldout|all] [--seed S]
    optnav perception train --data DIR --val DIR --out W.pt [--depth 3 --width 8 --downsample 1 ...]
    optnav perception train --dataset crdld [--data-root DIR] --out W.pt
    optnav perception eval [DIR] [--dataset synthetic|crdld] [--data-root DIR] [--weights W.pt] [--json]
    optnav perception segment IMAGE... --out DIR [--weights W.pt]
    optnav perception error-model [--fit CRDLD_SPLIT [--weights W.pt] [--out M.json]] [--scale S] [--json]

The CRDLD images are read from ``<data root>/crdld`` (``--data-root``, else ``$OPTNAV_DATA``).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from optnav.config import ConfigError, bounded

from optnav.perception.config import CHECKPOINTS, DEFAULT_WEIGHTS, crdld_root

MAX_DOWNSAMPLE = 8  # optnav.perception.network.unet.MAX_DOWNSAMPLE, not imported: that module imports torch

log = logging.getLogger(__name__)

MIN_SIZE, MAX_SIZE = 16, 2048  # network input side [px]
SEED = bounded(int, ge=0, le=2**31 - 1)


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size '{text}': expected WIDTHxHEIGHT, e.g. 128x128") from None
    if not (MIN_SIZE <= w <= MAX_SIZE and MIN_SIZE <= h <= MAX_SIZE):
        raise argparse.ArgumentTypeError(f"size '{text}': width and height must each lie in {MIN_SIZE} to {MAX_SIZE} px")
    return w, h


def cmd_dataset(args) -> int:
    from optnav.files import check_out_dir
    from optnav.sim2d.datasets import write_synthetic

    check_out_dir(args.out, "--out")
    try:
        out = write_synthetic(Path(args.out), args.n, seed=args.seed, split=args.split, progress=not args.quiet and log.isEnabledFor(logging.INFO))
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    log.info(f"wrote {args.n} samples to {out}")
    return 0


def _load_sets(args):
    from optnav.perception.network.datasets import crdld_selection, load_crdld, load_synthetic

    if args.dataset == "crdld":  # val/ is reported once, never used to pick a model
        data = load_crdld((Path(args.data) if args.data else crdld_root(args.data_root)) / "train", size=args.size)
        sel = crdld_selection(data.names)
        tr, va = data.subset(~sel), data.subset(sel)
        tr.skipped = data.skipped
        return tr, va
    if not args.data or not args.val:
        raise ConfigError("train --dataset synthetic needs --data DIR and --val DIR (made by `optnav perception dataset`)")
    return load_synthetic(Path(args.data)), load_synthetic(Path(args.val))


def check_checkpoint_out(out: Path, force: bool) -> None:
    """Refuse a training ``--out`` inside the shipped checkpoints folder unless ``force``: the
    scenarios and `perception eval` load those files, and training writes its best epoch there."""
    if out.resolve().parent == CHECKPOINTS.resolve() and not force:
        raise ConfigError(
            f"--out '{out}' is in the shipped checkpoints folder ({CHECKPOINTS}); train into results/… "
            "and install the file with cp once it is evaluated, or --force to write there"
        )


def cmd_train(args) -> int:
    from optnav.files import check_out_file

    # every argument before the data is read and an epoch is spent
    check_out_file(args.out, "--out")
    if args.history:
        check_out_file(args.history, "--history")
    m = args.downsample * 2**args.depth
    if args.aug_masks == "lines" and args.dataset != "crdld":
        raise ConfigError("--aug-masks lines needs --dataset crdld (the synthetic masks have no row lines)")
    if args.centre and args.aug_masks != "lines":
        raise ConfigError(f"--centre {args.centre:g} needs --aug-masks lines (the shift is chosen from the row lines)")
    if args.row_lines and args.aug_masks != "lines":
        raise ConfigError("--row-lines needs --dataset crdld --aug-masks lines (the row lines are the CRDLD labels, moved with the image)")
    if args.mix and args.dataset != "crdld":
        raise ConfigError("--mix needs --dataset crdld (it mixes synthetic renders into the real images)")
    if args.mix and not (Path(args.mix) / "dataset.json").is_file():
        raise ConfigError(f"--mix '{args.mix}': not a synthetic set (no dataset.json; make one with `optnav perception dataset`)")
    if args.dataset == "crdld" and (args.size[0] % m or args.size[1] % m):
        raise ConfigError(f"--size {args.size[0]}x{args.size[1]}: width and height must be multiples of --downsample x 2^--depth = {m}")
    from optnav.perception.network.train import train

    check_checkpoint_out(Path(args.out), args.force)  # before any data is read
    try:
        tr, va = _load_sets(args)
        mix = None
        if args.mix:
            from optnav.perception.network.datasets import synthetic_for_crdld

            mix = synthetic_for_crdld(Path(args.mix), args.size)
        meta = {"dataset": args.dataset, "command": "optnav perception " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else ""}
        res = train(tr, va, Path(args.out), depth=args.depth, width=args.width, block=args.block, downsample=args.downsample, epochs=args.epochs, batch=args.batch,
                    lr=args.lr, patience=args.patience, seed=args.seed, threads=args.threads,
                    max_minutes=args.max_minutes, progress=not args.quiet and log.isEnabledFor(logging.INFO), meta=meta,
                    aug_masks=args.aug_masks, min_scale=args.min_scale, centre=args.centre,
                    row_lines=args.row_lines, mix=mix, mix_share=args.mix_share, ema=args.ema)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    res.update(train_images=len(tr), val_images=len(va), skipped=tr.skipped + va.skipped, out=str(args.out))
    if mix is not None:
        res.update(mix_images=len(mix), mix_skipped=mix.skipped)
    if args.history:
        from optnav.files import write_json

        write_json(Path(args.history), res)
    print(json.dumps({k: v for k, v in res.items() if k != "history"}))
    return 0


def cmd_eval(args) -> int:
    weights = Path(args.weights) if args.weights else DEFAULT_WEIGHTS[args.dataset]
    if args.dir is None:  # before torch is imported: a missing folder is refused at once
        if args.dataset != "crdld":
            raise ConfigError("perception eval: give the dataset folder DIR (made by `optnav perception dataset`)")
        args.dir = str(crdld_root(args.data_root) / "val")
    from optnav.perception.network.evaluate import evaluate_crdld, evaluate_synthetic, write_residuals

    if args.residuals:
        from optnav.files import check_out_file

        if args.dataset != "crdld":
            raise ConfigError("--residuals needs --dataset crdld (the synthetic evaluation has no labelled lanes)")
        check_out_file(args.residuals, "--residuals")
    try:
        if args.dataset == "crdld":
            res = evaluate_crdld(Path(args.dir), weights, limit=args.limit, backend=args.backend)
        else:
            res = evaluate_synthetic(Path(args.dir), weights, limit=args.limit, backend=args.backend)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    frames = res.pop("frames", None)
    if args.residuals:
        write_residuals(Path(args.residuals), frames)
    if res.get("skipped_unreadable"):
        shown = ", ".join(res["unreadable_files"][:3]) + (", …" if res["skipped_unreadable"] > 3 else "")
        log.warning(f"skipped {res['skipped_unreadable']} unreadable file(s) of '{args.dir}': {shown}")
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            pct = k in ("pixel_accuracy", "precision", "recall", "iou", "f1")
            print(f"{k:>20}: {100 * v:.1f} %" if pct else f"{k:>20}: {v:.4g}" if isinstance(v, float) else f"{k:>20}: {v}")
    return 0


def cmd_error_model(args) -> int:
    """Fit (``--fit``) or show the perception error model, its statistics beside the real-image ones."""
    from optnav.perception.config import PerceptionConfig, error_model_path
    from optnav.perception.modes.error_model import DEFAULT_MODEL, load_model, model_statistics

    path = error_model_path(args.model or "")
    try:
        if args.fit:
            from optnav.perception.modes.error_model_fit import crdld_residuals, fit, save

            weights = Path(args.weights) if args.weights else DEFAULT_WEIGHTS["crdld"]
            out = Path(args.out) if args.out else path
            if out.resolve() == DEFAULT_MODEL.resolve() and not args.force and args.out is None:
                raise ConfigError(f"--fit would overwrite the shipped model {DEFAULT_MODEL}; give --out M.json (or --force)")
            params = fit(crdld_residuals(Path(args.fit), weights, limit=args.limit))
            save(params, out)
            path = out
            load_model.cache_clear()
        params = load_model(str(path))
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    cfg = PerceptionConfig()
    tau = args.tau if args.tau is not None else cfg.error_model_tau
    model = model_statistics(params, tau, cfg.error_model_no_path_tau, scale=args.scale)
    src = params.get("source") or {}
    shipped = DEFAULT_WEIGHTS["crdld"]
    same = None  # was it fitted to the shipped CRDLD checkpoint? (None: the fit did not record its checkpoint)
    if src.get("weights_sha256") and shipped.is_file():
        from optnav.perception.modes.error_model_fit import file_sha256

        same = src["weights_sha256"] == file_sha256(shipped)
    res = {"model_file": str(path), "source": params.get("source"), "fitted_to_shipped_checkpoint": same, "tau_s": tau, "scale": args.scale,
           "scoring": params.get("scoring", "strict (fitted before side-tolerant scoring)"),
           "real_image_statistics": params.get("real_image_statistics"),
           "real_image_statistics_strict": params.get("real_image_statistics_strict"),
           "real_ground_statistics": params.get("real_ground_statistics"), "no_path_rate_real": params["no_path_rate"],
           "model_statistics": model}
    if args.json:
        print(json.dumps(res))
        return 0
    print(f"error model {path} (from {src.get('weights')} on {src.get('dataset')}, {src.get('images')} images)")
    if same is not None:
        print(f"  fitted to checkpoint sha256 {src['weights_sha256'][:12]}…: "
              + (f"the shipped {shipped.name}" if same else f"not the shipped {shipped.name} (refit to it: --fit DIR --out M.json)"))
    ri = params.get("real_image_statistics") or {}
    rs = params.get("real_image_statistics_strict")
    print(f"  scoring: {res['scoring']}")
    for k, unit in (("heading_error_deg", "deg"), ("offset_error_frac", "of width")):
        s = ri.get(k, {})
        print(f"  real images  |{k}|: mean {s.get('mean', float('nan')):.3g}, median {s.get('median', float('nan')):.3g}, p90 {s.get('p90', float('nan')):.3g} {unit}"
              + (f"  (strict: {rs[k]['mean']:.3g} / {rs[k]['median']:.3g} / {rs[k]['p90']:.3g})" if rs else ""))
    rg = params.get("real_ground_statistics") or {}
    print(f"  {'':22}{'real (ground)':>28}{f'model (s = {args.scale:g})':>28}")
    for k, unit in (("offset_m", "m"), ("heading_deg", "deg")):
        r, m = rg.get(k, {}), model[k]
        fmt = lambda d: f"{d.get('mean', float('nan')):.3g} / {d.get('median', float('nan')):.3g} / {d.get('p90', float('nan')):.3g}"
        print(f"  |{k}| mean/median/p90 [{unit}]".ljust(38) + f"{fmt(r):>24}{fmt(m):>28}")
    print("  no-path rate".ljust(38) + f"{params['no_path_rate']:>24.4f}{model['no_path_rate']:>28.4f}")
    print(f"  offset rank correlation one tau ({tau:g} s, assumed) apart: {model['offset_rank_correlation_at_tau']:.3f} "
          f"(real: not measurable from single images)")
    return 0


def cmd_segment(args) -> int:
    """Masks and overlays of image files (:mod:`optnav.perception.runtime.segment`) into ``--out``."""
    from optnav.files import METRIC_DIGITS, check_out_dir, write_json

    check_out_dir(args.out, "--out")
    images = [Path(p) for p in args.images]
    for image in images:  # before the model loads: a typo is told at once, in one line
        if not image.is_file():
            raise ConfigError(f"image '{image}' {'is a folder' if image.is_dir() else 'does not exist'}")
    stems = [p.stem for p in images]
    dup = next((s for s in stems if stems.count(s) > 1), None)
    if dup is not None:
        raise ConfigError(f"two images are named '{dup}': their masks would overwrite each other; segment them into separate --out folders")
    weights = Path(args.weights) if args.weights else DEFAULT_WEIGHTS[args.dataset]
    scenario = None
    if args.scenario or args.set:
        from optnav.scenario import load_scenario

        scenario = load_scenario(args.scenario or "default", list(args.set or []))
    from optnav.perception.runtime.segment import ImageSegmenter, segment_files

    try:
        seg = ImageSegmenter(weights, scenario.camera if scenario else None, scenario.perception if scenario else None)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    out = Path(args.out)
    created = not out.exists()
    try:
        rows, skipped = segment_files(seg, images, out)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if not rows:  # the error alone: no warning line before it, and no empty --out left behind
        if created:
            out.rmdir()
        raise ConfigError(f"no readable image among the {len(images)} given ({skipped[0] if skipped else ''})")
    for s in skipped:
        log.warning(f"skipped unreadable image {s}")
    write_json(out / "segment.json", {"weights": str(weights), "view": seg.view, "images": rows, "skipped": skipped}, digits=METRIC_DIGITS)
    log.info(f"{len(rows)} image(s) segmented into {out} (masks 0/255 PNG, overlays, segment.json)")
    return 0


def _no_command(args) -> int:
    """``optnav perception`` alone: one line naming the commands (stderr, exit 2), as for any missing argument."""
    raise ConfigError("perception needs a command: dataset, train, eval, segment or error-model (see `optnav perception --help`)")


def register(subparsers) -> None:
    p = subparsers.add_parser("perception", help="synthetic datasets, U-Net training, evaluation and segmentation of images")
    sub = p.add_subparsers(dest="perception_cmd", metavar="{dataset,train,eval,segment,error-model}")
    p.set_defaults(func=_no_command)

    d = sub.add_parser("dataset", help="write synthetic camera image/mask pairs with metadata")
    d.add_argument("--out", required=True, help="output folder")
    d.add_argument("--n", type=bounded(int, ge=1, le=100_000), required=True, help="number of samples (at most 100,000)")
    d.add_argument("--split", default="all", choices=["train", "heldout", "all"],
                   help="conditions: train (mild shadows, sparse weeds), heldout (strongest shadows, densest weeds), all")
    d.add_argument("--seed", type=SEED, default=0)
    d.add_argument("--quiet", action="store_true")
    d.set_defaults(func=cmd_dataset)

    t = sub.add_parser("train", help="train the path U-Net (early stopping on validation IoU)")
    t.add_argument("--dataset", default="synthetic", choices=["synthetic", "crdld"])
    t.add_argument("--data", help="synthetic train folder, or the CRDLD folder (default: <data root>/crdld)")
    t.add_argument("--data-root", metavar="DIR", help="folder holding crdld/ (default: $OPTNAV_DATA)")
    t.add_argument("--val", help="synthetic validation folder")
    t.add_argument("--out", required=True, help="checkpoint file to write (e.g. results/perception/unet.pt; not the shipped ones)")
    t.add_argument("--force", action="store_true", help="allow --out in the shipped checkpoints folder (optnav/perception/checkpoints/)")
    t.add_argument("--depth", type=bounded(int, ge=1, le=6), default=3, help="U-Net stages (1 to 6)")
    t.add_argument("--width", type=bounded(int, ge=1, le=256), default=8, help="channels of the first stage (1 to 256)")
    t.add_argument("--block", default="double", choices=["double", "dsres"],
                   help="U-Net block: double (conv3x3 x2) or dsres (residual depthwise-separable)")
    t.add_argument("--downsample", type=bounded(int, ge=1, le=MAX_DOWNSAMPLE), default=1,
                   help=f"run the U-Net at 1/N of the input resolution (area pooling in, bilinear logits out; 1 to {MAX_DOWNSAMPLE}, default 1)")
    t.add_argument("--epochs", type=bounded(int, ge=1, le=10_000), default=30)
    t.add_argument("--batch", type=bounded(int, ge=1, le=4096), default=16)
    t.add_argument("--lr", type=bounded(float, gt=0.0, le=1.0), default=3e-3, help="peak learning rate (> 0, ≤ 1)")
    t.add_argument("--patience", type=bounded(int, ge=1, le=10_000), default=5, help="epochs without a better validation IoU before stopping")
    t.add_argument("--seed", type=SEED, default=0)
    t.add_argument("--threads", type=bounded(int, ge=1, le=256), default=1, help="torch threads (default 1; 2 thrash on a shared 2-core CPU)")
    t.add_argument("--max-minutes", type=bounded(float, gt=0.0, le=10_080.0), default=20.0, help="stop after this wall time [min] (≤ one week)")
    t.add_argument("--size", type=_size, default=(128, 128), help="CRDLD network input WIDTHxHEIGHT (default 128x128)")
    t.add_argument("--aug-masks", default="warp", choices=["warp", "lines"],
                   help="warp: the path mask moves with the image (default); lines (CRDLD): the row lines move and the "
                   "mask is derived again after the geometry, the band either side of the augmented bottom centre")
    t.add_argument("--min-scale", type=bounded(float, ge=0.1, le=1.25), default=0.95,
                   help="smallest zoom of the perspective augmentation (scale range MIN..1.25; < 1 zooms out; 0.1 to 1.25, default 0.95)")
    t.add_argument("--centre", type=bounded(float, ge=0.0, le=1.0), default=0.0,
                   help="with --aug-masks lines: share of samples shifted so that a row line lies within ±3 %% of the "
                   "width of the bottom centre (a camera over a crop row; 0 to 1, default 0)")
    t.add_argument("--row-lines", action="store_true",
                   help="with --aug-masks lines: a second output learns the labelled row lines, and the path is derived "
                   "from them as the labels' masks are (optnav.perception.runtime.row_lines)")
    t.add_argument("--mix", metavar="DIR",
                   help="with --dataset crdld: mix in the perspective renders of this synthetic set (`optnav perception dataset`), "
                   "resized to --size; only those whose path holds the bottom centre")
    t.add_argument("--mix-share", type=bounded(float, ge=0.05, le=0.9), default=0.2,
                   help="with --mix: the renders' share of each epoch's samples (0.05 to 0.9, default 0.2)")
    t.add_argument("--ema", type=bounded(float, ge=0.0, le=0.9999), default=0.0, metavar="DECAY",
                   help="score and keep an exponential moving average of the weights with this decay per step "
                   "(0 to 0.9999, e.g. 0.998; 0 = off, the default)")
    t.add_argument("--history", help="write the per-epoch history JSON here")
    t.add_argument("--quiet", action="store_true")
    t.set_defaults(func=cmd_train)

    e = sub.add_parser("eval", help="Table-1 metrics (and, for CRDLD, centre-lane heading/offset errors)")
    e.add_argument("dir", nargs="?", default=None,
                   help="dataset folder (synthetic, or a CRDLD split with image/ and label/; default for crdld: <data root>/crdld/val)")
    e.add_argument("--data-root", metavar="DIR", help="folder holding crdld/ (default: $OPTNAV_DATA)")
    e.add_argument("--dataset", default="synthetic", choices=["synthetic", "crdld"])
    e.add_argument("--weights", help="checkpoint (default: the shipped one for --dataset)")
    e.add_argument("--limit", type=bounded(int, ge=1, le=10_000_000), help="evaluate only the first N images (N ≥ 1)")
    e.add_argument("--backend", default="auto", choices=["auto", "onnx", "torch"],
                   help="network runtime (auto: ONNX Runtime when installed, else torch)")
    e.add_argument("--residuals", help="CRDLD: write the per-image centre-lane residuals (CSV) here")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=cmd_eval)

    m = sub.add_parser("error-model", help="the perception error model (perception.mode = error-model): fit it to a CRDLD eval, show its statistics")
    m.add_argument("--fit", metavar="CRDLD_SPLIT", help="fit to this CRDLD split (e.g. ../shared/data/crdld/val) with --weights")
    m.add_argument("--weights", help="perspective-image checkpoint to evaluate (default: the shipped unet_crdld.pt)")
    m.add_argument("--model", help="model JSON to show (default: the shipped perception/error_model_crdld.json, the fit of the shipped CRDLD checkpoint; a bare name: a shipped fit, e.g. error_model_crdld_b06af14.json, the calibrated scenarios')")
    m.add_argument("--out", help="where --fit writes the model JSON (default: --model; the shipped file needs --force)")
    m.add_argument("--force", action="store_true", help="let --fit overwrite the shipped model")
    m.add_argument("--limit", type=bounded(int, ge=10, le=10_000_000), help="fit on the first N images only (N ≥ 10)")
    m.add_argument("--tau", type=bounded(float, gt=0.0, le=600.0), help="persistence [s] for the model's statistics (default perception.error_model_tau)")
    m.add_argument("--scale", type=bounded(float, ge=0.0, le=10.0), default=1.0,
                   help="the model's statistics at perception.error_model_scale = S (default 1, the fitted network; paper-vision and paper-hybrid ship 0.09)")
    m.add_argument("--json", action="store_true")
    m.set_defaults(func=cmd_error_model)

    g = sub.add_parser("segment", help="path masks and overlays of image files (PNG) with a U-Net checkpoint",
                       description="Segment each IMAGE (JPEG/PNG) with the U-Net and write, into --out, <name>_mask.png "
                       "(path = 255), <name>_overlay.png (the image with the path tinted) and segment.json (per image: path "
                       "fraction, time; for perspective checkpoints the centre lane's heading [deg] and bottom offset [fraction of the width], "
                       "as `perception eval` measures it; for bird's-eye checkpoints the fitted lateral offset, heading error and width).")
    g.add_argument("images", nargs="+", metavar="IMAGE", help="image files")
    g.add_argument("--out", required=True, metavar="DIR", help="output folder")
    g.add_argument("--dataset", default="crdld", choices=["crdld", "synthetic"],
                   help="which shipped checkpoint without --weights: crdld (real perspective images, any size; default) or "
                   "synthetic (the simulator's camera images, through the bird's-eye pipeline)")
    g.add_argument("--weights", help="checkpoint (default: the shipped one for --dataset)")
    g.add_argument("--scenario", help="scenario whose camera and perception settings the bird's-eye pipeline uses (default: default)")
    g.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario key (camera.*, perception.*)")
    g.set_defaults(func=cmd_segment)
