"""Onboard-view video of a simulated mission: the camera image with the zoom crop and the boxes drawn.

An animated GIF written with Pillow (a matplotlib dependency, so no extra package): every ``every``-th camera frame,
scaled by ``scale``. Rendered runs show the RGB image; fast runs (no RGB) show the stereo depth as grey levels
(near = bright, invalid = black). Drawn: the zoom crop the detector was fed (yellow), every detection (red), the
detection the pipeline chose (green), and a status line (time, what the frame did, the target depth).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, List, Optional

import numpy as np


class OnboardVideo:
    """Collects frames through :meth:`add` (the ``frame_callback`` of :func:`nova.sim.runner.run_mission`) and
    writes them with :meth:`save`."""

    def __init__(self, path: Path, every: int = 3, scale: float = 0.5, max_depth_m: float = 20.0,
                 frame_s: Optional[float] = None) -> None:
        if not str(path).lower().endswith(".gif"):
            raise ValueError(f"the onboard video is an animated GIF: the path must end in .gif, got {path}")
        if every < 1:
            raise ValueError(f"every must be >= 1, got {every}")
        if not 0.05 <= scale <= 1.0:
            raise ValueError(f"scale must be in [0.05, 1], got {scale}")
        if not max_depth_m > 0:
            raise ValueError(f"max_depth_m must be > 0, got {max_depth_m}")
        self.path = Path(path)
        self.every = int(every)
        self.scale = float(scale)
        self.max_depth_m = float(max_depth_m)
        self.frame_s = frame_s
        self._n = 0
        self._images: List[Any] = []
        self._t: List[float] = []

    def __len__(self) -> int:
        return len(self._images)

    def add(self, frame: Any, report: Any) -> None:
        """One processed camera frame and its :class:`nova.pipeline.FrameReport`."""
        self._n += 1
        if (self._n - 1) % self.every:
            return
        from PIL import Image, ImageDraw

        if getattr(frame, "rgb", None) is not None:
            img = Image.fromarray(np.ascontiguousarray(frame.rgb, dtype=np.uint8), "RGB")
        else:
            d = np.asarray(frame.depth_m, dtype=np.float32)
            g = np.where(d > 0, 255.0 * (1.0 - np.clip(d / self.max_depth_m, 0.0, 1.0)) * 0.85 + 38.0, 0.0)
            img = Image.fromarray(g.astype(np.uint8), "L").convert("RGB")
        s = self.scale
        img = img.resize((max(1, int(img.width * s)), max(1, int(img.height * s))))
        draw = ImageDraw.Draw(img)

        def rect(x0, y0, w, h, colour, width):
            draw.rectangle([x0 * s, y0 * s, (x0 + w) * s, (y0 + h) * s], outline=colour, width=width)

        def box(b, colour, width):  # boxes are centre format (cx, cy, w, h)
            cx, cy, w, h = (float(c) for c in b)
            rect(cx - w / 2, cy - h / 2, w, h, colour, width)

        x0, y0, w, h = (float(c) for c in report.crop)  # crops are top-left format (x0, y0, w, h)
        rect(x0, y0, w, h, (255, 210, 0), 1)
        for det in report.detections:
            box(det.box, (230, 40, 40), 1)
        if report.chosen is not None:
            box(report.chosen.box, (40, 230, 60), 2)
        text = f"t {float(report.t):6.2f} s  {report.reason}"
        if report.depth_m is not None:
            text += f"  z {float(report.depth_m):.1f} m"
        draw.rectangle([0, 0, img.width, 12], fill=(0, 0, 0))
        draw.text((2, 0), text, fill=(255, 255, 255))
        self._images.append(img)
        self._t.append(float(report.t))

    def save(self) -> Optional[Path]:
        """Write the GIF (None when no frame was added). The frame duration follows the capture times."""
        if not self._images:
            return None
        if self.frame_s is not None:
            ms = 1000.0 * self.frame_s
        elif len(self._t) > 1:
            ms = 1000.0 * float(np.median(np.diff(self._t)))
        else:
            ms = 100.0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        first, rest = self._images[0], self._images[1:]
        first.save(self.path, save_all=True, append_images=rest, duration=max(20, int(round(ms))), loop=0,
                   optimize=False)
        return self.path
