"""The monocular relative-disparity network backend (nova.depth.OnnxRelativeDisparity) on small ONNX graphs built
here with known outputs; its bad inputs; the pipeline with a failing network; the --depth forms; and, where torch
and transformers are installed, a fixed-size Depth-Anything-V2 ViT-S export that equals the torch model."""

from __future__ import annotations

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")
from onnx import TensorProto, helper  # noqa: E402

from nova.config import NovaConfig  # noqa: E402
from nova.config.perception import DepthNetworkConfig  # noqa: E402
from nova.depth import OnnxRelativeDisparity, depth_network, with_depth  # noqa: E402
from nova.sensors import CameraFrame  # noqa: E402

H_IN, W_IN = 24, 32


def _graph(path, nodes, out_shape, in_shape=(1, 3, H_IN, W_IN), initializers=()):
    g = helper.make_graph(nodes, "g", [helper.make_tensor_value_info("x", TensorProto.FLOAT, list(in_shape))],
                          [helper.make_tensor_value_info("y", TensorProto.FLOAT, list(out_shape))],
                          initializer=list(initializers))
    model = helper.make_model(g, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, str(path))
    return str(path)


def _channel_mean(path, in_shape=(1, 3, H_IN, W_IN), out_shape=(1, 1, H_IN, W_IN)):
    """y = the mean over the colour channels of the normalised input: a 'disparity' that is the image's grey."""
    return _graph(path, [helper.make_node("ReduceMean", ["x"], ["y"], axes=[1], keepdims=1)], out_shape, in_shape)


def _frame(rgb):
    return CameraFrame(t=0.0, rgb=rgb, depth_m=np.ones(rgb.shape[:2], np.float32), sim_truth=None)


def test_the_output_is_the_networks_at_the_frames_size_and_monotone_with_it(tmp_path):
    net = OnnxRelativeDisparity(_channel_mean(tmp_path / "m.onnx"), mean=(0, 0, 0), std=(1, 1, 1))
    assert net.input_size == (W_IN, H_IN)
    flat = np.full((480, 640, 3), 51, np.uint8)
    out = net.relative_disparity(_frame(flat))
    assert out.shape == (480, 640) and out.dtype == np.float32
    np.testing.assert_allclose(out, 51 / 255, rtol=1e-6)
    # A left-to-right ramp stays a ramp (the resize to the input and back keeps the order).
    ramp = np.repeat(np.repeat(np.linspace(0, 255, 640).astype(np.uint8)[None, :, None], 480, 0), 3, 2)
    row = net.relative_disparity(_frame(ramp))[240]
    assert np.all(np.diff(row) >= -1e-6) and row[-1] - row[0] > 0.9
    # The normalisation is (RGB / 255 − mean) / std per channel.
    norm = OnnxRelativeDisparity(_channel_mean(tmp_path / "m.onnx"), mean=(0.2, 0.2, 0.2), std=(0.5, 0.5, 0.5))
    np.testing.assert_allclose(norm.relative_disparity(_frame(flat)), (0.2 - 0.2) / 0.5, atol=1e-6)
    # [1, H, W] outputs are read too.
    squeezed = _graph(tmp_path / "s.onnx", [helper.make_node("ReduceMean", ["x"], ["y"], axes=[1], keepdims=0)],
                      (1, H_IN, W_IN))
    np.testing.assert_allclose(OnnxRelativeDisparity(squeezed, mean=(0, 0, 0), std=(1, 1, 1))
                               .relative_disparity(_frame(flat)), 51 / 255, rtol=1e-6)


