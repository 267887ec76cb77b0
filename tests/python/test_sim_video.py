"""The optional onboard-view video (issue 6): crop and boxes drawn where the pipeline had them."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

PIL = pytest.importorskip("PIL")

from nova.sim.video import OnboardVideo  # noqa: E402


def _frame(t, rgb=None):
    depth = np.full((480, 640), 8.0, np.float32)
    depth[:, :100] = 0.0  # a hole
    return SimpleNamespace(t=t, rgb=rgb, depth_m=depth)


def _report(t, chosen=True):
    det = SimpleNamespace(box=(320.0, 240.0, 40.0, 100.0), confidence=0.9)  # centre format
    return SimpleNamespace(t=t, crop=(200, 140, 240, 192), detections=[det], chosen=det if chosen else None,
                           reason="updated" if chosen else "no detection", depth_m=8.0 if chosen else None)


def test_video_draws_crop_and_boxes_and_keeps_every_nth_frame(tmp_path):
    from PIL import Image

    v = OnboardVideo(tmp_path / "v.gif", every=2, scale=1.0)
    for i in range(6):
        v.add(_frame(i / 30.0), _report(i / 30.0, chosen=i != 2))
    assert len(v) == 3
    path = v.save()
    im = Image.open(path)
    assert im.n_frames == 3 and im.size == (640, 480)
    a = np.asarray(im.convert("RGB")).astype(int)
    # the chosen box's left edge (cx − w/2 = 300) is green, the crop's top-left corner yellow
    assert a[240, 300, 1] > 180 and a[240, 300, 0] < 100
    assert a[140, 200, 0] > 200 and a[140, 200, 1] > 160 and a[140, 200, 2] < 80
    # depth shown as grey, the hole black
    assert a[400, 50].max() == 0 and a[400, 500].min() > 40


def test_video_rejects_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="gif"):
        OnboardVideo(tmp_path / "v.mp4")
    with pytest.raises(ValueError, match="every"):
        OnboardVideo(tmp_path / "v.gif", every=0)
    with pytest.raises(ValueError, match="scale"):
        OnboardVideo(tmp_path / "v.gif", scale=2.0)
    assert OnboardVideo(tmp_path / "v.gif").save() is None  # nothing added, nothing written


def test_sim_cli_writes_the_video(tmp_path):
    pytest.importorskip("nova.sim.world")
    from nova.cli import main

    assert main(["sim", "--scenario", "building-transition", "--fast", "--duration", "1.0", "--out",
                 str(tmp_path), "--no-plots", "--no-progress", "--video"]) == 0
    from PIL import Image

    assert Image.open(tmp_path / "onboard.gif").n_frames >= 5
