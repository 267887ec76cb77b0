"""Export a Depth-Anything-V2 network (the seed's relative-disparity network) to a fixed-size ONNX file that
:class:`nova.depth.OnnxRelativeDisparity` reads, and check the export against torch.

Needs torch and transformers (``pip install 'nova-autonomy[dav2]'``); nothing is downloaded: the
weights are a local Hugging Face directory the user already has (``--weights DIR``), or, without one, a randomly
initialised ViT-S of the same architecture (what the tests use: the export's correctness, not its depth).

    nova depth export-dav2 --out dav2_252x336.onnx [--size 252x336] [--weights DIR]

One fixed input size per file: Depth-Anything-V2's dynamic-shape ONNX export was measured on this project's machines
to give wrong results silently. Both sides must be multiples of the ViT's 14-pixel patch.
"""

from __future__ import annotations

import os
from typing import Optional, Tuple

import numpy as np

__all__ = ["PATCH_PX", "check_export", "depth_anything_v2_small", "export_depth_anything_v2", "parse_size"]

PATCH_PX = 14


def parse_size(text: str) -> Tuple[int, int]:
    """'HxW' → (H, W), both positive multiples of 14; ValueError naming the form otherwise."""
    try:
        h, w = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise ValueError(f"size must be HxW in pixels (e.g. 252x336), got {text!r}") from None
    if h <= 0 or w <= 0 or h % PATCH_PX or w % PATCH_PX:
        raise ValueError(f"size {h}x{w}: both sides must be positive multiples of the {PATCH_PX}-px patch "
                         f"(e.g. 252x336)")
    return h, w


def depth_anything_v2_small(seed: int = 0):
    """A randomly initialised Depth-Anything-V2 ViT-S (the Small model's architecture: DINOv2 ViT-S/14 backbone,
    DPT head with neck widths 48–384, fusion 64), in eval mode."""
    import torch
    from transformers import DepthAnythingConfig, DepthAnythingForDepthEstimation, Dinov2Config

    backbone = Dinov2Config(hidden_size=384, num_hidden_layers=12, num_attention_heads=6, patch_size=PATCH_PX,
                            image_size=518, out_features=["stage3", "stage6", "stage9", "stage12"],
                            reshape_hidden_states=False)
    config = DepthAnythingConfig(backbone_config=backbone, reassemble_hidden_size=384, patch_size=PATCH_PX,
                                 neck_hidden_sizes=[48, 96, 192, 384], fusion_hidden_size=64, head_hidden_size=32,
                                 depth_estimation_type="relative")
    torch.manual_seed(seed)
    return DepthAnythingForDepthEstimation(config).eval()


class _Disparity:
    """The model as a function image [1, 3, H, W] → predicted relative disparity [1, H, W] (torch.nn.Module)."""

    def __new__(cls, model):
        import torch

        class Wrapped(torch.nn.Module):
            def __init__(self, m):
                super().__init__()
                self.m = m

            def forward(self, pixel_values):
                return self.m(pixel_values=pixel_values).predicted_depth

        return Wrapped(model).eval()


def export_depth_anything_v2(out: str, size_hw: Tuple[int, int] = (252, 336), weights: Optional[str] = None,
                             seed: int = 0, opset: int = 17) -> dict:
    """Write the fixed-size ONNX file ``out`` and check it against torch on a random input (:func:`check_export`);
    returns that check's numbers. ``weights``: a local Hugging Face model directory (never downloaded)."""
    import torch

    h, w = size_hw
    parse_size(f"{h}x{w}")
    if weights is not None:
        from transformers import DepthAnythingForDepthEstimation

        if not os.path.isdir(weights):
            raise ValueError(f"--weights {weights!r} is not a directory (a local Hugging Face model directory)")
        model = DepthAnythingForDepthEstimation.from_pretrained(weights, local_files_only=True).eval()
    else:
        model = depth_anything_v2_small(seed)
    net = _Disparity(model)
    example = torch.zeros(1, 3, h, w)
    with torch.no_grad():
        torch.onnx.export(net, (example,), out, input_names=["pixel_values"], output_names=["disparity"],
                          opset_version=opset, dynamo=False)
    import onnx

    m = onnx.load(out)
    for key, value in (("nova_depth", "relative disparity, larger = nearer; input RGB/255 normalised by ImageNet "
                                      "mean/std"), ("source", weights or f"random init, seed {seed}")):
        entry = m.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.save(m, out)
    return check_export(net, out, size_hw)


def check_export(net, path: str, size_hw: Tuple[int, int], seed: int = 1) -> dict:
    """Largest absolute and relative difference between torch and onnxruntime on one random normalised input."""
    import onnxruntime as ort
    import torch

    h, w = size_hw
    x = np.random.default_rng(seed).standard_normal((1, 3, h, w)).astype(np.float32)
    with torch.no_grad():
        ref = net(torch.from_numpy(x)).numpy()
    sess = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    got = sess.run(None, {sess.get_inputs()[0].name: x})[0]
    if got.shape != ref.shape:
        raise ValueError(f"the export's output has shape {got.shape}, torch's {ref.shape}")
    diff = float(np.max(np.abs(got - ref)))
    return {"shape": list(got.shape), "max_abs_diff": diff,
            "max_rel_diff": diff / max(float(np.max(np.abs(ref))), 1e-12)}