def test_bad_models_and_bad_frames_get_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        OnnxRelativeDisparity(tmp_path / "none.onnx")
    (tmp_path / "junk.onnx").write_bytes(b"not a model")
    with pytest.raises(ValueError, match="not a loadable ONNX model"):
        OnnxRelativeDisparity(tmp_path / "junk.onnx")
    with pytest.raises(TypeError, match="model_path must be a path"):
        OnnxRelativeDisparity(3)
    dynamic = _channel_mean(tmp_path / "d.onnx", in_shape=(1, 3, "h", "w"), out_shape=(1, 1, "h", "w"))
    with pytest.raises(ValueError, match="fixed input shape .*export one fixed size"):
        OnnxRelativeDisparity(dynamic)
    two = _graph(tmp_path / "two.onnx", [helper.make_node("Slice", ["x", "s", "e", "a"], ["y"])],
                 (1, 2, H_IN, W_IN), initializers=[helper.make_tensor(n, TensorProto.INT64, [1], [v])
                                                   for n, v in (("s", 0), ("e", 2), ("a", 1))])
    with pytest.raises(ValueError, match=r"expected a relative-disparity output \[1, H, W\] or \[1, 1, H, W\]"):
        OnnxRelativeDisparity(two)
    for kwargs, message in (({"mean": (0, 0)}, "mean must be 3 finite numbers"),
                            ({"std": (1, 0, 1)}, "std must be > 0"),
                            ({"threads": 0}, "threads must be an int")):
        with pytest.raises(ValueError, match=message):
            OnnxRelativeDisparity(_channel_mean(tmp_path / "m.onnx"), **kwargs)
    net = OnnxRelativeDisparity(_channel_mean(tmp_path / "m.onnx"))
    with pytest.raises(ValueError, match="needs frame.rgb"):
        net.relative_disparity(CameraFrame(t=0.0, rgb=None, depth_m=np.ones((4, 4), np.float32), sim_truth=None))
    with pytest.raises(TypeError, match="uint8"):
        net.infer(np.zeros((8, 8, 3), np.float32))
    with pytest.raises(ValueError, match=r"shape \(H, W, 3\)"):
        net.infer(np.zeros((8, 8), np.uint8))
    # A network whose output is not finite (here: the square root of negative values) is refused, not passed on.
    nan = _graph(tmp_path / "nan.onnx", [helper.make_node("ReduceMean", ["x"], ["m"], axes=[1], keepdims=1),
                                         helper.make_node("Sqrt", ["m"], ["y"])], (1, 1, H_IN, W_IN))
    with pytest.raises(ValueError, match="non-finite"):
        OnnxRelativeDisparity(nan, mean=(1, 1, 1), std=(1, 1, 1)).relative_disparity(
            _frame(np.zeros((48, 64, 3), np.uint8)))


def test_the_configuration_and_the_depth_argument(tmp_path):
    assert NovaConfig().perception.depth_network.backend == "simulated"
    with pytest.raises(ValueError, match="model_path is for backend 'onnx'"):
        DepthNetworkConfig(model_path="x.onnx")
    with pytest.raises(ValueError, match="std finite and > 0"):
        DepthNetworkConfig(std=[1.0, 0.0, 1.0])
    cfg = with_depth(NovaConfig(), f"onnx:{_channel_mean(tmp_path / 'm.onnx')}")
    assert isinstance(depth_network(cfg.perception.depth_network), OnnxRelativeDisparity)
    assert depth_network(with_depth(cfg, "none").perception.depth_network) is None
    with pytest.raises(ValueError, match="built by the simulator"):
        depth_network(NovaConfig().perception.depth_network)
    assert with_depth(NovaConfig(), "onnx").perception.depth_network.model_path is None  # the shipped network
    for bad in ("onnx:", "dav2", "none:x"):
        with pytest.raises(ValueError, match="--depth must be simulated, none, onnx or onnx:PATH"):
            with_depth(NovaConfig(), bad)


@pytest.mark.parametrize("args, message", [(["--depth", "onnx:x.onnx", "--fast"], "renders no RGB"),
                                           (["--depth", "mono"], "--depth must be simulated, none, onnx or onnx:PATH")])
def test_nova_sim_refuses_a_depth_network_it_cannot_fly(args, message, capsys, tmp_path):
    from nova.cli import main

    assert main(["sim", "--scenario", "urban-maze", "--duration", "1", "--out", str(tmp_path), *args]) == 2
    assert message in capsys.readouterr().err


class _Raising:
    def relative_disparity(self, frame):
        raise RuntimeError("the network's session died")


class _WrongShape:
    def relative_disparity(self, frame):
        return np.ones((10, 10), np.float32)


@pytest.mark.parametrize("mono, reason", [(_Raising(), "RuntimeError: the network's session died"),
                                          (_WrongShape(), "its disparity has shape (10, 10)")])
