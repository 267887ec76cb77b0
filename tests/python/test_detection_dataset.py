"""The detector data set: boxes from the segmentation (visible extent, small and occluded objects skipped), the
zoom crops, and the YOLO files the writer produces (checked against the segmentation it rendered)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from nova.detection.dataset import (CLASSES, INPUT_SIZE, label_boxes, samples_of_view, scene_split,
                                    write_dataset, zoom_crop)


def _seg():
    seg = np.zeros((120, 160), np.int32)
    alone = np.zeros_like(seg)
    alone[20:60, 30:50] = 1  # the target, 20 × 40 px …
    seg[20:60, 30:50] = 1
    seg[20:40, 30:50] = 0  # … its top half hidden by an obstacle
    alone[70:100, 100:104] = 2  # a person, 4 px wide, hidden but for 5 %
    seg[70:100, 100:104] = 0
    seg[70:76, 100:104][:2] = 2  # 8 of 120 px visible (6.7 %)
    alone[10:12, 140:150] = 3  # a 2-px-tall vehicle: too small
    seg[10:12, 140:150] = 3
    return seg, alone


def test_label_boxes_visible_extent_and_skips():
    seg, alone = _seg()
    labs = label_boxes(seg, alone, {1: 1, 2: 0, 3: 1})
    assert [(lb.seg_label, lb.cls) for lb in labs] == [(1, 1)]
    [t] = labs
    assert t.box == (40.0, 50.0, 20.0, 20.0)  # the visible rows 40-59 only
    assert t.visible == pytest.approx(0.5)
    # With a looser occlusion limit the person comes back (its visible 2 × 4 px), the tiny vehicle not.
    more = label_boxes(seg, alone, {1: 1, 2: 0, 3: 1}, max_occluded=0.95, min_box_px=2)
    assert sorted(lb.seg_label for lb in more) == [1, 2, 3]
    assert {lb.seg_label: lb.box for lb in more}[2] == (102.0, 71.0, 4.0, 2.0)


def test_label_boxes_in_a_resized_crop():
    seg, alone = _seg()
    # Crop (20, 45, 40, 32) → 80 × 64: scale 2; the target's visible part x 30-50, y 40-60 is cut at y = 45.
    [t] = label_boxes(seg, alone, {1: 1}, crop=(20, 45, 40, 32), out_size=(80, 64))
    assert t.box == (40.0, 15.0, 40.0, 30.0)  # x (10..30)·2, y (0..15)·2
    # A crop holding under 10 % of the object's pixels: skipped.
    assert label_boxes(seg, alone, {1: 1}, crop=(30, 40, 2, 2)) == []


def test_zoom_crop_has_the_detector_aspect_and_holds_the_box():
    rng = np.random.default_rng(3)
    for _ in range(200):
        box = (rng.uniform(50, 590), rng.uniform(50, 430), rng.uniform(8, 120), rng.uniform(16, 200))
        x0, y0, w, h = zoom_crop(box, rng)
        assert 0 <= x0 and 0 <= y0 and x0 + w <= 640 and y0 + h <= 480
        if (w, h) != (640, 480) and w < 600 and h < 470:
            assert w / h == pytest.approx(INPUT_SIZE[0] / INPUT_SIZE[1], rel=0.05)
    # Without jitter: AdaptiveZoom's crop after a hit, α = 2, centred on the box.
    assert zoom_crop((320, 240, 40, 60), rng, jitter=False) == (245, 180, 150, 120)


def test_splits_by_scene():
    splits = [scene_split(i) for i in range(20)]
    assert splits.count("train") == 16 and splits.count("val") == 2 and splits.count("test") == 2


def _egl():
    from nova.sim.world import egl_available

    ok, why = egl_available()
    return ok, why


@pytest.mark.skipif(not _egl()[0], reason="needs MuJoCo offscreen rendering (EGL/OSMesa)")
def test_rendered_view_boxes_match_segmentation():
    from nova.detection.dataset import SceneSampler

    import cv2

    s = SceneSampler(5, views=3)
    try:
        rng = np.random.default_rng(0)
        checked = 0
        for i, d in enumerate((6.0, 15.0, 30.0)):
            v = s.view(i, d)
            assert v is not None
            assert abs(v.distance_m - d) < 1e-6
            for kind, img, labs, crop in samples_of_view(v, rng, jitter=True):
                x0, y0, cw, ch = crop
                size = INPUT_SIZE if kind == "zoom" else (640, 480)
                assert img.shape == (size[1], size[0], 3) and img.dtype == np.uint8
                seg = cv2.resize(v.seg[y0:y0 + ch, x0:x0 + cw], size, interpolation=cv2.INTER_NEAREST)
                for lb in labs:
                    ys, xs = np.nonzero(seg == lb.seg_label)
                    assert xs.size > 0
                    cx, cy, w, h = lb.box
                    # The box is the mask's extent (up to a pixel of resampling at each side).
                    assert abs((cx - w / 2) - xs.min()) <= 2.5 and abs((cx + w / 2) - (xs.max() + 1)) <= 2.5
                    assert abs((cy - h / 2) - ys.min()) <= 2.5 and abs((cy + h / 2) - (ys.max() + 1)) <= 2.5
                    assert lb.cls == v.label_class[lb.seg_label]
                    checked += 1
        assert checked >= 3
        assert any(lb.seg_label == 1 for _, _, labs, _ in samples_of_view(v, rng) for lb in labs)
    finally:
        s.close()


@pytest.mark.skipif(not _egl()[0], reason="needs MuJoCo offscreen rendering (EGL/OSMesa)")
def test_writer_layout(tmp_path):
    counts = write_dataset(str(tmp_path), images=4, seed=2, progress=False)
    assert sum(counts.values()) == 4 and counts["train"] == 4  # the first scene is a training scene
    imgs = sorted(os.listdir(tmp_path / "images" / "train"))
    labs = sorted(os.listdir(tmp_path / "labels" / "train"))
    assert [os.path.splitext(f)[0] for f in imgs] == [os.path.splitext(f)[0] for f in labs]
    assert sum("_zoom" in f for f in imgs) == 2 and sum("_full" in f for f in imgs) == 2
    rows = [ln.split() for f in labs for ln in open(tmp_path / "labels" / "train" / f)]
    assert rows, "no labels at all in 4 images around the target"
    for r in rows:
        assert len(r) == 5 and int(r[0]) in range(len(CLASSES))
        assert all(0.0 <= float(v) <= 1.0 for v in r[1:])
    yaml = (tmp_path / "data.yaml").read_text()
    assert "names: [person, vehicle]" in yaml and "train: images/train" in yaml
    with pytest.raises(ValueError, match="--images"):
        write_dataset(str(tmp_path), images=0)
    with pytest.raises(ValueError, match="--seed"):
        write_dataset(str(tmp_path), images=4, seed=-1)


@pytest.mark.skipif(not _egl()[0], reason="needs MuJoCo offscreen rendering (EGL/OSMesa)")
def test_a_person_row_stands_beside_the_path_and_person_crops_centre_a_mannequin():
    from nova.detection.dataset import SceneSampler

    person = CLASSES.index("person")
    s = SceneSampler(7, views=4, people=(0, 1), row_prob=1.0)  # the row alone: no random mannequins
    try:
        labels = sorted(lab for lab, c in s.label_class.items() if c == person)
        assert len(labels) == 3
        # The three mannequins' bases (their primitives' mean x, y), in a straight row 1.0–1.6 m apart.
        xy = np.array([s.world.decoy_parts[lab - 2].centre[:, :2].mean(axis=0) for lab in labels])
        gaps = sorted(np.linalg.norm(xy[i] - xy[j]) for i in range(3) for j in range(i + 1, 3))
        assert 1.0 - 1e-6 <= gaps[0] <= 1.6 + 1e-6 and abs(gaps[2] - 2 * gaps[0]) < 1e-6
        traj = s.world.mission.trajectory
        path = np.array([traj.state(t).p_W[:2] for t in np.linspace(0.0, traj.duration_s, 2000)])
        assert min(float(np.min(np.hypot(*(path - p).T))) for p in xy) > 1.9
        rng = np.random.default_rng(1)
        centred = 0
        for i in range(4):
            v = s.view(i, 12.0)
            if v is None:
                continue
            full = label_boxes(v.seg, v.seg_alone, v.label_class)
            people = [lb for lb in full if lb.cls == person]
            if not people:
                continue
            (kind, _, labs, crop), _ = samples_of_view(v, rng, jitter=False, person_anchor_prob=1.0)
            x0, y0, cw, ch = crop
            # The crop is cut around a mannequin: one's box centre lies inside it.
            assert any(x0 <= lb.box[0] <= x0 + cw and y0 <= lb.box[1] <= y0 + ch for lb in people)
            assert any(lb.cls == person for lb in labs)
            centred += 1
        assert centred >= 1
    finally:
        s.close()


def test_writer_rejects_bad_people_settings(tmp_path):
    for kw, msg in (({"people": (3, 3)}, "--people"), ({"people": (-1, 2)}, "--people"),
                    ({"person_rows": 1.5}, "--person-rows"), ({"person_crops": -0.1}, "--person-crops")):
        with pytest.raises(ValueError, match=msg):
            write_dataset(str(tmp_path), images=4, seed=2, progress=False, **kw)
