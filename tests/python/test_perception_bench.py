"""`nova bench kernels --json` runs and prints the documented shape (timing goals live in its output, not here)."""

import json

from nova import cli


def test_bench_kernels_json_shape(capsys):
    assert cli.main(["bench", "kernels", "--json", "--repeats", "3", "--numpy-repeats", "1"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out) == {"histogram_depth", "depth_completion", "collision_points"}
    for kernel in out.values():
        assert set(kernel) == {"native_us", "numpy_us"}
        assert kernel["native_us"] > 0 and kernel["numpy_us"] > 0


def test_bench_scene_is_scene_like():
    from nova.bench.kernels import HEIGHT, TARGET_BOX, WIDTH, scene

    stereo, rel, true = scene(0)
    assert stereo.shape == rel.shape == (HEIGHT, WIDTH) and stereo.dtype.name == "float32"
    assert 0.03 < (stereo == 0).mean() < 0.08          # holes
    assert TARGET_BOX[2:] == (120.0, 240.0)
