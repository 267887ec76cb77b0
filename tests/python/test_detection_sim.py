"""The simulated detector: sees only the zoom crop, misses small targets more, labels decoys like the target."""

import numpy as np
import pytest

from nova.detection import Detection, Detector, SimulatedDetector
from nova.sensors import CameraFrame, SimTruth

H, W = 480, 640


def frame_with(boxes, illumination=1.0):
    """A frame whose segmentation holds rectangles {label: (x0, y0, x1, y1)} (half-open pixel bounds)."""
    seg = np.zeros((H, W), np.int32)
    for label, (x0, y0, x1, y1) in boxes.items():
        seg[y0:y1, x0:x1] = label
    depth = np.full((H, W), 8.0, np.float32)
    return CameraFrame(0.0, None, depth.copy(), SimTruth(depth, seg, illumination))


def detection_rate(det, frame, crop, n=200):
    return np.mean([len(det.detect(frame, crop)) > 0 for _ in range(n)])


def test_is_a_detector_and_finds_the_target_box_in_full_image_pixels():
    det = SimulatedDetector(seed=1)
    assert isinstance(det, Detector) and det.input_size == (320, 256)
    f = frame_with({1: (300, 200, 340, 290)})
    crop = (240, 150, 160, 200)
    boxes = []
    for _ in range(50):
        out = det.detect(f, crop)
        assert all(isinstance(d, Detection) and d.label == "person" for d in out)
        boxes += [d.box for d in out]
    b = np.median(np.array(boxes), axis=0)
    assert b == pytest.approx((320.0, 245.0, 40.0, 90.0), abs=1.5)
    assert np.std(np.array(boxes)[:, 0]) > 0.1  # pixel noise is there


def test_sees_only_the_crop():
    det = SimulatedDetector(seed=2)
    f = frame_with({1: (500, 100, 560, 250)})
    assert detection_rate(det, f, (0, 0, 300, 300), n=50) == 0.0
    assert detection_rate(det, f, (400, 50, 240, 300), n=50) > 0.9
    # Partly inside: the box covers only the visible part and confidence drops for the truncation.
    out = [d for _ in range(30) for d in det.detect(f, (400, 50, 130, 300))]
    assert out and max(d.box[0] + d.box[2] / 2 for d in out) < 535
    full = [d for _ in range(30) for d in det.detect(f, (400, 50, 240, 300))]
    assert np.mean([d.confidence for d in out]) < np.mean([d.confidence for d in full])


def test_miss_rate_grows_as_the_target_shrinks_at_detector_scale():
    det = SimulatedDetector(seed=3)
    rates = []
    for h in (60, 30, 22, 16, 10):
        f = frame_with({1: (320, 100, 320 + max(h // 2, 1), 100 + h)})
        rates.append(detection_rate(det, f, (0, 0, W, H)))  # full frame: 480 px → 256 input px
    assert rates[0] > 0.95 and rates[-1] < 0.25
    assert all(a >= b - 0.05 for a, b in zip(rates, rates[1:]))
    # Zooming in (a tighter crop) makes the same small target large at input scale: found again.
    f = frame_with({1: (320, 100, 326, 112)})
    assert detection_rate(det, f, (0, 0, W, H)) < 0.45
    assert detection_rate(det, f, (283, 74, 80, 64)) > 0.9


def test_darkness_raises_the_miss_rate_and_lowers_confidence():
    det = SimulatedDetector(seed=4)
    box = {1: (300, 200, 340, 290)}
    lit, dark = frame_with(box, 1.0), frame_with(box, 0.1)
    assert detection_rate(det, dark, (0, 0, W, H)) < detection_rate(det, lit, (0, 0, W, H)) - 0.1
    c_lit = np.mean([d.confidence for _ in range(50) for d in det.detect(lit, (0, 0, W, H))])
    c_dark = np.mean([d.confidence for _ in range(50) for d in det.detect(dark, (0, 0, W, H))])
    assert c_dark < c_lit


def test_decoys_look_like_targets():
    det = SimulatedDetector(seed=5)
    f = frame_with({1: (100, 200, 140, 290), 2: (400, 200, 440, 290)})
    out = [d for _ in range(20) for d in det.detect(f, (0, 0, W, H))]
    left = [d for d in out if d.box[0] < 320]
    right = [d for d in out if d.box[0] > 320]
    assert left and right and {d.label for d in out} == {"person"}


def test_bad_crops_and_frames_are_rejected():
    det = SimulatedDetector()
    f = frame_with({1: (300, 200, 340, 290)})
    with pytest.raises(ValueError, match="outside the 640×480 image"):
        det.detect(f, (700, 10, 20, 20))
    with pytest.raises(ValueError, match="w ≥ 1"):
        det.detect(f, (10, 10, 0, 20))
    with pytest.raises(ValueError, match="4 values"):
        det.detect(f, (10, 10, 20))
    with pytest.raises(ValueError, match="finite"):
        det.detect(f, (np.nan, 10, 20, 20))
    with pytest.raises(ValueError, match="sim_truth"):
        det.detect(CameraFrame(0.0, None, f.depth_m), (0, 0, 10, 10))
    # A crop sticking out of the image is clipped, not an error.
    assert det.detect(f, (-100, -100, 900, 900)) is not None


def test_in_a_simulated_world_the_target_is_detected_from_the_follow_pose():
    from nova.sim.world import make_world

    w = make_world("elevated-tracking", 0, render=False)
    det = SimulatedDetector(seed=6)
    p, yaw = w.drone_start()
    f = w.observe(0.0, p + np.array([0, 0, 1.0]), np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]))
    ys, xs = np.nonzero(f.sim_truth.seg == 1)
    crop = (int(xs.min()) - 40, int(ys.min()) - 40, int(np.ptp(xs)) + 80, int(np.ptp(ys)) + 80)
    hits = [d for _ in range(20) for d in det.detect(f, crop)]
    assert len(hits) >= 18
    assert np.median([d.box[0] for d in hits]) == pytest.approx(0.5 * (xs.min() + xs.max()), abs=2.0)


from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(deadline=None, max_examples=60)
@given(x0=st.integers(-700, 700), y0=st.integers(-500, 500), w=st.integers(1, 900), h=st.integers(1, 700))
def test_any_crop_gives_boxes_inside_it_or_a_clear_error(x0, y0, w, h):
    det = SimulatedDetector(seed=7)
    f = frame_with({1: (300, 200, 340, 290), 2: (500, 50, 520, 100)})
    try:
        out = det.detect(f, (x0, y0, w, h))
    except ValueError as exc:
        assert "outside" in str(exc)
        assert x0 + w <= 0 or y0 + h <= 0 or x0 >= W or y0 >= H
        return
    xa, ya = max(x0, 0), max(y0, 0)
    xb, yb = min(x0 + w, W), min(y0 + h, H)
    for d in out:
        cx, cy, bw, bh = d.box
        assert np.isfinite(d.box).all() and 0 < d.confidence <= 1 and bw > 0 and bh > 0
        assert xa - 0.2 * bw - 3 <= cx <= xb + 0.2 * bw + 3 and ya - 0.2 * bh - 3 <= cy <= yb + 0.2 * bh + 3
