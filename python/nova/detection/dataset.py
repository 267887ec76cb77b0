"""A labelled detection data set rendered from NOVA's simulator (`nova detector dataset`).

Scenes: the four missions' worlds and randomised variants of them (obstacle colours, ground, light), each with the
target (ATV + mannequin, class `vehicle`), decoy mannequins (`person`) and decoy vehicles (`vehicle`: parked cars
moved out of the obstacles, other cars, riderless ATVs). Views: the camera 2–40 m from the target, at the drone's
heights and attitudes (roll and pitch ±15° drawn as the camera's own attitude, so the labels stay exact).

Labels come from the segmentation: the box of each object's visible pixels; an object is skipped when its box is
under 3 px on a side or more than 90 % of it is hidden (visible pixels against a render of the agents alone).

Per view two samples: the zoom crop `AdaptiveZoom` would cut around the target after a hit (its α scaled by a
random zoom 0.6–1.4, the previous box jittered, sometimes grown by misses) resized to 320×256, and the full 640×480
frame. Augmentations: brightness ±20 %, motion blur with probability 0.3, pixel noise, JPEG quality 55–95.
Written in the YOLO text layout (`images/<split>/`, `labels/<split>/`, `data.yaml`); splits by scene seed.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from typing import Callable, Dict, Iterator, List, Optional, Sequence, Tuple

import numpy as np

__all__ = ["CLASSES", "TARGET_CLASS", "Labelled", "SceneSampler", "View", "iter_views", "label_boxes",
           "write_dataset", "scene_split", "EVAL_SEED_BASE"]

CLASSES = ("person", "vehicle")
TARGET_CLASS = "vehicle"
TARGET_LABEL = 1  # segmentation label of the target
INPUT_SIZE = (320, 256)
MIN_BOX_PX = 3.0
MAX_OCCLUDED = 0.90
VIEWS_PER_SCENE = 16
EVAL_SEED_BASE = 9_000_000  # scene seeds of the evaluation's held-out set; dataset seeds stay below
SPLITS = ("train", "val", "test")


def scene_split(scene_index: int) -> str:
    """The split of a scene by its index: 8 of 10 train, 1 val, 1 test (never by frame)."""
    r = scene_index % 10
    return "train" if r < 8 else ("val" if r == 8 else "test")


@dataclass
class Labelled:
    """One object's label in an image: class index, box (cx, cy, w, h) px, and its segmentation label."""

    cls: int
    box: Tuple[float, float, float, float]
    seg_label: int
    visible: float  # visible share of its unoccluded pixels


@dataclass
class View:
    """One rendered view: RGB (H, W, 3), segmentation, the agents-only segmentation and the geometry."""

    rgb: np.ndarray
    seg: np.ndarray
    seg_alone: np.ndarray
    distance_m: float
    scene_seed: int
    scene_kind: str
    label_class: Dict[int, int]  # seg label → class index
    illumination: float = 1.0
    meta: Dict[str, float] = field(default_factory=dict)
    depth_m: Optional[np.ndarray] = None  # the true depth (m, inf for the sky)
    stereo_m: Optional[np.ndarray] = None  # the simulated D455's measured depth (m, 0 for a hole)


def label_boxes(seg: np.ndarray, seg_alone: np.ndarray, label_class: Dict[int, int],
                crop: Optional[Sequence[int]] = None, out_size: Optional[Tuple[int, int]] = None,
                min_box_px: float = MIN_BOX_PX, max_occluded: float = MAX_OCCLUDED) -> List[Labelled]:
    """Visible-extent boxes of the labelled objects inside `crop` (x0, y0, w, h; None = whole image), in the
    pixels of that crop resized to out_size (w, h) (None = crop pixels). Skips boxes under min_box_px on a side
    (at out_size) and objects with more than max_occluded of their unoccluded pixels hidden or outside the crop."""
    H, W = seg.shape
    x0, y0, cw, ch = (0, 0, W, H) if crop is None else (int(v) for v in crop)
    ow, oh = (cw, ch) if out_size is None else out_size
    sx, sy = ow / cw, oh / ch
    view = seg[y0:y0 + ch, x0:x0 + cw]
    total = np.bincount(seg_alone.ravel(), minlength=max(label_class, default=0) + 1)
    out: List[Labelled] = []
    for lab in sorted(label_class):
        mask = view == lab
        n = int(mask.sum())
        if n == 0:
            continue
        full = int(total[lab]) if lab < total.size else 0
        vis = n / max(full, n)
        if vis < 1.0 - max_occluded:
            continue
        ys = np.nonzero(mask.any(axis=1))[0]
        xs = np.nonzero(mask.any(axis=0))[0]
        u0, u1, v0, v1 = xs[0], xs[-1] + 1, ys[0], ys[-1] + 1
        w, h = (u1 - u0) * sx, (v1 - v0) * sy
        if w < min_box_px or h < min_box_px:
            continue
        out.append(Labelled(label_class[lab], (0.5 * (u0 + u1) * sx, 0.5 * (v0 + v1) * sy, w, h), lab, vis))
    return out


