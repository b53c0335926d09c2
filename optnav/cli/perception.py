"""``optnav perception {dataset, train, eval}``.

    optnav perception dataset --out DIR --n N [--split train|heldout|all] [--seed S]
    optnav perception train --data DIR --val DIR --out W.pt [--depth 3 --width 8 ...]
    optnav perception train --dataset crdld --data ../shared/data/crdld --out W.pt
    optnav perception eval DIR [--dataset synthetic|crdld] [--weights W.pt] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from optnav.config import ConfigError

from optnav.perception.config import CHECKPOINTS, CRDLD_ROOT, DEFAULT_WEIGHTS


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size '{text}': expected WIDTHxHEIGHT, e.g. 128x128") from None
    return w, h


def cmd_dataset(args) -> int:
    from optnav.sim2d.datasets import write_synthetic

    try:
        out = write_synthetic(Path(args.out), args.n, seed=args.seed, split=args.split, progress=not args.quiet)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    print(f"wrote {args.n} samples to {out}")
    return 0


def _load_sets(args):
    from optnav.perception.datasets import load_crdld, load_synthetic

    if args.dataset == "crdld":
        root = Path(args.data or CRDLD_ROOT)
        return load_crdld(root / "train", size=args.size), load_crdld(root / "val", size=args.size)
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
    from optnav.perception.train import train

    check_checkpoint_out(Path(args.out), args.force)  # before any data is read
    try:
        tr, va = _load_sets(args)
        meta = {"dataset": args.dataset, "command": "optnav perception " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else ""}
        res = train(tr, va, Path(args.out), depth=args.depth, width=args.width, epochs=args.epochs, batch=args.batch,
                    lr=args.lr, patience=args.patience, seed=args.seed, threads=args.threads,
                    max_minutes=args.max_minutes, progress=not args.quiet, meta=meta)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    res.update(train_images=len(tr), val_images=len(va), skipped=tr.skipped + va.skipped, out=str(args.out))
    if args.history:
        from optnav.files import write_json

        write_json(Path(args.history), res)
    print(json.dumps({k: v for k, v in res.items() if k != "history"}))
    return 0


def cmd_eval(args) -> int:
    from optnav.perception.evaluate import evaluate_crdld, evaluate_synthetic

    weights = Path(args.weights) if args.weights else DEFAULT_WEIGHTS[args.dataset]
    try:
        if args.dataset == "crdld":
            res = evaluate_crdld(Path(args.dir), weights, limit=args.limit)
        else:
            res = evaluate_synthetic(Path(args.dir), weights, limit=args.limit)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            pct = k in ("pixel_accuracy", "precision", "recall", "iou", "f1")
            print(f"{k:>20}: {100 * v:.1f} %" if pct else f"{k:>20}: {v:.4g}" if isinstance(v, float) else f"{k:>20}: {v}")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser("perception", help="synthetic datasets, U-Net training and evaluation")
    sub = p.add_subparsers(dest="perception_cmd", metavar="{dataset,train,eval}")
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])

    d = sub.add_parser("dataset", help="write synthetic camera image/mask pairs with metadata")
    d.add_argument("--out", required=True, help="output folder")
    d.add_argument("--n", type=int, required=True, help="number of samples")
    d.add_argument("--split", default="all", choices=["train", "heldout", "all"],
                   help="conditions: train (mild shadows, sparse weeds), heldout (strongest shadows, densest weeds), all")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--quiet", action="store_true")
    d.set_defaults(func=cmd_dataset)

    t = sub.add_parser("train", help="train the path U-Net (early stopping on validation IoU)")
    t.add_argument("--dataset", default="synthetic", choices=["synthetic", "crdld"])
    t.add_argument("--data", help="synthetic train folder, or the CRDLD root (default ../shared/data/crdld)")
    t.add_argument("--val", help="synthetic validation folder")
    t.add_argument("--out", required=True, help="checkpoint file to write (e.g. results/perception/unet.pt; not the shipped ones)")
    t.add_argument("--force", action="store_true", help="allow --out in the shipped checkpoints folder (optnav/perception/checkpoints/)")
    t.add_argument("--depth", type=int, default=3)
    t.add_argument("--width", type=int, default=8)
    t.add_argument("--epochs", type=int, default=30)
    t.add_argument("--batch", type=int, default=16)
    t.add_argument("--lr", type=float, default=3e-3)
    t.add_argument("--patience", type=int, default=5)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--threads", type=int, default=1, help="torch threads (default 1; 2 thrash on a shared 2-core CPU)")
    t.add_argument("--max-minutes", type=float, default=20.0)
    t.add_argument("--size", type=_size, default=(128, 128), help="CRDLD network input WIDTHxHEIGHT (default 128x128)")
    t.add_argument("--history", help="write the per-epoch history JSON here")
    t.add_argument("--quiet", action="store_true")
    t.set_defaults(func=cmd_train)

    e = sub.add_parser("eval", help="Table-1 metrics (and, for CRDLD, centre-lane heading/offset errors)")
    e.add_argument("dir", help="dataset folder (synthetic, or a CRDLD split with image/ and label/)")
    e.add_argument("--dataset", default="synthetic", choices=["synthetic", "crdld"])
    e.add_argument("--weights", help="checkpoint (default: the shipped one for --dataset)")
    e.add_argument("--limit", type=int, help="evaluate only the first N images")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=cmd_eval)
