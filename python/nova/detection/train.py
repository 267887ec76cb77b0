"""Training NOVA's detector (`nova detector train`): a small YOLO-style anchor-free net defined here, in torch.

torch is a training-only dependency (the `train` extra); inference runs the exported ONNX in onnxruntime
(:class:`nova.detection.OnnxDetector`). The net: a strided conv backbone with residual blocks, an FPN + PAN neck,
decoupled heads on strides 8, 16, 32; per anchor point (cell centre) it predicts the distances to the box's four
sides (softplus × stride) and per-class logits. Training: task-aligned assignment (score^0.5 · IoU^6, top-10 per
object, candidates inside the box or within one stride of its centre), BCE on IoU-scaled class targets, GIoU box
loss, AdamW with warm-up and cosine decay, an EMA of the weights, horizontal flips. Export: the EMA weights at a
fixed input size as `[1, 4 + classes, anchors]` (cx, cy, w, h in input px, sigmoid scores), the ultralytics layout.
"""

from __future__ import annotations

import glob
import itertools
import json
import math
import os
import random
import time
from dataclasses import asdict, dataclass
from typing import Dict, List, Optional, Tuple

import numpy as np

from nova.detection.dataset import CLASSES, INPUT_SIZE

__all__ = ["TrainSettings", "train", "build_model", "export_onnx", "load_split"]

STRIDES = (8, 16, 32)
OPERATING_THRESHOLD = 0.35


def _torch():
    try:
        import torch
    except ImportError:
        raise RuntimeError("nova detector train needs torch, a training-only extra: pip install "
                           "'nova-autonomy[train]' (inference needs only onnxruntime)") from None
    return torch


