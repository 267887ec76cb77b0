"""Data association: which detection is the target.

Each detection with a depth becomes a :class:`Candidate` (sliver and size checks, a box cut by the crop's border
completed from the target's metric size, back-projected into T); seeding takes the most confident one until
``seed_frames`` consistent ones acquire the target; tracking takes the nearest to the prediction inside a 3-D gate
that grows with the time since the last accepted measurement, so a decoy (same label, same look) elsewhere in the
image never takes over the identity.

**Split and duplicate boxes** (issue 15): a detector's non-maximum suppression sometimes leaves two boxes on one
object — a second, offset one (a duplicate) or two parts (the rider and the vehicle, cut across the height) — and
the part nearest the prediction used to be taken, its centre a quarter of the height off. While tracking with a
learnt metric size, boxes that belong together (one covers ``merge_overlap`` of the other, or stacked parts that
touch, at depths within ``merge_depth_m``) form a group; the group is replaced by the one of its boxes or their
union whose metric size matches the target's best (the most confident among the near-equal ones).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

import numpy as np

from nova.config import PipelineConfig
from nova.config.perception import PromptConfig
from nova.pipeline.camera import CameraGeometry
from nova.pipeline.messages import Box, Candidate, Crop, Cut, TrackStatus
from nova.pipeline.prompt import Prompter

__all__ = ["Association", "AssociationResult", "MergedDetection", "OtherObjects", "complete_box",
           "occlusion_aware_ranges", "resolve_parts"]


@dataclass(frozen=True)
class MergedDetection:
    """The union of the boxes of one object (:func:`resolve_parts`)."""

    box: Box
    """(cx, cy, w, h), full-image pixels."""
    confidence: float
    """The most confident part's."""
    label: str
    parts: int


def _intersection(a: Box, b: Box) -> float:
    """The two boxes' intersection area (px²)."""
    iw = min(a[0] + a[2] / 2, b[0] + b[2] / 2) - max(a[0] - a[2] / 2, b[0] - b[2] / 2)
    ih = min(a[1] + a[3] / 2, b[1] + b[3] / 2) - max(a[1] - a[3] / 2, b[1] - b[3] / 2)
    return iw * ih if iw > 0 and ih > 0 else 0.0


def _overlap_fraction(a: Box, b: Box) -> float:
    """Intersection area / the smaller box's area."""
    return _intersection(a, b) / max(min(a[2] * a[3], b[2] * b[3]), 1e-12)


def _stacked(a: Box, b: Box, column_overlap: float) -> bool:
    """Parts one above the other: their columns overlap by column_overlap of the narrower, their rows touch (a gap
    of at most 5 % of the taller's height)."""
    iw = min(a[0] + a[2] / 2, b[0] + b[2] / 2) - max(a[0] - a[2] / 2, b[0] - b[2] / 2)
    gap = max(a[1] - a[3] / 2, b[1] - b[3] / 2) - min(a[1] + a[3] / 2, b[1] + b[3] / 2)
    return iw >= column_overlap * min(a[2], b[2]) and gap <= 0.05 * max(a[3], b[3])


def _union(boxes: Sequence[Box]) -> Box:
    x0 = min(b[0] - b[2] / 2 for b in boxes)
    x1 = max(b[0] + b[2] / 2 for b in boxes)
    y0 = min(b[1] - b[3] / 2 for b in boxes)
    y1 = max(b[1] + b[3] / 2 for b in boxes)
    return (0.5 * (x0 + x1), 0.5 * (y0 + y1), x1 - x0, y1 - y0)


