"""`nova depth export-dav2`: a fixed-size Depth-Anything-V2 ONNX file for ``--depth onnx:FILE``."""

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
              "'nova-autonomy[train]' transformers (inference needs only onnxruntime)", file=sys.stderr)
        return 2
    from nova.depth.export import export_depth_anything_v2, parse_size

    check = export_depth_anything_v2(args.out, parse_size(args.size), weights=args.weights, seed=args.seed)
    print(json.dumps({"out": args.out, **check}))
    return 0


def add_parser(sub) -> None:
    """Register `nova depth …` on the top-level subparsers."""
    p = sub.add_parser("depth", help="the monocular relative-disparity network: export one to ONNX")
    dsub = p.add_subparsers(dest="depth_cmd", required=True, metavar="ACTION")
    e = dsub.add_parser("export-dav2", help="export Depth-Anything-V2 (local weights, or a random ViT-S) at one "
                                            "fixed size and check it against torch")
    e.add_argument("--out", required=True, help="output FILE.onnx")
    e.add_argument("--size", default="252x336", help="input HxW, multiples of 14 (default 252x336)")
    e.add_argument("--weights", default=None, help="a local Hugging Face model directory (never downloaded); "
                                                    "default: a randomly initialised ViT-S (tests, timing)")
    e.add_argument("--seed", type=int, default=0, help="the random initialisation's seed")
    e.set_defaults(func=_cmd_export)