@dataclass
class TrainSettings:
    epochs: int = 30
    batch: int = 16
    lr: float = 2e-3
    weight_decay: float = 5e-4
    seed: int = 0
    threads: int = 2
    width: int = 16
    max_iters: int = 0  # 0: all epochs
    max_images: int = 0  # 0: all training images
    max_minutes: float = 0.0  # 0: no limit; else the schedule also runs on time and ends (exports) at this budget
    warmup_iters: int = 150
    ema_decay: float = 0.999

    def validate(self) -> None:
        for name in ("epochs", "batch", "threads", "width"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an int ≥ 1, got {v!r}")
        for name in ("max_iters", "max_images", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"{name} must be an int ≥ 0, got {v!r}")
        if not (math.isfinite(self.max_minutes) and self.max_minutes >= 0):
            raise ValueError(f"max_minutes must be ≥ 0, got {self.max_minutes!r}")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ValueError(f"lr must be > 0, got {self.lr!r}")


# ------------------------------------------------------------------ the net
def build_model(num_classes: int = len(CLASSES), width: int = 24):
    """NOVA's detector (torch.nn.Module): image (B, 3, H, W) in [0, 1] → per level (B, 4 + C, h, w) raw."""
    torch = _torch()
    nn = torch.nn

    class Conv(nn.Sequential):
        def __init__(self, c1: int, c2: int, k: int = 3, s: int = 1) -> None:
            super().__init__(nn.Conv2d(c1, c2, k, s, k // 2, bias=False), nn.BatchNorm2d(c2), nn.SiLU(inplace=True))

    class Res(nn.Module):
        def __init__(self, c: int) -> None:
            super().__init__()
            self.a, self.b = Conv(c, c // 2, 1), Conv(c // 2, c, 3)

        def forward(self, x):
            return x + self.b(self.a(x))

    class CSP(nn.Module):
        """Split, n residual blocks on one half, concatenate, fuse (a C2f-like block)."""

        def __init__(self, c1: int, c2: int, n: int = 1) -> None:
            super().__init__()
            h = c2 // 2
            self.cv1 = Conv(c1, 2 * h, 1)
            self.m = nn.ModuleList(Res(h) for _ in range(n))
            self.cv2 = Conv((2 + n) * h, c2, 1)

        def forward(self, x):
            y = list(self.cv1(x).chunk(2, 1))
            for m in self.m:
                y.append(m(y[-1]))
            return self.cv2(torch.cat(y, 1))

    class Head(nn.Module):
        def __init__(self, c: int, nc: int) -> None:
            super().__init__()
            self.box = nn.Sequential(Conv(c, c, 3), nn.Conv2d(c, 4, 1))
            self.cls = nn.Sequential(Conv(c, c, 3), nn.Conv2d(c, nc, 1))
            nn.init.constant_(self.cls[-1].bias, -4.6)  # prior 1 %
            nn.init.constant_(self.box[-1].bias, 1.0)

        def forward(self, x):
            return torch.cat([self.box(x), self.cls(x)], 1)

    class Net(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            w = width
            c1, c2, c3, c4, c5 = w // 2, w, 2 * w, 4 * w, 6 * w
            self.stem = nn.Sequential(Conv(3, c1, 3, 2), Conv(c1, c2, 3, 2), CSP(c2, c2, 1))  # /4
            self.s3 = nn.Sequential(Conv(c2, c3, 3, 2), CSP(c3, c3, 2))  # /8
            self.s4 = nn.Sequential(Conv(c3, c4, 3, 2), CSP(c4, c4, 2))  # /16
            self.s5 = nn.Sequential(Conv(c4, c5, 3, 2), CSP(c5, c5, 1))  # /32
            self.up = nn.Upsample(scale_factor=2, mode="nearest")
            self.td4 = CSP(c5 + c4, c4, 1)
            self.td3 = CSP(c4 + c3, c3, 1)
            self.dn3 = Conv(c3, c3, 3, 2)
            self.bu4 = CSP(c3 + c4, c4, 1)
            self.dn4 = Conv(c4, c4, 3, 2)
            self.bu5 = CSP(c4 + c5, c5, 1)
            self.heads = nn.ModuleList([Head(c3, num_classes), Head(c4, num_classes), Head(c5, num_classes)])
            self.num_classes = num_classes

        def forward(self, x):
            p3 = self.s3(self.stem(x))
            p4 = self.s4(p3)
            p5 = self.s5(p4)
            t4 = self.td4(torch.cat([self.up(p5), p4], 1))
            n3 = self.td3(torch.cat([self.up(t4), p3], 1))
            n4 = self.bu4(torch.cat([self.dn3(n3), t4], 1))
            n5 = self.bu5(torch.cat([self.dn4(n4), p5], 1))
            return [h(f) for h, f in zip(self.heads, (n3, n4, n5))]

    return Net()


def _anchors(torch, sizes: List[Tuple[int, int]]):
    """Anchor points (A, 2) px and their strides (A,), level by level, row-major (as the export flattens)."""
    pts, strides = [], []
    for (h, w), s in zip(sizes, STRIDES):
        ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32),
                                indexing="ij")
        pts.append(torch.stack([(xs.reshape(-1) + 0.5) * s, (ys.reshape(-1) + 0.5) * s], 1))
        strides.append(torch.full((h * w,), float(s)))
    return torch.cat(pts), torch.cat(strides)


def _flatten(torch, outs):
    """Per-level (B, 4 + C, h, w) → (B, A, 4 + C)."""
    return torch.cat([o.flatten(2) for o in outs], 2).transpose(1, 2)


def _decode_xyxy(torch, raw_box, pts, strides):
    d = torch.nn.functional.softplus(raw_box) * strides[:, None]
    return torch.cat([pts - d[..., :2], pts + d[..., 2:]], -1)


def _iou_xyxy(torch, a, b, giou: bool = False):
    """Element-wise IoU (or GIoU) of boxes (…, 4) xyxy."""
    ix = (torch.minimum(a[..., 2], b[..., 2]) - torch.maximum(a[..., 0], b[..., 0])).clamp(min=0)
    iy = (torch.minimum(a[..., 3], b[..., 3]) - torch.maximum(a[..., 1], b[..., 1])).clamp(min=0)
    inter = ix * iy
    area_a = (a[..., 2] - a[..., 0]).clamp(min=0) * (a[..., 3] - a[..., 1]).clamp(min=0)
    area_b = (b[..., 2] - b[..., 0]).clamp(min=0) * (b[..., 3] - b[..., 1]).clamp(min=0)
    union = area_a + area_b - inter + 1e-7
    iou = inter / union
    if not giou:
        return iou
    cw = torch.maximum(a[..., 2], b[..., 2]) - torch.minimum(a[..., 0], b[..., 0])
    ch = torch.maximum(a[..., 3], b[..., 3]) - torch.minimum(a[..., 1], b[..., 1])
    c_area = cw * ch + 1e-7
    return iou - (c_area - union) / c_area


def detection_loss(torch, outs, gt_boxes, gt_cls, gt_mask, topk: int = 10):
    """(loss, parts) for raw outputs, padded ground truth gt_boxes (B, M, 4) xyxy px, gt_cls (B, M) long,
    gt_mask (B, M) bool."""
    F = torch.nn.functional
    sizes = [o.shape[2:] for o in outs]
    pts, strides = _anchors(torch, [(int(h), int(w)) for h, w in sizes])
    pred = _flatten(torch, outs)  # (B, A, 4 + C)
    B, A, _ = pred.shape
    C = pred.shape[2] - 4
    boxes = _decode_xyxy(torch, pred[..., :4], pts, strides)  # (B, A, 4)
    logits = pred[..., 4:]
    M = gt_boxes.shape[1]
    cls_t = torch.zeros_like(logits)
    if M == 0:
        return F.binary_cross_entropy_with_logits(logits, cls_t, reduction="sum") / max(B, 1), {"cls": 0.0, "box": 0.0, "pos": 0}
    with torch.no_grad():
        scores = logits.sigmoid()
        gcx = 0.5 * (gt_boxes[..., 0] + gt_boxes[..., 2])
        gcy = 0.5 * (gt_boxes[..., 1] + gt_boxes[..., 3])
        gw = (gt_boxes[..., 2] - gt_boxes[..., 0])
        gh = (gt_boxes[..., 3] - gt_boxes[..., 1])
        dx = (pts[None, None, :, 0] - gcx[..., None]).abs()
        dy = (pts[None, None, :, 1] - gcy[..., None]).abs()
        s = strides[None, None, :]
        cand = (dx < torch.maximum(0.5 * gw[..., None], s)) & (dy < torch.maximum(0.5 * gh[..., None], s))
        # Objects far smaller than a level's stride are not that level's job (and vice versa, loosely).
        size = torch.maximum(gw, gh)[..., None]
        cand &= (size < 16 * s) & (size > 0.5 * s) | (s == STRIDES[0]) & (size <= 0.5 * s)
        cand &= gt_mask[..., None]
        iou = _iou_xyxy(torch, boxes[:, None, :, :], gt_boxes[:, :, None, :]).clamp(min=0)  # (B, M, A)
        sc = torch.gather(scores.transpose(1, 2), 1, gt_cls[..., None].expand(B, M, A).clamp(0, C - 1))
        metric = sc.pow(0.5) * iou.pow(6.0) * cand
        # Top-k per object (ties broken towards the centre by a tiny distance term).
        tie = 1e-9 * (1.0 / (1.0 + dx + dy))
        k = min(topk, A)
        top = torch.topk(metric + tie * cand, k, dim=2).indices
        pos = torch.zeros_like(cand)
        pos.scatter_(2, top, True)
        pos &= cand
        # An anchor claimed by several objects goes to the one it overlaps most.
        multi = pos.sum(1, keepdim=True) > 1
        best = torch.nn.functional.one_hot(iou.argmax(1), M).transpose(1, 2).bool()
        pos = torch.where(multi, pos & best, pos)
        anchor_pos = pos.any(1)  # (B, A)
        gt_of = pos.float().argmax(1)  # (B, A)
        m_pos = metric * pos
        norm = (m_pos / (m_pos.amax(2, keepdim=True) + 1e-9)) * (iou * pos).amax(2, keepdim=True)
        t_score = norm.amax(1)  # (B, A)
        tgt_cls = torch.gather(gt_cls, 1, gt_of)
        cls_t = F.one_hot(tgt_cls, C).float() * (t_score * anchor_pos)[..., None]
        tgt_box = torch.gather(gt_boxes, 1, gt_of[..., None].expand(B, A, 4))
    denom = max(float(cls_t.sum()), 1.0)
    l_cls = F.binary_cross_entropy_with_logits(logits, cls_t, reduction="sum") / denom
    if anchor_pos.any():
        w = t_score[anchor_pos]
        giou = _iou_xyxy(torch, boxes[anchor_pos], tgt_box[anchor_pos], giou=True)
        l_box = ((1.0 - giou) * w).sum() / denom
    else:
        l_box = boxes.sum() * 0.0
    return l_cls + 2.0 * l_box, {"cls": float(l_cls.detach()), "box": float(l_box.detach()),
                                 "pos": int(anchor_pos.sum())}


class ExportWrapper:
    """Factory of the export module: raw levels → [1, 4 + C, A] (cx, cy, w, h px; sigmoid scores)."""

    @staticmethod
    def make(net, input_hw: Tuple[int, int]):
        torch = _torch()
        H, W = input_hw
        sizes = [(math.ceil(H / s), math.ceil(W / s)) for s in STRIDES]
        pts, strides = _anchors(torch, sizes)

        class Wrapped(torch.nn.Module):
            def __init__(self) -> None:
                super().__init__()
                self.net = net
                self.register_buffer("pts", pts.t().unsqueeze(0).contiguous())  # (1, 2, A)
                self.register_buffer("strides", strides.view(1, 1, -1))

            def forward(self, x):
                y = torch.cat([o.flatten(2) for o in self.net(x)], 2)  # (1, 4 + C, A)
                d = torch.nn.functional.softplus(y[:, :4]) * self.strides
                x1y1 = self.pts - d[:, :2]
                x2y2 = self.pts + d[:, 2:]
                box = torch.cat([0.5 * (x1y1 + x2y2), x2y2 - x1y1], 1)
                return torch.cat([box, y[:, 4:].sigmoid()], 1)

        return Wrapped().eval()


def count_macs(net, input_hw: Tuple[int, int]) -> int:
    """Multiply-accumulates of the net's convolutions for one (1, 3, H, W) input."""
    torch = _torch()
    total = [0]

    def hook(m, inp, out):
        total[0] += out.numel() * (m.in_channels // m.groups) * m.kernel_size[0] * m.kernel_size[1]

    hs = [m.register_forward_hook(hook) for m in net.modules() if isinstance(m, torch.nn.Conv2d)]
    try:
        with torch.no_grad():
            net.eval()(torch.zeros(1, 3, *input_hw))
    finally:
        for h in hs:
            h.remove()
    return int(total[0])


def export_onnx(net, path: str, input_size: Tuple[int, int] = INPUT_SIZE, meta: Optional[Dict[str, str]] = None):
    """Export the net at a fixed input (w, h) to `path` with names / size / threshold metadata."""
    torch = _torch()
    import onnx

    W, H = input_size
    net = net.eval()
    model = ExportWrapper.make(net, (H, W))
    dummy = torch.zeros(1, 3, H, W)
    tmp = path + ".tmp"
    with torch.no_grad():
        torch.onnx.export(model, (dummy,), tmp, input_names=["images"], output_names=["output0"], opset_version=17,
                          dynamo=False, do_constant_folding=True)
    m = onnx.load(tmp)
    props = {"names": repr({i: n for i, n in enumerate(CLASSES)}), "imgsz": repr([H, W]),
             "stride": "32", "task": "detect", "author": "NOVA (nova detector train)",
             "license": "Apache-2.0 (NOVA's own weights, trained from scratch on NOVA-rendered data)",
             "conf_threshold": str(OPERATING_THRESHOLD)}
    props["macs"] = str(count_macs(net, (H, W)))
    props.update(meta or {})
    onnx.helper.set_model_props(m, props)
    onnx.save(m, path)
    os.remove(tmp)
    return path


# ------------------------------------------------------------------ data
def load_split(data_dir: str, split: str, max_images: int = 0, seed: int = 0):
    """(images (N, H, W, 3) uint8 at 320×256, labels: list of (K, 5) [cls, x1, y1, x2, y2] px)."""
    import cv2

    from nova.detection.yolo_onnx import _resize

    root = os.path.join(data_dir, "images", split)
    files = sorted(glob.glob(os.path.join(root, "*.jpg")) + glob.glob(os.path.join(root, "*.png")))
    if not files:
        raise ValueError(f"no images in {root!r}: expected a data set written by `nova detector dataset`")
    if max_images and len(files) > max_images:
        files = sorted(random.Random(seed).sample(files, max_images))
    W, H = INPUT_SIZE
    imgs = np.empty((len(files), H, W, 3), np.uint8)
    labels = []
    for i, f in enumerate(files):
        im = cv2.imread(f, cv2.IMREAD_COLOR)
        if im is None:
            raise ValueError(f"cannot read image {f!r}")
        imgs[i] = _resize(cv2.cvtColor(im, cv2.COLOR_BGR2RGB), W, H)
        lf = os.path.join(data_dir, "labels", split, os.path.splitext(os.path.basename(f))[0] + ".txt")
        rows = np.loadtxt(lf, ndmin=2) if os.path.exists(lf) and os.path.getsize(lf) else np.zeros((0, 5))
        if rows.shape[1] != 5:
            raise ValueError(f"{lf!r}: expected YOLO rows 'class cx cy w h', got {rows.shape[1]} columns")
        cx, cy, w, h = rows[:, 1] * W, rows[:, 2] * H, rows[:, 3] * W, rows[:, 4] * H
        lab = np.stack([rows[:, 0], cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], 1).astype(np.float32)
        labels.append(lab)
    return imgs, labels


def _batch(torch, imgs, labels, idx, rng: np.random.Generator, flip: bool = True):
    x = imgs[idx].astype(np.float32) / 255.0
    labs = [labels[i].copy() for i in idx]
    W = imgs.shape[2]
    if flip:
        for j in range(len(idx)):
            if rng.random() < 0.5:
                x[j] = x[j, :, ::-1]
                l = labs[j]
                l[:, [1, 3]] = W - l[:, [3, 1]]
    M = max([len(l) for l in labs] + [1])
    gb = np.zeros((len(idx), M, 4), np.float32)
    gc = np.zeros((len(idx), M), np.int64)
    gm = np.zeros((len(idx), M), bool)
    for j, l in enumerate(labs):
        gb[j, :len(l)] = l[:, 1:]
        gc[j, :len(l)] = l[:, 0]
        gm[j, :len(l)] = True
    xt = torch.from_numpy(np.ascontiguousarray(x.transpose(0, 3, 1, 2)))
    return xt, torch.from_numpy(gb), torch.from_numpy(gc), torch.from_numpy(gm)


# ------------------------------------------------------------------ training
def train(data_dir: str, out_path: str, settings: TrainSettings = TrainSettings(), checkpoint: Optional[str] = None,
          resume: bool = True, progress: bool = True) -> Dict[str, object]:
    """Train on data_dir's train split, export `out_path` (320×256) and its 640×480 twin; returns a summary."""
    torch = _torch()
    settings.validate()
    if not str(out_path).endswith(".onnx"):
        raise ValueError(f"--out must name a .onnx file, got {out_path!r}")
    if not os.path.isdir(data_dir):
        raise ValueError(f"--data {data_dir!r} is not a folder (expected one written by `nova detector dataset`)")
    torch.set_num_threads(settings.threads)
    torch.manual_seed(settings.seed)
    random.seed(settings.seed)
    rng = np.random.default_rng(settings.seed)
    imgs, labels = load_split(data_dir, "train", settings.max_images, settings.seed)
    n = imgs.shape[0]
    net = build_model(len(CLASSES), settings.width)
    ema = build_model(len(CLASSES), settings.width)
    ema.load_state_dict(net.state_dict())
    for p in ema.parameters():
        p.requires_grad_(False)
    decay, no_decay = [], []
    for name, p in net.named_parameters():
        (no_decay if p.ndim <= 1 else decay).append(p)
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": settings.weight_decay},
                             {"params": no_decay, "weight_decay": 0.0}], lr=settings.lr, betas=(0.9, 0.999))
    iters_per_epoch = max(1, n // settings.batch)
    total = settings.epochs * iters_per_epoch
    if settings.max_iters:
        total = min(total, settings.max_iters)
    ckpt = checkpoint or (str(out_path) + ".ckpt")
    it, t_spent, history = 0, 0.0, []
    if resume and os.path.exists(ckpt):
        st = torch.load(ckpt, map_location="cpu", weights_only=False)
        if st.get("settings", {}).get("width") != settings.width:
            raise ValueError(f"checkpoint {ckpt!r} is for width {st.get('settings', {}).get('width')}, not "
                             f"{settings.width}; pass --no-resume or another --checkpoint")
        net.load_state_dict(st["net"])
        ema.load_state_dict(st["ema"])
        opt.load_state_dict(st["opt"])
        it, t_spent, history = int(st["iter"]), float(st["seconds"]), list(st.get("history", []))
        rng = np.random.default_rng(st["rng_seed"])
        torch.set_rng_state(st["torch_rng"])
    bar = None
    if progress:
        try:
            from tqdm import tqdm

            bar = tqdm(total=total, initial=it, desc="train", unit="it", dynamic_ncols=True)
        except ImportError:  # pragma: no cover
            bar = None
    net.train()
    t0 = time.perf_counter()
    run_loss, run_n = 0.0, 0
    epoch_perm, perm_epoch = None, -1
    stopped_early = False
    while it < total:
        # Schedule progress: iterations done, or training time spent when a time budget is set, whichever is
        # further (so the cosine decay completes inside the budget on a busy machine).
        frac = it / max(total, 1)
        if settings.max_minutes:
            frac = max(frac, (t_spent + time.perf_counter() - t0) / (60.0 * settings.max_minutes))
        if frac >= 1.0:
            stopped_early = it < total
            break
        epoch = it // iters_per_epoch
        if perm_epoch != epoch:
            epoch_perm = np.random.default_rng([settings.seed, epoch]).permutation(n)
            perm_epoch = epoch
        k = it % iters_per_epoch
        idx = epoch_perm[k * settings.batch:(k + 1) * settings.batch]
        lr = settings.lr * (min(1.0, (it + 1) / settings.warmup_iters) *
                            (0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * frac))))
        for g in opt.param_groups:
            g["lr"] = lr
        x, gb, gc, gm = _batch(torch, imgs, labels, idx, rng)
        loss, parts = detection_loss(torch, net(x), gb, gc, gm)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), 10.0)
        opt.step()
        d = settings.ema_decay * (1 - math.exp(-(it + 1) / 500.0))
        with torch.no_grad():
            for pe, pn in zip(ema.state_dict().values(), net.state_dict().values()):
                if pe.dtype.is_floating_point:
                    pe.mul_(d).add_(pn.detach(), alpha=1 - d)
                else:
                    pe.copy_(pn)
        it += 1
        run_loss += float(loss)
        run_n += 1
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"ep {epoch + 1}/{settings.epochs} loss {run_loss / run_n:.3f} "
                                f"cls {parts.get('cls', 0):.3f} box {parts.get('box', 0):.3f}")
        if it % iters_per_epoch == 0 or it == total:
            history.append({"iter": it, "epoch": it / iters_per_epoch, "loss": run_loss / max(run_n, 1)})
            run_loss, run_n = 0.0, 0
            _save_ckpt(torch, ckpt, net, ema, opt, it, t_spent + time.perf_counter() - t0, history, settings, rng)
    if bar is not None:
        bar.close()
    seconds = t_spent + time.perf_counter() - t0
    _save_ckpt(torch, ckpt, net, ema, opt, it, seconds, history, settings, rng)
    ema.eval()
    params = sum(p.numel() for p in ema.parameters())
    meta = {"nova_train": json.dumps({"data": os.path.abspath(data_dir), "images": n, "iters": it,
                                      "epochs": round(it / iters_per_epoch, 2), "seconds": round(seconds, 1),
                                      "params": params, "stopped_early": stopped_early,
                                      "planned_iters": total, "settings": asdict(settings)})}
    export_onnx(ema, str(out_path), INPUT_SIZE, meta)
    calib = calibrate_threshold(str(out_path), data_dir)
    if calib is not None:
        meta["conf_threshold"] = str(calib["threshold"])
        meta["conf_thresholds"] = json.dumps(calib["per_class"])
        meta["nova_calibration"] = json.dumps(calib)
        export_onnx(ema, str(out_path), INPUT_SIZE, meta)
    twin = full_frame_twin(str(out_path))
    export_onnx(ema, twin, (640, 480), meta)
    return {"model": str(out_path), "model_640x480": twin, "checkpoint": ckpt, "iters": it,
            "epochs": round(it / iters_per_epoch, 2), "train_images": n, "params": params,
            "seconds": round(seconds, 1), "stopped_early": stopped_early, "planned_iters": total,
            "calibration": calib,
            "final_loss": history[-1]["loss"] if history else None, "history": history}