def resolve_parts(ranged: Sequence[Tuple[object, Optional[float]]], target_size_m: np.ndarray, fx: float, fy: float,
                  overlap: float, depth_tol_m: float, size_tolerance: float) -> List[Tuple[object, Optional[float]]]:
    """(detection, depth) of one frame with each group of boxes of one object replaced by its best match to the
    target's metric size (w, h) (m): a member or the group's union (a :class:`MergedDetection`, at the depth of
    the group's largest box). Detections without a depth and single boxes pass unchanged, in their order."""
    W, H = (float(c) for c in target_size_m)
    if not (W > 0 and H > 0):
        raise ValueError(f"target_size_m must be positive (w, h) in m, got {tuple(target_size_m)}")
    idx = [i for i, (_, z) in enumerate(ranged) if z is not None and z > 0]
    parent = {i: i for i in idx}

    def root(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for m, i in enumerate(idx):
        for j in idx[m + 1:]:
            (di, zi), (dj, zj) = ranged[i], ranged[j]
            if abs(zi - zj) < depth_tol_m and (_overlap_fraction(di.box, dj.box) >= overlap
                                               or _stacked(di.box, dj.box, overlap)):
                parent[root(j)] = root(i)
    groups = {}
    for i in idx:
        groups.setdefault(root(i), []).append(i)

    def mismatch(box: Box, z: float) -> float:
        return abs(math.log(box[2] * z / fx / W)) + abs(math.log(box[3] * z / fy / H))

    keep = {}
    for g in groups.values():
        if len(g) == 1:
            keep[g[0]] = ranged[g[0]]
            continue
        z_big = ranged[max(g, key=lambda i: ranged[i][0].box[2] * ranged[i][0].box[3])][1]
        best_conf = max(ranged[i][0].confidence for i in g)
        union = MergedDetection(_union([ranged[i][0].box for i in g]), best_conf,
                                str(getattr(ranged[g[0]][0], "label", "")), len(g))
        options = [ranged[i] for i in g] + [(union, z_big)]
        score = [mismatch(d.box, z) for d, z in options]
        good = [o for o, sc in zip(options, score) if sc <= min(score) + size_tolerance]
        # the most confident of the near-equal matches; the union only when no single box is as good
        keep[g[0]] = max(good, key=lambda o: (not isinstance(o[0], MergedDetection), o[0].confidence))
    return [keep[i] if i in keep else ranged[i] for i in range(len(ranged))
            if i in keep or i not in parent]


_DUPLICATE_IOU = 0.6


def _iou(a: Box, b: Box) -> float:
    inter = _intersection(a, b)
    return inter / max(a[2] * a[3] + b[2] * b[3] - inter, 1e-12)


def _box_slices(box: Box, shape: Tuple[int, int]) -> Tuple[slice, slice]:
    h, w = shape
    x0, x1 = int(math.floor(box[0] - box[2] / 2)), int(math.ceil(box[0] + box[2] / 2))
    y0, y1 = int(math.floor(box[1] - box[3] / 2)), int(math.ceil(box[1] + box[3] / 2))
    return slice(min(max(y0, 0), h), min(max(y1, 0), h)), slice(min(max(x0, 0), w), min(max(x1, 0), w))


def occlusion_aware_ranges(ranged: Sequence[Tuple[object, Optional[float]]], stereo_m: np.ndarray,
                           completed_m: np.ndarray, target_depth, tol_m: float
                           ) -> List[Tuple[object, Optional[float]]]:
    """(detection, depth) with the depth of a box that another detection at its depth or nearer overlaps measured
    again on the box's own pixels: the other boxes' pixels invalid (0), ``target_depth(stereo, completed, box)`` as
    the first time. A decoy crossing in front of the target fills part of the target's box, and the box's histogram
    mode becomes the decoy's depth: the target's pixels left show the target farther away. The new depth is used when
    it is farther by more than ``tol_m``; with too few pixels of its own left, the box has no depth (its depth is
    unknown, not the occluder's). A box whose own pixels lie at its depth (a part of the same object) keeps its
    depth; two boxes overlapping by IoU ≥ 0.6 are one object boxed twice (a duplicate), not an occlusion."""
    out = list(ranged)
    for i, (d, z) in enumerate(ranged):
        if z is None:
            continue
        near = [dj.box for j, (dj, zj) in enumerate(ranged)
                if j != i and zj is not None and zj <= z + tol_m and _overlap_fraction(d.box, dj.box) > 0
                and _iou(d.box, dj.box) < _DUPLICATE_IOU]
        if not near:
            continue
        # The histogram reads only the box's pixels: copy those into invalid (0) images, then invalidate the nearer
        # boxes' pixels there (no whole-image copy on the frame path).
        rows, cols = _box_slices(d.box, stereo_m.shape)
        own = np.ones((rows.stop - rows.start, cols.stop - cols.start), bool)
        for box in near:
            r2, c2 = _box_slices(box, stereo_m.shape)
            own[max(r2.start - rows.start, 0):max(r2.stop - rows.start, 0),
                max(c2.start - cols.start, 0):max(c2.stop - cols.start, 0)] = False
        stereo = np.zeros_like(stereo_m)
        stereo[rows, cols] = np.where(own, stereo_m[rows, cols], 0.0)
        completed = stereo
        if completed_m is not stereo_m:
            completed = np.zeros_like(completed_m)
            completed[rows, cols] = np.where(own, completed_m[rows, cols], 0.0)
        z_own = target_depth(stereo, completed, d.box)
        if z_own is None:
            if own.sum() < 0.5 * own.size:  # mostly covered by the nearer boxes: its depth is unknown
                out[i] = (d, None)
        elif z_own > z + tol_m:
            out[i] = (d, z_own)
    return out


def complete_box(box: Box, depth_m: float, crop: Crop, target_size_m: Optional[np.ndarray], fx: float, fy: float,
                 truncation_tol: Sequence[float]) -> Tuple[Box, Cut]:
    """The box with a side cut by the crop's border restored from the target's metric size (w, h) (m).

    A detector only sees the crop, so a target that leaves it (the camera pitches down to accelerate, and a tall
    target near the drone goes out at the top) comes back as a box clipped to the border, whose centre is biased
    toward the inside: back-projected, the drone seems higher (or further aside) than it is, and the loop follows
    the bias (urban-maze seed 1: a descent into the ground). A side is cut when it lies within
    ``truncation_tol = (px, fraction of the box's size)`` of the border. Along an axis with one side cut, the box
    keeps its uncut side and takes the extent max(detected, size · f / z); with both sides cut, or without a size
    (no uncut box seen yet), the centre is kept as is. Returns (box, cut flags (left, top, right, bottom))."""
    cx, cy, w, h = (float(c) for c in box)
    x0, y0, cw, ch = (float(c) for c in crop)
    px, frac = truncation_tol
    l, r = cx - w / 2, cx + w / 2
    t, b = cy - h / 2, cy + h / 2
    cut = (l <= x0 + px + frac * w, t <= y0 + px + frac * h, r >= x0 + cw - px - frac * w,
           b >= y0 + ch - px - frac * h)
    if not any(cut) or target_size_m is None or not depth_m > 0:
        return (cx, cy, w, h), cut
    want_w = max(w, float(target_size_m[0]) * fx / depth_m)
    want_h = max(h, float(target_size_m[1]) * fy / depth_m)
    if cut[0] != cut[2]:
        cx, w = (r - want_w / 2, want_w) if cut[0] else (l + want_w / 2, want_w)
    if cut[1] != cut[3]:
        cy, h = (b - want_h / 2, want_h) if cut[1] else (t + want_h / 2, want_h)
    return (cx, cy, w, h), cut


class OtherObjects:
    """Short tracks of the detections beside the target (decoys, bystanders) in T: position and time of the last
    sighting; between sightings a track moves with ``w_T``, the static world's velocity in T (a standing bystander
    moves in T as the world does; a walking one adds its own 1–2 m/s, which the match radius absorbs)."""

    MATCH_M = 1.0
    """A sighting within this of a track's prediction continues it (m)."""

    def __init__(self, max_age_s: float) -> None:
        self.max_age_s = float(max_age_s)
        self.tracks: List[Tuple[np.ndarray, float]] = []

    def predicted(self, t: float, w_T: np.ndarray) -> List[np.ndarray]:
        return [p + w_T * (t - t0) for p, t0 in self.tracks if 0.0 <= t - t0 <= self.max_age_s]

    def update(self, t: float, w_T: np.ndarray, sightings: Sequence[np.ndarray]) -> None:
        """This frame's other detections (positions in T) continue the nearest track within MATCH_M, or start one;
        tracks older than max_age_s are dropped."""
        tracks = [(p, t0) for p, t0 in self.tracks if t - t0 <= self.max_age_s]
        pred = [p + w_T * (t - t0) for p, t0 in tracks]
        taken = set()
        for q in sightings:
            best, best_d = None, self.MATCH_M
            for k, pk in enumerate(pred):
                d = float(np.linalg.norm(q - pk))
                if k not in taken and d < best_d:
                    best, best_d = k, d
            if best is None:
                tracks.append((np.array(q, dtype=float), t))
            else:
                taken.add(best)
                tracks[best] = (np.array(q, dtype=float), t)
        self.tracks = tracks


@dataclass(frozen=True)
class AssociationResult:
    """The chosen candidate, or why there is none."""

    chosen: Optional[Candidate]
    miss: str = ""
    """"" when a candidate was chosen; else "no detection", "too small for the target", "no depth" (no detection
    with a usable depth and size), "another object" (every candidate in the gate was another tracked object),
    "not prompted" (before the acquisition: no candidate fits the prompt's rule, e.g. none holds its pixel) or
    "gated out"."""


class Association:
    """Candidates, seeding and gating (``pipeline`` settings: gates, seed_frames, seed_consistency_m,
    min_box_size_m, size_consistency_ratio, truncation_tol, size_alpha; ``prompt``: which candidate the first seed
    and a re-prompt take, :class:`~nova.pipeline.prompt.Prompter`)."""

    def __init__(self, settings: PipelineConfig, camera: CameraGeometry,
                 prompt: Optional[PromptConfig] = None) -> None:
        self.settings = settings
        self.camera = camera
        self.prompter = Prompter(PromptConfig() if prompt is None else prompt)
        self.target_size_m: Optional[np.ndarray] = None
        """(w, h) of the target's box at its depth (m), smoothed over accepted, uncut boxes."""
        self._seed: List[np.ndarray] = []
        self.others = OtherObjects(settings.other_objects_s) if settings.other_objects_s is not None else None
        """The other detections' short tracks (``other_objects_s``), or None."""

    # -- per frame -------------------------------------------------------------------------------------------

    def associate(self, ranged: Sequence[Tuple[object, Optional[float]]], crop: Crop, q_TB: np.ndarray,
                  track: TrackStatus, t: Optional[float] = None, w_T: Optional[np.ndarray] = None,
                  reprompt: bool = False) -> AssociationResult:
        """``ranged``: (detection, its histogram depth or None) of one frame; ``q_TB`` the attitude at its capture
        time ``t``; ``w_T`` the static world's velocity in T (m/s; for the other objects' tracks); ``reprompt``: the
        frame is a re-prompt of a stale track (the prompt's detector on the whole frame), chosen by position and
        size (:meth:`~nova.pipeline.prompt.Prompter.reprompted`)."""
        s = self.settings
        if track.acquired and s.merge_overlap is not None and self.target_size_m is not None:
            ranged = resolve_parts(ranged, self.target_size_m, self.camera.fx, self.camera.fy, s.merge_overlap,
                                   s.merge_depth_m, s.merge_size_tolerance)
        candidates, too_small = self._candidates(ranged, crop, q_TB, track.acquired)
        others = self.others if (self.others is not None and track.acquired and t is not None) else None
        w = np.zeros(3) if w_T is None else np.asarray(w_T, dtype=float)
        pool, explained = candidates, 0
        if others is not None and candidates:
            pool = [c for c in candidates if not self._another_object(c, track, others.predicted(t, w))]
            explained = len(candidates) - len(pool)
        chosen = self._choose(pool, track, reprompt)
        if others is not None:
            near = s.other_objects_min_m
            others.update(t, w, [c.p_T for c in candidates if c is not chosen
                                 and (chosen is None or float(np.linalg.norm(c.p_T - chosen.p_T)) > near)])
        if chosen is not None:
            return AssociationResult(chosen)
        if explained and not pool:
            return AssociationResult(None, "another object")
        if not ranged:
            return AssociationResult(None, "no detection")
        if not candidates:
            return AssociationResult(None, "too small for the target" if too_small else "no depth")
        if not track.acquired:
            return AssociationResult(None, "not prompted")
        return AssociationResult(None, "gated out")

    def _candidates(self, ranged, crop: Crop, q_TB: np.ndarray, tracking: bool) -> Tuple[List[Candidate], int]:
        """The detections with a depth and a target's size, back-projected; and how many were too small for the
        tracked target."""
        wmin, hmin = self.settings.min_box_size_m
        out, too_small = [], 0
        for d, z in ranged:
            if z is None:
                continue
            w_m, h_m = self.camera.metric_size(d.box, z)
            if w_m < wmin or h_m < hmin:
                continue
            if tracking and self._too_small_for_the_target(w_m, h_m):
                too_small += 1
                continue
            box, cut = complete_box(d.box, z, crop, self.target_size_m, self.camera.fx, self.camera.fy,
                                    self.settings.truncation_tol)
            out.append(Candidate(d, z, self.camera.drone_in_T(box, z, q_TB), cut))
        return out, too_small

    def _another_object(self, c: Candidate, track: TrackStatus, other_predictions: List[np.ndarray]) -> bool:
        """The candidate is nearer to another object's track than to the target's prediction, and not within
        other_objects_min_m of the latter."""
        p_ref = track.p_T_last_update if (track.stale and track.p_T_last_update is not None) else track.p_T_predicted
        if p_ref is None or not other_predictions:
            return False
        d_t = float(np.linalg.norm(c.p_T - p_ref))
        if d_t <= self.settings.other_objects_min_m:
            return False
        return min(float(np.linalg.norm(c.p_T - q)) for q in other_predictions) < d_t

    def _too_small_for_the_target(self, w_m: float, h_m: float) -> bool:
        """Both the box's metric width and height are below size_consistency_ratio × the target's tracked size (a
        decoy's sliver beside the target, whose depth came from the target's own pixels)."""
        r = self.settings.size_consistency_ratio
        if r is None or self.target_size_m is None:
            return False
        return w_m < r * float(self.target_size_m[0]) and h_m < r * float(self.target_size_m[1])

    def _choose(self, candidates: List[Candidate], track: TrackStatus, reprompt: bool = False
                ) -> Optional[Candidate]:
        """Seeding: the prompt's choice, then the candidate that continues it. Tracking: the nearest to the
        prediction inside the 3-D gate; a re-prompt: the best in position and size inside the stale gate."""
        if not candidates:
            return None
        if not track.acquired:
            if self._seed:
                nxt = self.prompter.continued(candidates, self._seed[-1], self.settings.seed_consistency_m)
                if nxt is not None:
                    return nxt
                self._seed = []  # the prompted one is gone: prompt again
            return self.prompter.first(candidates)
        if reprompt and track.stale and track.p_T_last_update is not None:
            s = self.settings
            sigma = min(s.gate_m + s.gate_growth_mps * track.age_s, s.gate_stale_m)
            return self.prompter.reprompted(
                candidates, track.p_T_last_update, s.gate_stale_m, self.target_size_m,
                lambda c: self.camera.metric_size(c.detection.box, c.depth_m), sigma)
        # Once stale, the UKF's prediction has integrated an unobserved velocity for > stale_after_s and drifts
        # (metres per second); the last accepted relative position is the better reference to re-acquire around.
        p_pred, gate = track.p_T_predicted, self.gate_m(track.age_s)
        if track.stale and track.p_T_last_update is not None:
            p_pred, gate = track.p_T_last_update, self.settings.gate_stale_m
        best, best_d = None, math.inf
        for c in candidates:
            dist = float(np.linalg.norm(c.p_T - p_pred))
            if dist < gate and dist < best_d:
                best, best_d = c, dist
        return best

    def gate_m(self, age_s: float) -> float:
        """The fresh track's gate (m) after age_s without an accepted measurement."""
        s = self.settings
        return min(s.gate_max_m, s.gate_m + s.gate_growth_mps * age_s)

    # -- seeding and the target's size -------------------------------------------------------------------------

    def seed(self, p_T: np.ndarray) -> bool:
        """A seeding frame's chosen position: True once the last seed_frames ones are mutually consistent."""
        self._seed.append(p_T)
        self._seed = self._seed[-self.settings.seed_frames:]
        s = self._seed
        return len(s) >= self.settings.seed_frames and all(
            np.linalg.norm(s[i] - s[i - 1]) < self.settings.seed_consistency_m for i in range(1, len(s)))

    def learn_size(self, box: Box, depth_m: float) -> None:
        """An accepted box with no side cut: its metric size updates the target's (smoothing size_alpha)."""
        size = np.array(self.camera.metric_size(box, depth_m))
        a = self.settings.size_alpha
        self.target_size_m = size if self.target_size_m is None else (1 - a) * self.target_size_m + a * size