# ------------------------------------------------------------------ scenes
def _car(b, x: float, y: float, yaw: float, rgba, category: str = "decoy-car") -> None:
    L, Wd = 2.2 * (0.85 + 0.3 * ((x * 7.13) % 1)), 0.9
    c, s = math.cos(yaw), math.sin(yaw)
    b.box((x, y, 0.45), (L, Wd, 0.4), yaw, rgba, category=category)
    b.box((x - 0.2 * L * c, y - 0.2 * L * s, 1.15), (0.55 * L, 0.8 * Wd, 0.32), yaw,
          tuple(0.6 * v for v in rgba[:3]) + (1.0,), category=category)


def _riderless_atv(b, x: float, y: float, yaw: float, rgba) -> None:
    c, s = math.cos(yaw), math.sin(yaw)
    b.box((x, y, 0.65), (1.0, 0.55, 0.3), yaw, rgba, category="decoy-atv")
    for ax in (-0.7, 0.7):
        for ay in (-0.6, 0.6):
            b.box((x + ax * c - ay * s, y + ax * s + ay * c, 0.3), (0.3, 0.12, 0.3), yaw, (0.08, 0.08, 0.08, 1),
                  category="decoy-atv")


class SceneSampler:
    """Builds scenes from a scene seed and renders views of them (MuJoCo, offscreen)."""

    def __init__(self, scene_seed: int, views: int = VIEWS_PER_SCENE, randomise: Optional[bool] = None,
                 n_pool: int = 160, people_xy: Optional[Callable] = None, people: Tuple[int, int] = (0, 5),
                 row_prob: float = 0.0) -> None:
        """people_xy(trajectory, rng) → [(x, y), …]: mannequins placed there instead of the random decoys.
        ``people``: the random mannequins' count is drawn from [lo, hi); ``row_prob``: the chance that the scene
        also gets a row of three identical mannequins 1.0–1.6 m apart across the target's path, 2.5–8 m beside
        one of its view positions (the seed's decoy situation; the defaults draw neither, as the evaluation's
        scenes were made)."""
        os.environ.setdefault("MUJOCO_GL", "egl")
        from nova.config import CameraConfig, ExtrinsicsConfig
        from nova.sim.world import SCENARIOS
        from nova.sim.world.missions import mannequin_primitives
        from nova.sim.world.primitives import PrimitiveBuilder, Primitives
        from nova.sim.world.render import PoolRenderer
        from nova.sim.world.world import World, make_mission

        self.scene_seed = int(scene_seed)
        rng = np.random.default_rng([self.scene_seed, 1616])
        self.rng = rng
        name = SCENARIOS[self.scene_seed % len(SCENARIOS)]
        mission = make_mission(name, int(rng.integers(0, 10_000)))
        self.randomised = bool(rng.random() < 0.5) if randomise is None else bool(randomise)
        self.kind = f"{name}{'+random' if self.randomised else ''}"
        obs = mission.obstacles
        cars = np.array([c == "car" for c in obs.category], bool) if obs.category else np.zeros(len(obs), bool)
        car_xy_yaw = [(obs.centre[i, 0], obs.centre[i, 1], obs.yaw[i]) for i in np.nonzero(cars)[0]]
        if cars.any():  # parked cars become labelled vehicles
            mission.obstacles = obs.subset(np.nonzero(~cars)[0], with_category=True)
        if self.randomised:
            o = mission.obstacles
            o.rgba = np.concatenate([rng.uniform(0.1, 0.9, (len(o), 3)), np.ones((len(o), 1))], 1).astype(np.float32)
            mission.ground_rgba = tuple(rng.uniform(0.15, 0.7, 3)) + (1.0,)
            light = float(rng.uniform(0.35, 1.0))
            mission.illumination = lambda p, light=light: light
        mission.decoys_xy = []
        traj = mission.trajectory
        self.times = np.sort(rng.uniform(0.0, traj.duration_s, views))
        tgt_xy = np.array([traj.state(t).p_W[:2] for t in self.times])
        # Decoys near the target's positions at the view times, never on the target.
        decoys: List[Primitives] = []
        classes: Dict[int, int] = {TARGET_LABEL: CLASSES.index(TARGET_CLASS)}
        person, vehicle = CLASSES.index("person"), CLASSES.index("vehicle")
        for (x, y, yaw) in car_xy_yaw:
            if np.min(np.hypot(tgt_xy[:, 0] - x, tgt_xy[:, 1] - y)) < 3.5:
                continue
            b = PrimitiveBuilder()
            _car(b, x, y, yaw, tuple(rng.uniform(0.1, 0.9, 3)) + (1.0,))
            classes[len(decoys) + 2] = vehicle
            decoys.append(b.build())
        n_people, n_veh = int(rng.integers(*people)), int(rng.integers(0, 3))
        fixed = None if people_xy is None else list(people_xy(traj, rng))
        if fixed is None and row_prob > 0 and rng.random() < row_prob:
            fixed = _row_beside(traj, self.times, rng)
            fixed_only = False
        else:
            fixed_only = fixed is not None
        if fixed_only:
            n_people, n_veh = 0, 0
        for xy in fixed or ():
            b = PrimitiveBuilder()
            mannequin_primitives(b, xy[0], xy[1], 0.0, "decoy")
            classes[len(decoys) + 2] = person
            decoys.append(b.build())
        for k in range(n_people + n_veh):
            for _ in range(20):
                i = int(rng.integers(0, len(tgt_xy)))
                r, a = rng.uniform(2.5, 14.0), rng.uniform(-np.pi, np.pi)
                x, y = tgt_xy[i, 0] + r * np.cos(a), tgt_xy[i, 1] + r * np.sin(a)
                if np.min(np.hypot(tgt_xy[:, 0] - x, tgt_xy[:, 1] - y)) > (2.0 if k < n_people else 3.5):
                    break
            b = PrimitiveBuilder()
            if k < n_people:
                mannequin_primitives(b, x, y, 0.0, "decoy")
                classes[len(decoys) + 2] = person
            else:
                yaw = float(rng.uniform(-np.pi, np.pi))
                col = tuple(rng.uniform(0.1, 0.9, 3)) + (1.0,)
                (_car if rng.random() < 0.5 else _riderless_atv)(b, x, y, yaw, col)
                classes[len(decoys) + 2] = vehicle
            decoys.append(b.build())
        self.label_class = classes
        cam, ext = CameraConfig(), ExtrinsicsConfig()
        self.camera = cam
        self.world = World(mission, self.scene_seed, False, cam, ext)
        self.world.decoy_parts = decoys
        self.world.decoy_walks = [None] * len(decoys)  # all standing
        self.renderer = PoolRenderer(self.world, n_pool, n_pool, 1.0, True)
        self.alone = PoolRenderer(self.world, 0, 0, 1.0, False)  # the agents alone: unoccluded pixel counts

    def close(self) -> None:
        self.renderer.close()
        self.alone.close()

    def _pose(self, p_T: np.ndarray, distance_m: float) -> Tuple[np.ndarray, np.ndarray]:
        rng, cam = self.rng, self.camera
        elev = math.radians(rng.uniform(-3.0, 35.0))
        az = rng.uniform(-np.pi, np.pi)
        dh = distance_m * math.cos(elev)
        p = np.array([p_T[0] - dh * math.cos(az), p_T[1] - dh * math.sin(az),
                      max(0.4, p_T[2] + distance_m * math.sin(elev))])
        # Aim off the target so it lands anywhere in the image, then roll and pitch ±15° (drone attitude).
        hfov, vfov = 2 * math.atan(0.5 * cam.width / cam.fx), 2 * math.atan(0.5 * cam.height / cam.fy)
        yaw_off = rng.uniform(-0.4, 0.4) * hfov
        pitch_off = rng.uniform(-0.35, 0.35) * vfov + math.radians(rng.uniform(-15, 15)) * 0.3
        roll = math.radians(rng.uniform(-15.0, 15.0))
        return p, look_at(p, p_T, yaw_off, pitch_off, roll)

    def view(self, i: int, distance_m: float, alone: bool = True) -> Optional[View]:
        """View i (its time) with the camera distance_m from the target's reference point; None if the camera
        could not be placed clear of obstacles. ``alone``: also render the agents alone (``seg_alone``, for the
        occlusion of the labels; None without)."""
        st = self.world.target_state(float(self.times[i]))
        for _ in range(8):
            p, R = self._pose(st.p_W, distance_m)
            if self.world.clearance(p) > 0.4:
                break
        else:
            return None
        t = float(self.times[i])
        fr = self.renderer.observe(t, p, R)
        seg_alone = self.alone.observe(t, p, R).sim_truth.seg if alone else None
        return View(fr.rgb, fr.sim_truth.seg, seg_alone, float(np.linalg.norm(st.p_W - p)),
                    self.scene_seed, self.kind, self.label_class, fr.sim_truth.illumination,
                    depth_m=fr.sim_truth.depth_m, stereo_m=fr.depth_m)


