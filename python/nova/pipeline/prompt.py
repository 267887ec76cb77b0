"""The prompt: which detection is the target before the first acquisition, and again after a long loss.

The seed runs a larger network once on the first full-resolution frame, takes its most confident box, seeds the
zoom with it and unloads the network. NOVA's :class:`Prompter` is that choice as a stage:

* **first box** (``perception.prompt.choose``): the most confident candidate (the seed's rule), the index-th by
  decreasing confidence, or the smallest box that holds a user's pixel. The frames that follow, until
  ``pipeline.seed_frames`` consistent ones acquire the target, continue the prompted one (the candidate nearest
  the last seed position); a frame with none near it restarts the prompt.
* **re-prompt** (``perception.prompt.reprompt_after_s``): once the track has had no accepted measurement for that
  long (and is stale), the prompt's detector runs on the whole frame again, and the candidates *inside the stale
  gate* (``pipeline.gate_stale_m`` around the last accepted position, the gate the association already applies:
  a detection it would reject is never chosen) are scored by their distance to that position and by how well their
  metric size matches the target's tracked size. The distance alone cannot tell a decoy 3 m away from the target
  after a few seconds blind: forced 3 s blackouts (fast, seed 0) left the last accepted position 1.3–8.2 m from the
  truth and the UKF's coasted prediction 1.4–7.5 m (docs/detector.md, "The prompt").

Which *detector* runs the prompt is the pipeline's (``Pipeline.prompt_detector``): the crop detector itself on the
whole frame, or a separate whole-frame model (NOVA's shipped 640×480 twin with ``--detector onnx``).
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from nova.config.perception import PromptConfig
from nova.pipeline.messages import Candidate

__all__ = ["Prompter"]


def _contains(box, x: float, y: float) -> bool:
    return abs(x - box[0]) <= box[2] / 2 and abs(y - box[1]) <= box[3] / 2


class Prompter:
    """The prompt's choices among one frame's candidates (:class:`~nova.pipeline.messages.Candidate`)."""

    def __init__(self, config: PromptConfig) -> None:
        if not isinstance(config, PromptConfig):
            raise TypeError(f"config must be a PromptConfig, got {type(config).__name__}")
        self.config = config

    def first(self, candidates: Sequence[Candidate]) -> Optional[Candidate]:
        """The prompted candidate of a frame before the acquisition (None: this frame has none that fits the rule:
        no candidate, fewer than index + 1, or no box holding the pixel)."""
        if not candidates:
            return None
        c = self.config
        if c.choose == "most_confident":
            return max(candidates, key=lambda k: k.detection.confidence)
        if c.choose == "index":
            ranked = sorted(candidates, key=lambda k: -k.detection.confidence)
            return ranked[c.index] if c.index < len(ranked) else None
        x, y = c.pixel
        holding = [k for k in candidates if _contains(k.detection.box, x, y)]
        return min(holding, key=lambda k: k.detection.box[2] * k.detection.box[3]) if holding else None

    @staticmethod
    def continued(candidates: Sequence[Candidate], p_T_last_seed: np.ndarray,
                  consistency_m: float) -> Optional[Candidate]:
        """The seeding frame's candidate that continues the prompted one: the nearest to the last seed position,
        within consistency_m (m); None when none is."""
        best, best_d = None, consistency_m
        for k in candidates:
            d = float(np.linalg.norm(k.p_T - p_T_last_seed))
            if d < best_d:
                best, best_d = k, d
        return best

    def wants_reprompt(self, stale: bool, age_s: float) -> bool:
        """Whether a frame with the track in this state runs the re-prompt (age_s: since the last accepted
        measurement)."""
        after = self.config.reprompt_after_s
        return stale and after is not None and age_s >= after

    def reprompted(self, candidates: Sequence[Candidate], p_T_ref: np.ndarray, gate_m: float,
                   target_size_m: Optional[np.ndarray], metric_size, sigma_p_m: float) -> Optional[Candidate]:
        """The re-prompt's choice: among the candidates within gate_m of p_T_ref (the last accepted position), the
        lowest (d / sigma_p_m)² + Σ (log(size / target size) / size_sigma)² over width and height
        (``metric_size(candidate) -> (w, h)`` m; without a tracked size, the distance alone)."""
        best, best_cost = None, math.inf
        s = self.config.size_sigma
        for k in candidates:
            d = float(np.linalg.norm(k.p_T - p_T_ref))
            if d >= gate_m:
                continue
            cost = (d / sigma_p_m) ** 2
            if target_size_m is not None:
                w, h = metric_size(k)
                cost += (math.log(max(w, 1e-6) / float(target_size_m[0])) / s) ** 2 \
                    + (math.log(max(h, 1e-6) / float(target_size_m[1])) / s) ** 2
            if cost < best_cost:
                best, best_cost = k, cost
        return best
