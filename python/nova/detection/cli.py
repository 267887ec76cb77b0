"""`nova detector dataset | train | eval`: the neural detector's data set, training and evaluation."""

from __future__ import annotations

import argparse
import json
import sys


def _cmd_dataset(args: argparse.Namespace) -> int:
    from nova.detection.dataset import write_dataset

    counts = write_dataset(args.out, images=args.images, seed=args.seed, progress=not args.quiet,
                           people=args.people, person_rows=args.person_rows, person_crops=args.person_crops)
    print(json.dumps({"out": args.out, "images": counts}))
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    try:
        import torch  # noqa: F401
    except ImportError:
        print("nova: error: nova detector train needs torch, a training-only extra: pip install "
              "'nova-autonomy[train]' (inference needs only onnxruntime)", file=sys.stderr)
        return 2
    from nova.detection.train import TrainSettings, train

    s = TrainSettings(epochs=args.epochs, batch=args.batch, lr=args.lr, seed=args.seed, threads=args.threads,
                      width=args.width, max_iters=args.max_iters, max_images=args.max_images,
                      max_minutes=args.max_minutes)
    result = train(args.data, args.out, s, checkpoint=args.checkpoint, resume=not args.no_resume,
                   progress=not args.quiet)
    print(json.dumps(result))
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from nova.detection.train import calibrate_model

    out = calibrate_model(args.model, args.data, args.fp_per_100)
    print(json.dumps({k: out[k] for k in ("models", "threshold", "per_class", "val_images", "rule")}))
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    from nova.detection.evaluate import evaluate, format_report

    report = evaluate(model=args.model, model_full=args.model_full, frames=args.frames, out_dir=args.out,
                      threshold=args.threshold, progress=not args.quiet and not args.json, decoys=args.decoys)
    print(json.dumps(report, indent=1) if args.json else format_report(report))
    return 0


def _range(text: str):
    lo, sep, hi = text.partition("-")
    try:
        if not sep:
            raise ValueError
        return int(lo), int(hi)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected LO-HI (two integers), got {text!r}") from None


def add_parser(sub) -> None:
    """Register `nova detector …` on the top-level subparsers."""
    from nova.detection.dataset import PEOPLE, PERSON_CROPS, PERSON_ROWS

    p = sub.add_parser("detector", help="the neural detector: render a data set, train, evaluate")
    dsub = p.add_subparsers(dest="detector_cmd", required=True, metavar="ACTION")

    d = dsub.add_parser("dataset", help="render a labelled YOLO-layout data set from the simulator")
    d.add_argument("--out", required=True, help="output folder (images/, labels/, data.yaml)")
    d.add_argument("--images", type=int, default=6000, help="number of images (half zoom crops, half full frames)")
    d.add_argument("--seed", type=int, default=0, help="scene seeds are seed·1000 + scene index")
    d.add_argument("--people", type=_range, default=f"{PEOPLE[0]}-{PEOPLE[1]}", metavar="LO-HI",
                   help="random mannequins per scene, drawn from [LO, HI) (default %(default)s)")
    d.add_argument("--person-rows", type=float, default=PERSON_ROWS, metavar="P",
                   help="share of scenes with a row of three identical mannequins (default %(default)s)")
    d.add_argument("--person-crops", type=float, default=PERSON_CROPS, metavar="P",
                   help="share of views with a mannequin whose zoom crop is cut around one (default %(default)s)")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.set_defaults(func=_cmd_dataset)

    c = dsub.add_parser("calibrate", help="choose a model's operating thresholds (one, and one per class) on a data "
                                          "set's validation split and write them into its metadata")
    c.add_argument("--model", required=True, help="the 320×256 ONNX model (its _640x480 twin beside it gets the same)")
    c.add_argument("--data", required=True, help="a data set folder written by `nova detector dataset`")
    c.add_argument("--fp-per-100", type=float, default=0.5,
                   help="false positives per 100 validation images allowed (all classes together)")
    c.set_defaults(func=_cmd_calibrate)

    t = dsub.add_parser("train", help="train NOVA's detector (needs the 'train' extra: torch) and export ONNX")
    t.add_argument("--data", required=True, help="a data set folder written by `nova detector dataset`")
    t.add_argument("--out", required=True, help="output MODEL.onnx (320×256 input; a _640x480 twin beside it)")
    t.add_argument("--epochs", type=int, default=30)
    t.add_argument("--batch", type=int, default=16)
    t.add_argument("--lr", type=float, default=2e-3)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    t.add_argument("--width", type=int, default=16, help="channels of the stem's second stage (model size)")
    t.add_argument("--max-iters", type=int, default=0, help="stop after this many iterations (0: all epochs)")
    t.add_argument("--max-minutes", type=float, default=0.0, help="a training-time budget: the learning-rate schedule follows it and training ends (and exports) "
                   "when it is spent (0: none)")
    t.add_argument("--max-images", type=int, default=0, help="use at most this many training images (0: all)")
    t.add_argument("--checkpoint", default=None, help="checkpoint file (default: MODEL.onnx.ckpt)")
    t.add_argument("--no-resume", action="store_true", help="start afresh even if the checkpoint exists")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(func=_cmd_train)

    e = dsub.add_parser("eval", help="evaluate a detector on a held-out rendered test set")
    e.add_argument("--model", default=None, help="320×256 ONNX model (default: the shipped one)")
    e.add_argument("--model-full", default=None, help="640×480 ONNX model (default: the shipped twin)")
    e.add_argument("--frames", type=int, default=400, help="held-out views to render")
    e.add_argument("--decoys", type=int, default=12, help="decoy trials (three mannequins; 0: none)")
    e.add_argument("--threshold", type=float, default=None, help="operating confidence (default: the model's)")
    e.add_argument("--out", default=None, help="folder for the PNG plots and report.json")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    e.set_defaults(func=_cmd_eval)


if __name__ == "__main__":  # pragma: no cover
    parser = argparse.ArgumentParser(prog="nova")
    add_parser(parser.add_subparsers(dest="command", required=True))
    a = parser.parse_args()
    sys.exit(a.func(a))