def calibrate_threshold(model_path: str, data_dir: str, fp_per_100: float = 0.5,
                        grid=tuple(np.round(np.arange(0.2, 0.91, 0.05), 2))) -> Optional[Dict[str, object]]:
    """The operating threshold, chosen on the data set's validation split (never the test scenes): the lowest
    grid value with at most `fp_per_100` false positives per 100 images (IoU 0.5, same class); None without a
    val split."""
    from nova.detection.evaluate import match
    from nova.detection.yolo_onnx import OnnxDetector

    try:
        imgs, labels = load_split(data_dir, "val")
    except ValueError:
        return None
    det = OnnxDetector(model_path, conf_threshold=min(grid), threads=2)
    per_image = []
    for img, lab in zip(imgs, labels):
        d = det.detect_image(img)
        gt = np.stack([0.5 * (lab[:, 1] + lab[:, 3]), 0.5 * (lab[:, 2] + lab[:, 4]), lab[:, 3] - lab[:, 1],
                       lab[:, 4] - lab[:, 2]], 1) if len(lab) else np.zeros((0, 4))
        per_image.append((d, gt, lab[:, 0].astype(int) if len(lab) else np.zeros(0, int)))
    table = []
    for thr in grid:
        row: Dict[str, object] = {"threshold": float(thr)}
        fp_all = tp_all = n_all = 0
        for c in range(len(CLASSES)):
            fp = tp = n_gt = 0
            for d, gt, gc in per_image:
                dd = [x for x in d if x.confidence >= thr and x.label == CLASSES[c]]
                t, _, _ = match(np.array([x.box for x in dd]).reshape(-1, 4), np.array([x.confidence for x in dd]),
                                gt[gc == c], np.zeros(int((gc == c).sum()), bool), 0.5)
                tp += int(t.sum())
                fp += int((~t).sum())
                n_gt += int((gc == c).sum())
            row[CLASSES[c]] = {"fp_per_100": round(100.0 * fp / len(per_image), 2),
                               "recall": round(tp / max(n_gt, 1), 3)}
            fp_all, tp_all, n_all = fp_all + fp, tp_all + tp, n_all + n_gt
        row["fp_per_100"] = round(100.0 * fp_all / len(per_image), 2)
        row["recall"] = round(tp_all / max(n_all, 1), 3)
        table.append(row)
    ok = [r for r in table if r["fp_per_100"] <= fp_per_100]
    chosen = ok[0] if ok else table[-1]
    # Per class: the thresholds with the highest mean recall over the classes whose false positives together stay
    # within the same budget (ties: the lower false-positive sum, then the lower thresholds); a class whose boxes
    # score lower (a thin, distant person) then need not wait for the other's threshold, nor the other for it.
    best = None
    for combo in itertools.product(range(len(table)), repeat=len(CLASSES)):
        fp = sum(table[k][c]["fp_per_100"] for k, c in zip(combo, CLASSES))
        if fp > fp_per_100 + 1e-9:
            continue
        key = (-sum(table[k][c]["recall"] for k, c in zip(combo, CLASSES)), fp, combo)
        best = key if best is None or key < best else best
    combo = best[2] if best is not None else (len(table) - 1,) * len(CLASSES)
    per_class = {c: table[k]["threshold"] for k, c in zip(combo, CLASSES)}
    return {"threshold": chosen["threshold"], "per_class": per_class, "val_images": len(per_image),
            "rule": f"lowest threshold with ≤ {fp_per_100} FP per 100 val images; per class: the highest mean "
                    f"recall with ≤ {fp_per_100} FP per 100 in all", "table": table}


