"""NOVA's own relative-disparity network (`nova depth train`): a small U-Net trained on `nova depth dataset`'s
renders with a scale- and shift-invariant loss, exported as a fixed-size ONNX file for
:class:`nova.depth.OnnxRelativeDisparity`. Torch is for training only.

* **Net**: encoder 3 → 8 → 16 → 24 → 32 channels (three stride-2 stages, two 3×3 conv + BN + ReLU each), a decoder
  that upsamples (bilinear) and fuses each skip with one conv, a 1×1 head and a softplus: relative disparity ≥ 0,
  larger = nearer. Input 160×120 RGB in [0, 1] normalised by ImageNet's mean / std (the backend's default).
* **Loss** (MiDaS' scale-and-shift-invariant form): prediction and target each normalised per image by their median
  and mean absolute deviation, then L1, plus a gradient-matching term of the difference at four scales (sharp
  edges: the completion fits the stereo on them).
* **Augmentations**: horizontal flip (on top of the data set's brightness, blur, noise).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass
from typing import Dict, Optional

import numpy as np

from nova.depth.dataset import INPUT_SIZE
from nova.depth.onnx import IMAGENET_MEAN, IMAGENET_STD

__all__ = ["DepthTrainSettings", "build_depth_net", "completion_loss", "export_depth_onnx", "ssi_loss", "train_depth"]

WIDTHS = (8, 16, 24, 32)


def _torch():
    try:
        import torch
    except ImportError:
        raise RuntimeError("nova depth train needs torch, a training-only extra: pip install "
                           "'nova-autonomy[train]'") from None
    return torch


@dataclass
class DepthTrainSettings:
    epochs: int = 40
    batch: int = 16
    lr: float = 2e-3
    weight_decay: float = 1e-4
    seed: int = 0
    threads: int = 2
    max_minutes: float = 0.0  # 0: no limit; else the cosine schedule follows the time and training ends there
    grad_weight: float = 0.5
    completion_weight: float = 0.0  # > 0: add completion_loss (what the completion's quadratic fit makes of it)

    def validate(self) -> None:
        for name in ("epochs", "batch", "threads"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an int ≥ 1, got {v!r}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"lr must be > 0, got {self.lr!r}")
        if not (math.isfinite(self.max_minutes) and self.max_minutes >= 0):
            raise ValueError(f"max_minutes must be ≥ 0, got {self.max_minutes!r}")


def build_depth_net(widths=WIDTHS):
    """The U-Net (torch.nn.Module): image [B, 3, H, W] normalised → relative disparity [B, 1, H, W]; H and W
    multiples of 8."""
    torch = _torch()
    nn = torch.nn

    def block(cin, cout, stride=1):
        return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
                             nn.Conv2d(cout, cout, 3, 1, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))

    def fuse(cin, cout):
        return nn.Sequential(nn.Conv2d(cin, cout, 3, 1, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))

    class UNet(nn.Module):
        def __init__(self):
            super().__init__()
            w = widths
            self.enc = nn.ModuleList([block(3, w[0])] + [block(w[i - 1], w[i], 2) for i in range(1, len(w))])
            self.dec = nn.ModuleList([fuse(w[i + 1] + w[i], w[i]) for i in range(len(w) - 1)])
            self.up = nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False)
            self.head = nn.Conv2d(w[0], 1, 1)

        def forward(self, x):
            skips = []
            for e in self.enc:
                x = e(x)
                skips.append(x)
            x = skips.pop()
            for i in range(len(self.dec) - 1, -1, -1):
                x = self.dec[i](torch.cat([self.up(x), skips.pop()], 1))
            return nn.functional.softplus(self.head(x))

    return UNet()


def _normalised(torch, d):
    """Per image: (d − median) / mean |d − median| (B, 1, H, W)."""
    flat = d.flatten(1)
    med = flat.median(dim=1, keepdim=True).values
    mad = (flat - med).abs().mean(dim=1, keepdim=True).clamp_min(1e-6)
    return ((flat - med) / mad).view_as(d)


def ssi_loss(pred, target, grad_weight: float = 0.5):
    """Scale- and shift-invariant L1 of the per-image normalised disparities, plus gradient matching at 4 scales;
    returns (loss, its parts)."""
    torch = _torch()
    p, t = _normalised(torch, pred), _normalised(torch, target)
    l1 = (p - t).abs().mean()
    g = 0.0
    r = p - t
    for s in range(4):
        if s:
            r = torch.nn.functional.avg_pool2d(r, 2)
        g = g + (r[..., :, 1:] - r[..., :, :-1]).abs().mean() + (r[..., 1:, :] - r[..., :-1, :]).abs().mean()
    return l1 + grad_weight * g / 4, {"ssi": float(l1.detach()), "grad": float(g.detach()) / 4}


def completion_loss(pred, target, min_disparity: float = 0.05):
    """What the completion makes of the prediction: per image, the least-squares quadratic of the prediction that
    best gives the target disparity (as the completion fits the stereo's, unweighted), then the mean relative error
    |fit − d| / d of that fit, on the pixels with d > min_disparity (nearer than 20 m). Differentiable through the
    3×3 solve."""
    torch = _torch()
    p, d = pred.flatten(1), target.flatten(1)
    m = (d > min_disparity).to(p.dtype)
    # images with too few near pixels (all sky, all far) have no fit worth learning from: left out
    m = m * (m.sum(1, keepdim=True) >= 64).to(p.dtype)
    n = m.sum(1, keepdim=True).clamp_min(1.0)
    mean = (p * m).sum(1, keepdim=True) / n
    std = ((((p - mean) ** 2) * m).sum(1, keepdim=True) / n).clamp_min(1e-6).sqrt()  # no infinite gradient at 0
    u = ((p - mean) / std).clamp(-20.0, 20.0)  # conditioning; the quadratic's span is the same
    A = torch.stack([u * u, u, torch.ones_like(u)], -1)
    Am = A * m[..., None]
    ata = Am.transpose(1, 2) @ Am / n[..., None] + 1e-4 * torch.eye(3, dtype=p.dtype)
    coef = torch.linalg.solve(ata, Am.transpose(1, 2) @ (d * m)[..., None] / n[..., None])
    fit = (A @ coef).squeeze(-1)
    return (((fit - d).abs() / d.clamp_min(min_disparity)) * m).sum() / m.sum().clamp_min(1.0)


def load_depth_split(data_dir: str, split: str):
    """(images uint8 [N, H, W, 3] RGB, disparities float32 [N, H, W]) of one split."""
    import cv2

    folder = os.path.join(data_dir, split)
    if not os.path.isdir(folder):
        raise ValueError(f"{folder!r} is missing: --data must be a folder written by `nova depth dataset`")
    stems = sorted(f[:-4] for f in os.listdir(folder) if f.endswith(".png"))
    if not stems:
        raise ValueError(f"{folder!r} has no images")
    imgs = np.stack([cv2.cvtColor(cv2.imread(os.path.join(folder, s + ".png")), cv2.COLOR_BGR2RGB) for s in stems])
    disp = np.stack([np.load(os.path.join(folder, s + ".npy")).astype(np.float32) for s in stems])
    return imgs, disp


def _tensor(torch, imgs: np.ndarray):
    x = imgs.astype(np.float32) / 255.0
    x = (x - np.asarray(IMAGENET_MEAN, np.float32)) / np.asarray(IMAGENET_STD, np.float32)
    return torch.from_numpy(np.ascontiguousarray(x.transpose(0, 3, 1, 2)))


def export_depth_onnx(net, path: str, meta: Optional[Dict[str, str]] = None) -> str:
    """The net at the fixed 160×120 input to ``path`` (input ``pixel_values``, output ``disparity`` [1, 1, H, W])."""
    torch = _torch()
    import onnx

    from nova.detection.train import count_macs

    w, h = INPUT_SIZE
    net = net.eval()
    tmp = path + ".tmp"
    with torch.no_grad():
        torch.onnx.export(net, (torch.zeros(1, 3, h, w),), tmp, input_names=["pixel_values"],
                          output_names=["disparity"], opset_version=17, dynamo=False, do_constant_folding=True)
    m = onnx.load(tmp)
    props = {"nova_depth": "relative disparity, larger = nearer; input RGB/255 normalised by ImageNet mean/std",
             "author": "NOVA (nova depth train)", "macs": str(count_macs(net, (h, w))),
             "license": "Apache-2.0 (NOVA's own weights, trained from scratch on NOVA-rendered data)"}
    props.update(meta or {})
    onnx.helper.set_model_props(m, props)
    onnx.save(m, path)
    os.remove(tmp)
    return path


def _val_loss(torch, net, imgs, disp, batch: int = 32) -> Optional[float]:
    if imgs is None or not len(imgs):
        return None
    net.eval()
    total = 0.0
    with torch.no_grad():
        for k in range(0, len(imgs), batch):
            loss, _ = ssi_loss(net(_tensor(torch, imgs[k:k + batch])), torch.from_numpy(disp[k:k + batch, None]))
            total += float(loss) * len(imgs[k:k + batch])
    net.train()
    return total / len(imgs)


def train_depth(data_dir: str, out_path: str, settings: DepthTrainSettings = DepthTrainSettings(),
                progress: bool = True, checkpoint: Optional[str] = None, resume: bool = True,
                init: Optional[str] = None) -> Dict[str, object]:
    """Train on data_dir's train split (validation loss on val), export ``out_path``; returns a summary. ``init``:
    a checkpoint whose EMA weights start the run (a fine-tuning; the schedule starts afresh)."""
    torch = _torch()
    settings.validate()
    if not str(out_path).endswith(".onnx"):
        raise ValueError(f"--out must name a .onnx file, got {out_path!r}")
    torch.set_num_threads(settings.threads)
    torch.manual_seed(settings.seed)
    imgs, disp = load_depth_split(data_dir, "train")
    try:
        vimgs, vdisp = load_depth_split(data_dir, "val")
    except ValueError:
        vimgs = vdisp = None
    n = len(imgs)
    net, ema = build_depth_net(), build_depth_net()
    ema.load_state_dict(net.state_dict())
    opt = torch.optim.AdamW(net.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    per_epoch = max(1, n // settings.batch)
    total = settings.epochs * per_epoch
    ckpt = checkpoint or str(out_path) + ".ckpt"
    it, spent, history = 0, 0.0, []
    if init is not None:
        start = torch.load(init, map_location="cpu", weights_only=False)["ema"]
        net.load_state_dict(start)
        ema.load_state_dict(start)
    if resume and os.path.exists(ckpt):
        st = torch.load(ckpt, map_location="cpu", weights_only=False)
        net.load_state_dict(st["net"])
        ema.load_state_dict(st["ema"])
        opt.load_state_dict(st["opt"])
        it, spent, history = int(st["iter"]), float(st["seconds"]), list(st["history"])
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=total, initial=it, desc="train", unit="it", dynamic_ncols=True)
    rng = np.random.default_rng([settings.seed, it])
    t0, run = time.perf_counter(), []
    stopped_early = False
    net.train()

    def save(seconds):
        torch.save({"net": net.state_dict(), "ema": ema.state_dict(), "opt": opt.state_dict(), "iter": it,
                    "seconds": seconds, "history": history, "settings": asdict(settings)}, ckpt)

    while it < total:
        frac = it / total
        if settings.max_minutes:
            frac = max(frac, (spent + time.perf_counter() - t0) / (60.0 * settings.max_minutes))
        if frac >= 1.0:
            stopped_early = True
            break
        idx = rng.integers(0, n, settings.batch)
        x, y = imgs[idx], disp[idx]
        flip = rng.random(settings.batch) < 0.5
        x = np.where(flip[:, None, None, None], x[:, :, ::-1], x)
        y = np.where(flip[:, None, None], y[:, :, ::-1], y)
        lr = settings.lr * min(1.0, (it + 1) / 200) * (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * frac)))
        for g in opt.param_groups:
            g["lr"] = lr
        pred, target = net(_tensor(torch, x)), torch.from_numpy(np.ascontiguousarray(y[:, None]))
        loss, parts = ssi_loss(pred, target, settings.grad_weight)
        if settings.completion_weight > 0:
            loss = loss + settings.completion_weight * completion_loss(pred, target)
        opt.zero_grad(set_to_none=True)
        if not torch.isfinite(loss):
            raise RuntimeError(f"the training loss became {float(loss)} at iteration {it} (parts {parts}): lower --lr")
        loss.backward()
        if not torch.isfinite(torch.nn.utils.clip_grad_norm_(net.parameters(), 10.0)):
            raise RuntimeError(f"the gradient became non-finite at iteration {it} (parts {parts}): lower --lr")
        opt.step()
        d = 0.999 * (1 - math.exp(-(it + 1) / 200.0))
        with torch.no_grad():
            for pe, pn in zip(ema.state_dict().values(), net.state_dict().values()):
                if pe.dtype.is_floating_point:
                    pe.mul_(d).add_(pn.detach(), alpha=1 - d)
                else:
                    pe.copy_(pn)
        it += 1
        run.append(loss.item())
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"loss {np.mean(run[-50:]):.3f}")
        if it % per_epoch == 0:
            history.append({"iter": it, "epoch": it / per_epoch, "loss": float(np.mean(run)),
                            "val_loss": _val_loss(torch, ema, vimgs, vdisp)})
            run = []
            save(spent + time.perf_counter() - t0)
    if bar is not None:
        bar.close()
    seconds = spent + time.perf_counter() - t0
    save(seconds)
    ema.eval()
    params = sum(p.numel() for p in ema.parameters())
    val = _val_loss(torch, ema, vimgs, vdisp)
    summary = {"data": os.path.abspath(data_dir), "init": init, "train_images": n, "iters": it,
               "epochs": round(it / per_epoch, 2),
               "seconds": round(seconds, 1), "params": params, "stopped_early": stopped_early,
               "val_loss": val, "settings": asdict(settings)}
    export_depth_onnx(ema, str(out_path), {"nova_train": json.dumps(summary)})
    return {"model": str(out_path), **summary, "history": history}
