"""`nova depth dataset | train | eval | export-dav2`: NOVA's relative-disparity network (its data set, training and
evaluation) and a fixed-size Depth-Anything-V2 ONNX file for ``--depth onnx:FILE``."""

from __future__ import annotations

import argparse
import json
import sys


def _cmd_export(args: argparse.Namespace) -> int:
    try:
        import torch  # noqa: F401
        import transformers  # noqa: F401
    except ImportError:
        print("nova: error: nova depth export-dav2 needs torch and transformers: pip install "
              "'nova-autonomy[dav2]' (inference needs only onnxruntime)", file=sys.stderr)
        return 2
    from nova.depth.export import export_depth_anything_v2, parse_size

    check = export_depth_anything_v2(args.out, parse_size(args.size), weights=args.weights, seed=args.seed)
    print(json.dumps({"out": args.out, **check}))
    return 0


def _cmd_dataset(args: argparse.Namespace) -> int:
    from nova.depth.dataset import write_depth_dataset

    print(json.dumps({"out": args.out, "images": write_depth_dataset(args.out, args.images, args.seed,
                                                                     progress=not args.quiet)}))
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    try:
        import torch  # noqa: F401
    except ImportError:
        print("nova: error: nova depth train needs torch, a training-only extra: pip install 'nova-autonomy[train]' "
              "(inference needs only onnxruntime)", file=sys.stderr)
        return 2
    from nova.depth.train import DepthTrainSettings, train_depth

    s = DepthTrainSettings(epochs=args.epochs, batch=args.batch, lr=args.lr, seed=args.seed, threads=args.threads,
                           max_minutes=args.max_minutes, completion_weight=args.completion_weight)
    out = train_depth(args.data, args.out, s, progress=not args.quiet, resume=not args.no_resume, init=args.init)
    print(json.dumps(out))
    return 0


def _cmd_eval(args: argparse.Namespace) -> int:
    from nova.depth.evaluate import evaluate_depth, format_depth_report

    report = evaluate_depth(args.model, args.frames, progress=not args.quiet and not args.json, threads=args.threads)
    print(json.dumps(report, indent=1) if args.json else format_depth_report(report))
    return 0


def add_parser(sub) -> None:
    """Register `nova depth …` on the top-level subparsers."""
    p = sub.add_parser("depth", help="the monocular relative-disparity network: export one to ONNX")
    dsub = p.add_subparsers(dest="depth_cmd", required=True, metavar="ACTION")
    d = dsub.add_parser("dataset", help="render RGB images and their true disparity at the network's input size")
    d.add_argument("--out", required=True, help="output folder (train/, val/, test/, meta.json)")
    d.add_argument("--images", type=int, default=3000, help="number of views")
    d.add_argument("--seed", type=int, default=0, help="scene seeds are seed·1000 + 500 + scene index")
    d.add_argument("--quiet", action="store_true", help="no progress bar")
    d.set_defaults(func=_cmd_dataset)
    t = dsub.add_parser("train", help="train NOVA's depth network (needs torch) and export it as ONNX (160×120)")
    t.add_argument("--data", required=True, help="a folder written by `nova depth dataset`")
    t.add_argument("--out", required=True, help="output MODEL.onnx")
    t.add_argument("--epochs", type=int, default=40)
    t.add_argument("--batch", type=int, default=16)
    t.add_argument("--lr", type=float, default=2e-3)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    t.add_argument("--max-minutes", type=float, default=0.0, help="a training-time budget: the schedule follows it "
                                                                  "and training ends (and exports) there (0: none)")
    t.add_argument("--completion-weight", type=float, default=0.0,
                   help="weight of the completion loss (the quadratic fit's relative error; 0: none)")
    t.add_argument("--init", default=None, help="start from this checkpoint's weights (fine-tuning; fresh schedule)")
    t.add_argument("--no-resume", action="store_true", help="start afresh even if MODEL.onnx.ckpt exists")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.set_defaults(func=_cmd_train)
    e = dsub.add_parser("eval", help="AbsRel of the completed depth on held-out renders: stereo alone, the simulated "
                                     "stand-in, the network")
    e.add_argument("--model", default=None, help="the network's ONNX file (default: NOVA's shipped one)")
    e.add_argument("--frames", type=int, default=120, help="held-out views")
    e.add_argument("--threads", type=int, default=2, help="onnxruntime threads")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.add_argument("--quiet", action="store_true", help="no progress bar")
    e.set_defaults(func=_cmd_eval)
    e = dsub.add_parser("export-dav2", help="export Depth-Anything-V2 (local weights, or a random ViT-S) at one "
                                            "fixed size and check it against torch")
    e.add_argument("--out", required=True, help="output FILE.onnx")
    e.add_argument("--size", default="252x336", help="input HxW, multiples of 14 (default 252x336)")
    e.add_argument("--weights", default=None, help="a local Hugging Face model directory (never downloaded); "
                                                    "default: a randomly initialised ViT-S (tests, timing)")
    e.add_argument("--seed", type=int, default=0, help="the random initialisation's seed")
    e.set_defaults(func=_cmd_export)