def calibrate_model(model_path: str, data_dir: str, fp_per_100: float = 0.5) -> Dict[str, object]:
    """`nova detector calibrate`: choose the operating thresholds on data_dir's validation split
    (:func:`calibrate_threshold`) and write them into the model's metadata (``conf_threshold``, ``conf_thresholds``,
    ``nova_calibration``), and into its 640×480 twin's when it has one. Needs the `onnx` package, not torch."""
    import onnx

    if isinstance(fp_per_100, bool) or not isinstance(fp_per_100, (int, float)) or not fp_per_100 > 0:
        raise ValueError(f"--fp-per-100 must be a number > 0, got {fp_per_100!r}")
    calib = calibrate_threshold(model_path, data_dir, fp_per_100)
    if calib is None:
        raise ValueError(f"{data_dir!r} has no validation split (images/val, labels/val) to calibrate on")
    meta = {"conf_threshold": str(calib["threshold"]), "conf_thresholds": json.dumps(calib["per_class"]),
            "nova_calibration": json.dumps(calib)}
    written = []
    for path in (model_path, full_frame_twin(model_path)):
        if not os.path.isfile(path):
            continue
        m = onnx.load(path)
        props = {p.key: p.value for p in m.metadata_props}
        props.update(meta)
        del m.metadata_props[:]
        for k, v in props.items():
            m.metadata_props.add(key=k, value=v)
        tmp = path + ".tmp"
        onnx.save(m, tmp)
        os.replace(tmp, path)
        written.append(path)
    return {"models": written, **calib}


def full_frame_twin(path: str) -> str:
    """The 640×480 twin of a 320×256 model file: MODEL.onnx → MODEL_640x480.onnx."""
    root, ext = os.path.splitext(path)
    return f"{root}_640x480{ext}"


def _save_ckpt(torch, path, net, ema, opt, it, seconds, history, settings, rng) -> None:
    tmp = path + ".tmp"
    torch.save({"net": net.state_dict(), "ema": ema.state_dict(), "opt": opt.state_dict(), "iter": it,
                "seconds": seconds, "history": history, "settings": asdict(settings),
                "rng_seed": int(rng.integers(0, 2**63 - 1)), "torch_rng": torch.get_rng_state()}, tmp)
    os.replace(tmp, path)
