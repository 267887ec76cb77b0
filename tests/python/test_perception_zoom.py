"""Adaptive zoom window: the state machine and the box maps crop ↔ image ↔ detector input."""

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from nova.config import NovaConfig
from nova.perception import AdaptiveZoom, crop_to_image, image_to_crop

W, H = 640, 480

boxes = st.tuples(st.floats(0, W), st.floats(0, H), st.floats(1, 400), st.floats(1, 300))


def inside(crop):
    x0, y0, w, h = crop
    return 0 <= x0 and 0 <= y0 and w > 0 and h > 0 and x0 + w <= W and y0 + h <= H


@settings(max_examples=200, deadline=None)
@given(box=boxes, alpha=st.floats(1.1, 5.0), grow=st.floats(1.1, 3.0))
def test_crop_after_a_hit(box, alpha, grow):
    z = AdaptiveZoom(W, H, 320, 256, alpha=alpha, grow_factor=grow)
    assert z.window() == (0, 0, W, H)  # nothing seen yet: the full frame
    z.update(box)
    crop = z.window()
    assert inside(crop)
    x0, y0, w, h = crop
    # Detector aspect 320:256 up to rounding, unless shrunk to a full side.
    assert abs(w / h - 1.25) < 2.0 / min(w, h) or w == W or h == H
    cx, cy, bw, bh = box
    # The crop holds the enlarged box where the image allows.
    if alpha * bw <= w and alpha * bh <= h and w < W and h < H:
        assert x0 <= max(0.0, cx - alpha * bw / 2) + 1 and x0 + w >= min(W, cx + alpha * bw / 2) - 1
        assert y0 <= max(0.0, cy - alpha * bh / 2) + 1 and y0 + h >= min(H, cy + alpha * bh / 2) - 1


@settings(max_examples=100, deadline=None)
@given(box=boxes, grow=st.floats(1.1, 3.0))
def test_misses_grow_the_crop_until_the_full_frame(box, grow):
    z = AdaptiveZoom(W, H, alpha=2.0, grow_factor=grow)
    z.update(box)
    sizes = [z.window()]
    for _ in range(60):
        z.update(None)
        sizes.append(z.window())
        assert inside(sizes[-1])
        if z.full_frame:
            break
    assert z.full_frame and z.window() == (0, 0, W, H)
    areas = [w * h for _, _, w, h in sizes]
    assert all(b >= a for a, b in zip(areas, areas[1:]))
    z.update(box)  # a hit frames the new detection again
    assert z.misses == 0 and z.window() == sizes[0]


def test_small_box_is_framed_at_detector_aspect():
    z = AdaptiveZoom(W, H, 320, 256, alpha=2.0, grow_factor=1.5)
    z.update((300.0, 200.0, 40.0, 80.0))
    x0, y0, w, h = z.window()
    assert (w, h) == (200, 160)  # h = 2·80, w = 1.25·h
    assert (x0, y0) == (200, 120)
    z.update(None)
    assert z.window()[2:] == (300, 240)
    z.update(None)
    assert z.window()[2:] == (450, 360)
    z.update(None)
    assert z.window() == (0, 0, W, H)  # 675 > 640: the full frame


def test_crop_is_shifted_inside_then_shrunk():
    z = AdaptiveZoom(W, H, 320, 256, alpha=2.0)
    z.update((630.0, 10.0, 60.0, 40.0))
    x0, y0, w, h = z.window()
    assert x0 + w == W and y0 == 0 and (w, h) == (120, 96)  # 2·(60, 40), height raised to the 1.25 aspect
    z.update((320.0, 240.0, 600.0, 400.0))  # enlarged box bigger than the image: shrink keeping the aspect
    x0, y0, w, h = z.window()
    assert h == H and w == 600 and x0 == 20


@settings(max_examples=100, deadline=None)
@given(box=boxes, det=st.tuples(st.floats(0, 320), st.floats(0, 256), st.floats(1, 320), st.floats(1, 256)))
def test_maps_round_trip(box, det):
    z = AdaptiveZoom(W, H)
    z.update(box)
    crop = z.window()
    img = z.input_to_image(det, crop)
    back = z.image_to_input(img, crop)
    assert back == pytest.approx(det, rel=1e-9, abs=1e-9)
    assert image_to_crop(crop_to_image(det, crop), crop) == pytest.approx(det)
    sx, sy = z.input_scale(crop)
    assert img[2] == pytest.approx(det[2] / sx) and img[0] == pytest.approx(crop[0] + det[0] / sx)


def test_from_config_and_errors():
    cfg = NovaConfig()
    z = AdaptiveZoom.from_config(cfg.perception, cfg.camera)
    assert (z.input_width, z.input_height, z.alpha, z.grow_factor) == (320, 256, 2.0, 1.5)
    with pytest.raises(ValueError):
        AdaptiveZoom(W, H, alpha=1.0)
    with pytest.raises(ValueError):
        AdaptiveZoom(W, H, grow_factor=0.5)
    with pytest.raises(TypeError):
        AdaptiveZoom(640.0, H)
    with pytest.raises(ValueError):
        AdaptiveZoom(0, H)
    z = AdaptiveZoom(W, H)
    with pytest.raises(ValueError):
        z.update((1.0, 2.0, float("nan"), 3.0))
    with pytest.raises(ValueError):
        z.update((1.0, 2.0, -4.0, 3.0))
    with pytest.raises(TypeError):
        z.update("box")
    assert z.window() == (0, 0, W, H)  # a rejected update leaves the state alone