def test_a_failing_depth_network_leaves_the_stereo_depth_counted_and_logged_once(mono, reason, caplog):
    from test_pipeline import CFG, FakeDetector, FakeWorld, fake_pipeline
    from nova.pipeline import PipelineSettings

    pl = fake_pipeline(CFG, FakeDetector(), mono, PipelineSettings(seed_frames=1))
    world, q = FakeWorld(), np.array([1.0, 0, 0, 0])
    for k in range(3):
        pl.on_attitude(k / 30, q)
        frame = world.observe(k / 30, np.array([-8.0, 0.0, 1.0]), q)
        seen = pl.perceive(frame)
        assert seen.relative_disparity is None and seen.completed_depth_m is frame.depth_m
        assert reason in seen.depth_network_error
        pl.integrate(seen)
    assert pl.acquired and pl.counters["depth_network_errors"] == 3
    assert sum("depth network failed" in r.getMessage() for r in caplog.records) == 1


def test_a_rendered_flight_completes_its_depth_with_an_onnx_network(tmp_path):
    """nova sim --depth onnx:FILE renders RGB and runs the network on every frame (the grey-level graph above: no
    depth knowledge, so only the plumbing is checked)."""
    pytest.importorskip("mujoco")
    from nova.sim.config import SimConfig
    from nova.sim.runner import make_mission_world, run_mission

    config = with_depth(NovaConfig(), f"onnx:{_channel_mean(tmp_path / 'm.onnx')}")
    world, config = make_mission_world("urban-maze", seed=0, render=True, config=config, render_rgb=True)
    result = run_mission(world, seed=0, duration_s=1.0, config=config, sim=SimConfig())
    assert result.counters["frames"] > 20 and result.counters["depth_network_errors"] == 0


def test_a_fixed_size_depth_anything_v2_export_equals_the_torch_model(tmp_path):
    pytest.importorskip("torch", reason="torch is a training-only extra")
    pytest.importorskip("transformers", reason="transformers builds Depth-Anything-V2's architecture")
    from nova.depth.export import export_depth_anything_v2, parse_size

    size = parse_size("56x70")
    check = export_depth_anything_v2(str(tmp_path / "dav2.onnx"), size)
    assert check["shape"] == [1, *size] and check["max_rel_diff"] < 1e-3
    net = OnnxRelativeDisparity(tmp_path / "dav2.onnx")
    assert net.input_size == (70, 56)
    rgb = (np.random.default_rng(0).random((480, 640, 3)) * 255).astype(np.uint8)
    out = net.relative_disparity(_frame(rgb))
    assert out.shape == (480, 640) and np.all(np.isfinite(out))
    for bad in ("56x71", "56", "0x14"):
        with pytest.raises(ValueError, match="size"):
            parse_size(bad)


def test_nova_bench_depth_times_a_network_per_frame(tmp_path, capsys):
    from nova.bench import discover
    from nova.cli import main

    assert "depth" in discover()
    assert main(["bench", "depth", "--model", _channel_mean(tmp_path / "m.onnx"), "--frames", "3", "--json"]) == 0
    import json

    out = json.loads(capsys.readouterr().out)
    assert out["input_wh"] == [W_IN, H_IN] and out["frames"] == 3 and 0 < out["median_ms"] <= out["p99_ms"]
    assert main(["bench", "depth", "--model", str(tmp_path / "none.onnx")]) == 2


def test_nova_depth_export_needs_torch_or_writes_a_checked_file(tmp_path, capsys):
    from nova.cli import main

    code = main(["depth", "export-dav2", "--out", str(tmp_path / "d.onnx"), "--size", "28x42"])
    try:
        import torch  # noqa: F401
        import transformers  # noqa: F401
    except ImportError:
        assert code == 2 and "needs torch and transformers" in capsys.readouterr().err
        return
    assert code == 0 and (tmp_path / "d.onnx").is_file()


