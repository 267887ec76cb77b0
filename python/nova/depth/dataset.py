"""A relative-disparity data set rendered from NOVA's simulator (`nova depth dataset`): RGB images and their true
disparity 1/z, at the depth network's input size.

Scenes and views are the detector's (:class:`nova.detection.dataset.SceneSampler`: the four missions' worlds and
randomised variants, the target, decoys, the camera 2–40 m from the target at the drone's heights and attitudes);
each view gives the 640×480 RGB image, area-averaged to the network's input, and the true depth's disparity
(1/z, 0 for the sky) averaged over the same blocks. Augmentations (brightness ± 20 %, motion blur with probability
0.3, pixel noise) are the detector's. Splits by scene seed, never by frame (8 of 10 scenes train, 1 val, 1 test).

Layout: ``DIR/<split>/<stem>.png`` (RGB) and ``DIR/<split>/<stem>.npy`` (float16 disparity, 1/m), ``DIR/meta.json``.
"""

from __future__ import annotations

import json
import os
from typing import Dict, Tuple

import numpy as np

__all__ = ["INPUT_SIZE", "block_disparity", "write_depth_dataset"]

INPUT_SIZE = (160, 120)
"""The network's input (w, h): the camera's 640×480 over 4, the same 4:3."""


def block_disparity(z: np.ndarray, size: Tuple[int, int] = INPUT_SIZE) -> np.ndarray:
    """The true disparity 1/z (0 where z is not finite or ≤ 0) averaged over the blocks that shrink z to size
    (w, h); z's sides must be multiples of size's."""
    H, W = z.shape
    w, h = size
    if H % h or W % w:
        raise ValueError(f"depth {W}×{H} is not a multiple of {w}×{h}")
    d = np.where(np.isfinite(z) & (z > 0), 1.0 / np.where(z > 0, z, 1.0), 0.0).astype(np.float32)
    return d.reshape(h, H // h, w, W // w).mean(axis=(1, 3))


def write_depth_dataset(out_dir: str, images: int = 3000, seed: int = 0, progress: bool = True) -> Dict[str, int]:
    """Render ``images`` views into out_dir; returns the per-split counts. Scene seeds are seed·1000 + 500 + the
    scene index (apart from the detector data set's seed·1000 + index, below its held-out 9 000 000)."""
    import cv2

    from nova.detection.dataset import EVAL_SEED_BASE, SPLITS, _progress, augment, iter_views, scene_split

    if isinstance(images, bool) or not isinstance(images, int) or images < 2:
        raise ValueError(f"--images must be an int ≥ 2, got {images!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not (0 <= seed < EVAL_SEED_BASE // 1000):
        raise ValueError(f"--seed must be an int in [0, {EVAL_SEED_BASE // 1000}), got {seed!r}")
    for s in SPLITS:
        os.makedirs(os.path.join(out_dir, s), exist_ok=True)
    rng = np.random.default_rng([seed, 2027])
    counts = {s: 0 for s in SPLITS}
    bar = _progress(images, "render", progress)
    distance = lambda k: float(rng.uniform(2.0, 25.0)) if rng.random() < 0.7 else float(rng.uniform(2.0, 40.0))  # noqa: E731
    views = iter_views(lambda j: seed * 1000 + 500 + j, distance, depth=True)
    n, meta = 0, []
    for scene_index, i, v in views:
        split = scene_split(scene_index)
        rgb = cv2.resize(augment(v.rgb, rng), INPUT_SIZE, interpolation=cv2.INTER_AREA)
        stem = f"s{v.scene_seed:07d}_v{i:02d}"
        cv2.imwrite(os.path.join(out_dir, split, stem + ".png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        np.save(os.path.join(out_dir, split, stem + ".npy"), block_disparity(v.depth_m).astype(np.float16))
        meta.append({"stem": f"{split}/{stem}", "scene": v.scene_kind, "distance_m": round(v.distance_m, 3)})
        counts[split] += 1
        n += 1
        bar.update(1)
        if n >= images:
            break
    views.close()
    bar.close()
    with open(os.path.join(out_dir, "meta.json"), "w") as f:
        json.dump({"command": f"nova depth dataset --out {out_dir} --images {images} --seed {seed}",
                   "input_size": list(INPUT_SIZE), "counts": counts, "views": meta}, f)
    return counts