def _row_beside(traj, times: np.ndarray, rng: np.random.Generator) -> List[Tuple[float, float]]:
    """Three mannequins in a row across the target's path (1.0–1.6 m apart), 2.5–8 m to one side of the target's
    position at one of the view times, so they stand in the views (never on the path)."""
    path = np.array([traj.state(float(t)).p_W[:2] for t in np.linspace(0.0, traj.duration_s, 400)])
    for _ in range(20):
        st = traj.state(float(times[int(rng.integers(0, len(times)))]))
        v = np.asarray(st.v_W[:2], float) if np.linalg.norm(st.v_W[:2]) > 1e-3 else np.array([1.0, 0.0])
        f = v / np.linalg.norm(v)
        n = np.array([-f[1], f[0]])
        gap = rng.uniform(1.0, 1.6)
        centre = st.p_W[:2] + f * rng.uniform(-4.0, 4.0) + n * rng.choice((-1.0, 1.0)) * rng.uniform(2.5 + gap, 8.0)
        row = [centre + n * o * gap for o in (-1.0, 0.0, 1.0)]
        if min(float(np.min(np.hypot(*(path - xy).T))) for xy in row) > 2.0:
            return [(float(x), float(y)) for x, y in row]
    return []


def look_at(p_WC: np.ndarray, p_W: np.ndarray, yaw_off: float = 0.0, pitch_off: float = 0.0,
            roll: float = 0.0) -> np.ndarray:
    """R_WC (optical frame) of a camera at p_WC looking at p_W, then turned by yaw_off (about the world's up),
    pitch_off (about its right axis) and rolled about its optical axis (rad)."""
    f = np.asarray(p_W, float) - np.asarray(p_WC, float)
    f /= np.linalg.norm(f)
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(f, up)
    right /= np.linalg.norm(right)
    f = _rotate(f, up, yaw_off)
    right = _rotate(right, up, yaw_off)
    f = _rotate(f, right, pitch_off)
    down = np.cross(f, right)
    R = np.stack([right, down, f], axis=1)
    c, s = math.cos(roll), math.sin(roll)
    return R @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rotate(v: np.ndarray, axis: np.ndarray, ang: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    return (v * math.cos(ang) + np.cross(axis, v) * math.sin(ang) + axis * np.dot(axis, v) * (1 - math.cos(ang)))


def iter_views(scene_seed_of: Callable[[int], int], distance_of: Callable[[int], float],
               views_per_scene: int = VIEWS_PER_SCENE, depth: bool = False,
               **scene: object) -> Iterator[Tuple[int, int, View]]:
    """Endless (scene index j, view index i, View) over the scenes scene_seed_of(0), scene_seed_of(1), …; the k-th
    view yielded is rendered distance_of(k) m from the target. ``depth``: views for the depth data set (no
    agents-alone render); ``scene``: SceneSampler's keywords (people, row_prob). Close the generator to release
    the renderers."""
    scene_index, k = 0, 0
    while True:
        sampler = SceneSampler(scene_seed_of(scene_index), views=views_per_scene, **scene)
        try:
            for i in range(len(sampler.times)):
                v = sampler.view(i, distance_of(k), alone=not depth)
                if v is None:
                    continue
                yield scene_index, i, v
                k += 1
        finally:
            sampler.close()
        scene_index += 1


# ------------------------------------------------------------------ samples
def zoom_crop(box: Sequence[float], rng: np.random.Generator, image_size=(640, 480), input_size=INPUT_SIZE,
              alpha: float = 2.0, jitter: bool = True, shift_frac: float = 0.25, zoom: Tuple[float, float] = (0.6, 1.4),
              miss_prob: float = 0.2) -> Tuple[int, int, int, int]:
    """The crop AdaptiveZoom cuts after a hit on `box` (cx, cy, w, h): with jitter, the previous box is off by up
    to ±shift_frac of its size (and ×0.8–1.25 in size), α is scaled by a random zoom in `zoom` (the seed's
    0.6–1.4) and a share miss_prob of crops have grown by 1–3 misses."""
    from nova.perception.zoom import AdaptiveZoom

    cx, cy, w, h = box
    misses = 0
    a = alpha
    if jitter:
        cx += rng.uniform(-shift_frac, shift_frac) * w
        cy += rng.uniform(-shift_frac, shift_frac) * h
        s = rng.uniform(0.8, 1.25)
        w, h = w * s, h * s
        a = alpha * rng.uniform(*zoom)
        misses = int(rng.integers(1, 4)) if rng.random() < miss_prob else 0
    z = AdaptiveZoom(image_size[0], image_size[1], input_size[0], input_size[1], alpha=max(a, 1.05))
    z.update((cx, cy, max(w, 1.0), max(h, 1.0)))
    for _ in range(misses):
        z.update(None)
    return z.window()


def augment(img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The seed's photometric augmentations: brightness ±20 %, motion blur (p = 0.3), plus pixel noise."""
    import cv2

    out = img.astype(np.float32) * rng.uniform(0.8, 1.2)
    if rng.random() < 0.3:
        k = int(rng.integers(3, 10))
        ker = np.zeros((k, k), np.float32)
        ker[k // 2, :] = 1.0 / k
        M = cv2.getRotationMatrix2D(((k - 1) / 2, (k - 1) / 2), float(rng.uniform(0, 180)), 1.0)
        ker = cv2.warpAffine(ker, M, (k, k))
        ker /= max(float(ker.sum()), 1e-6)
        out = cv2.filter2D(out, -1, ker)
    out += rng.normal(0.0, rng.uniform(0.0, 6.0), out.shape).astype(np.float32)
    return np.clip(out, 0, 255).astype(np.uint8)


def samples_of_view(v: View, rng: np.random.Generator, jitter: bool = True, person_anchor_prob: float = 0.0):
    """(kind, image, labels, crop) for the zoom crop around the target (or a decoy / a random window when the
    target is not labelled) resized to 320×256, and the full frame. ``person_anchor_prob``: the share of views with
    a labelled mannequin whose crop is cut around one of them instead (the crop the zoom cuts when the prompt
    chose a person)."""
    from nova.detection.yolo_onnx import _resize

    full = label_boxes(v.seg, v.seg_alone, v.label_class)
    H, W = v.seg.shape
    tgt = [lb for lb in full if lb.seg_label == TARGET_LABEL]
    people = [lb for lb in full if lb.cls == CLASSES.index("person")] if person_anchor_prob > 0 else []
    if people and rng.random() < person_anchor_prob:
        tgt = [people[int(rng.integers(0, len(people)))]]
    anchor = tgt[0] if tgt else (full[int(rng.integers(0, len(full)))] if full else None)
    if anchor is not None:
        crop = zoom_crop(anchor.box, rng, (W, H), jitter=jitter)
    else:
        ch = int(rng.integers(64, H))
        cw = min(W, int(round(ch * INPUT_SIZE[0] / INPUT_SIZE[1])))
        crop = (int(rng.integers(0, W - cw + 1)), int(rng.integers(0, H - ch + 1)), cw, ch)
    x0, y0, cw, ch = crop
    img = _resize(v.rgb[y0:y0 + ch, x0:x0 + cw], *INPUT_SIZE)
    labs = label_boxes(v.seg, v.seg_alone, v.label_class, crop, INPUT_SIZE)
    return [("zoom", img, labs, crop), ("full", v.rgb, full, (0, 0, W, H))]


def _yolo_lines(labels: List[Labelled], w: int, h: int) -> str:
    return "".join(f"{lb.cls} {lb.box[0] / w:.6f} {lb.box[1] / h:.6f} {lb.box[2] / w:.6f} {lb.box[3] / h:.6f}\n"
                   for lb in labels)


PEOPLE = (1, 7)
"""The data set's random mannequins per scene, drawn from [1, 7) (the first shipped model's set drew [0, 5))."""
PERSON_ROWS = 0.4
"""The share of the data set's scenes with a row of three identical mannequins (0 in the first model's set)."""
PERSON_CROPS = 0.3
"""The share of views with a mannequin whose zoom crop is cut around one (0 in the first model's set)."""


def write_dataset(out_dir: str, images: int = 3000, seed: int = 0, progress: bool = True,
                  augment_images: bool = True, people: Tuple[int, int] = PEOPLE, person_rows: float = PERSON_ROWS,
                  person_crops: float = PERSON_CROPS) -> Dict[str, int]:
    """Render `images` samples (half zoom crops, half full frames) into out_dir in the YOLO layout; returns the
    per-split image counts. Scene seeds are seed·1000 + scene index; the split is the scene's (scene_split).
    ``people`` [lo, hi): random mannequins per scene; ``person_rows``: the share of scenes with a row of three
    identical ones; ``person_crops``: the share of views with a mannequin whose zoom crop is cut around one."""
    import cv2

    if isinstance(images, bool) or not isinstance(images, int) or images < 2:
        raise ValueError(f"--images must be an int ≥ 2, got {images!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not (0 <= seed < EVAL_SEED_BASE // 1000):
        raise ValueError(f"--seed must be an int in [0, {EVAL_SEED_BASE // 1000}), got {seed!r}")
    lo, hi = people
    if not (isinstance(lo, int) and isinstance(hi, int) and 0 <= lo < hi <= 50):
        raise ValueError(f"--people must be LO-HI with 0 ≤ LO < HI ≤ 50 (drawn from [LO, HI)), got {people!r}")
    for name, v in (("--person-rows", person_rows), ("--person-crops", person_crops)):
        if not 0.0 <= float(v) <= 1.0:
            raise ValueError(f"{name} must be a share in [0, 1], got {v!r}")
    for s in SPLITS:
        os.makedirs(os.path.join(out_dir, "images", s), exist_ok=True)
        os.makedirs(os.path.join(out_dir, "labels", s), exist_ok=True)
    counts = {s: 0 for s in SPLITS}
    rng = np.random.default_rng([seed, 2024])
    bar = _progress(images, "render", progress)
    n, meta = 0, []
    distance = lambda k: float(rng.uniform(2.0, 40.0)) if rng.random() < 0.6 else float(rng.uniform(2.0, 25.0))  # noqa: E731
    views = iter_views(lambda j: seed * 1000 + j, distance, people=(lo, hi), row_prob=float(person_rows))
    for scene_index, i, v in views:
        split = scene_split(scene_index)
        for kind, img, labs, crop in samples_of_view(v, rng, person_anchor_prob=float(person_crops)):
            if augment_images:
                img = augment(img, rng)
            stem = f"s{v.scene_seed:07d}_v{i:02d}_{kind}"
            q = int(rng.integers(55, 96)) if augment_images else 95
            ok, buf = cv2.imencode(".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, q])
            assert ok
            with open(os.path.join(out_dir, "images", split, stem + ".jpg"), "wb") as f:
                f.write(buf.tobytes())
            with open(os.path.join(out_dir, "labels", split, stem + ".txt"), "w") as f:
                f.write(_yolo_lines(labs, img.shape[1], img.shape[0]))
            meta.append({"image": f"images/{split}/{stem}.jpg", "scene_seed": v.scene_seed, "scene": v.scene_kind,
                         "kind": kind, "distance_m": round(v.distance_m, 3), "crop": list(crop)})
            counts[split] += 1
            n += 1
            bar.update(1)
            if n >= images:
                break
        if n >= images:
            break
    views.close()
    bar.close()
    with open(os.path.join(out_dir, "data.yaml"), "w") as f:
        f.write(f"# NOVA detector data set: nova detector dataset --out {out_dir} --images {images} --seed {seed} "
                f"--people {lo}-{hi} --person-rows {person_rows} --person-crops {person_crops}\n"
                f"path: {os.path.abspath(out_dir)}\ntrain: images/train\nval: images/val\ntest: images/test\n"
                f"nc: {len(CLASSES)}\nnames: [{', '.join(CLASSES)}]\n")
    with open(os.path.join(out_dir, "samples.jsonl"), "w") as f:
        f.writelines(json.dumps(m) + "\n" for m in meta)
    return counts


class _NoBar:
    def update(self, n: int = 1) -> None:
        pass

    def close(self) -> None:
        pass

    def set_postfix_str(self, s: str) -> None:
        pass


def _progress(total: int, desc: str, enabled: bool):
    if not enabled:
        return _NoBar()
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover
        return _NoBar()
    return tqdm(total=total, desc=desc, unit="img", dynamic_ncols=True)