def test_the_depth_data_set_is_rgb_and_the_true_disparity_at_the_networks_size(tmp_path):
    pytest.importorskip("mujoco")
    import cv2

    from nova.depth.dataset import INPUT_SIZE, block_disparity, write_depth_dataset

    z = np.full((480, 640), np.inf, np.float32)
    z[:240] = 2.0  # the top half 2 m away, the bottom half sky
    d = block_disparity(z)
    assert d.shape == (INPUT_SIZE[1], INPUT_SIZE[0]) and d[0, 0] == pytest.approx(0.5) and d[-1, -1] == 0.0
    with pytest.raises(ValueError, match="not a multiple"):
        block_disparity(np.ones((100, 100), np.float32))
    counts = write_depth_dataset(str(tmp_path), images=3, seed=0, progress=False)
    assert sum(counts.values()) == 3
    stems = sorted(p.stem for p in (tmp_path / "train").glob("*.png"))
    assert len(stems) == 3
    img = cv2.imread(str(tmp_path / "train" / f"{stems[0]}.png"))
    disp = np.load(tmp_path / "train" / f"{stems[0]}.npy")
    assert img.shape == (120, 160, 3) and disp.shape == (120, 160) and disp.dtype == np.float16
    assert np.all(disp >= 0) and disp.max() > 0.02  # something within 50 m


def test_a_short_training_exports_a_network_the_backend_reads(tmp_path):
    pytest.importorskip("torch", reason="torch is a training-only extra")
    pytest.importorskip("mujoco")
    from nova.depth.dataset import write_depth_dataset
    from nova.depth.train import DepthTrainSettings, train_depth

    write_depth_dataset(str(tmp_path / "data"), images=4, seed=0, progress=False)
    out = train_depth(str(tmp_path / "data"), str(tmp_path / "d.onnx"), DepthTrainSettings(epochs=2, batch=2),
                      progress=False)
    assert out["iters"] == 4 and out["params"] < 100_000
    net = OnnxRelativeDisparity(tmp_path / "d.onnx")
    assert net.input_size == (160, 120)
    rel = net.relative_disparity(_frame(np.zeros((480, 640, 3), np.uint8)))
    assert rel.shape == (480, 640) and np.all(rel >= 0)  # softplus: a disparity is never negative


def test_the_shipped_network_is_monotone_with_the_true_disparity_on_rendered_views():
    """16 fixed held-out views (scene seeds never in a data set): the median Spearman ρ of NOVA's network against
    the true disparity 1/z was 0.912 when it shipped (0.921 over `nova depth eval`'s 120 views; the issue's goal is
    0.9); 0.88 leaves room for another machine's renderer."""
    pytest.importorskip("mujoco")
    from nova.depth.evaluate import EVAL_DEPTH_SEED_BASE, _spearman
    from nova.detection.dataset import iter_views
    from nova.models import DEFAULT_DEPTH

    net = OnnxRelativeDisparity(DEFAULT_DEPTH)
    assert net.input_size == (160, 120)
    views = iter_views(lambda j: EVAL_DEPTH_SEED_BASE + 7000 + j, lambda k: 4.0 + 2.0 * (k % 8), depth=True)
    rho = []
    for _, _, v in views:
        rel = net.relative_disparity(CameraFrame(t=0.0, rgb=v.rgb, depth_m=v.stereo_m, sim_truth=None))
        disparity = np.where(np.isfinite(v.depth_m), 1.0 / np.maximum(v.depth_m, 1e-3), 0.0)
        pick = np.arange(0, disparity.size, 37)
        rho.append(_spearman(rel.ravel()[pick], disparity.ravel()[pick]))
        if len(rho) == 16:
            break
    views.close()
    assert np.median(rho) >= 0.88


def test_the_completion_loss_is_zero_when_the_truth_is_a_quadratic_of_the_prediction_and_not_for_noise():
    torch = pytest.importorskip("torch", reason="torch is a training-only extra")
    from nova.depth.train import completion_loss

    g = torch.Generator().manual_seed(0)
    d = torch.rand(2, 1, 12, 16, generator=g) * 0.5 + 0.06
    # The fit recovers an affine prediction and d = p² (what the completion's quadratic holds) up to its small ridge
    # term (1e-4 on the normalised normal equations): far below noise's 0.1.
    assert float(completion_loss(3.0 * d + 1.0, d)) < 1e-3
    assert float(completion_loss(d.sqrt(), d)) < 1e-3
    noise = torch.rand(2, 1, 12, 16, generator=g, requires_grad=True)
    loss = completion_loss(noise, d)
    loss.backward()
    assert float(loss) > 0.1 and float(noise.grad.abs().sum()) > 0
