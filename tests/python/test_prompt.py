"""The prompt (nova.pipeline.prompt): the first box by the configured rule, seeding that continues it, the re-prompt
of a long-stale track by position and size, the prompt's own detector, the ``--prompt`` forms and the checks.

The pipeline tests use test_pipeline's analytic world and fakes (no rendering, no native modules)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nova.config import NovaConfig
from nova.config.perception import PromptConfig
from nova.detection.factory import prompt_backend, prompt_detector, with_prompt
from nova.pipeline import PipelineSettings
from nova.pipeline.messages import NOT_CUT, Candidate
from nova.pipeline.prompt import Prompter
from nova.sim.runner import frame_identity

from test_pipeline import CFG, Det, FakeDetector, FakeMono, FakeWorld, fake_pipeline

LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
TARGET, DECOY = 1, 2


class LabelledDetector(FakeDetector):
    """Boxes of the labelled segments in the crop with a confidence per label (``confidence(t) -> {label: c}``),
    none while ``blind[0] <= t < blind[1]``; ``calls`` holds (t, crop) of every call."""

    def __init__(self, confidence, blind=None):
        super().__init__()
        self.confidence, self.blind = confidence, blind

    def detect(self, frame, crop):
        self.calls.append((frame.t, tuple(crop)))
        if self.blind is not None and self.blind[0] <= frame.t < self.blind[1]:
            return []
        x0, y0, w, h = crop
        seg = frame.sim_truth.seg[y0:y0 + h, x0:x0 + w]
        conf = self.confidence(frame.t)
        out = []
        for label in np.unique(seg[seg > 0]):
            ys, xs = np.nonzero(seg == label)
            bx0, bx1, by0, by1 = xs.min() + x0, xs.max() + x0 + 1, ys.min() + y0, ys.max() + y0 + 1
            out.append(Det(((bx0 + bx1) / 2, (by0 + by1) / 2, bx1 - bx0, by1 - by0), conf[int(label)]))
        return out


def _fly(pl, world, p_W, t_end, dt=1 / 30):
    """Frames from a drone standing at p_W (level) until t_end: [(t, report, identity of the chosen box)]."""
    out = []
    for k in range(int(round(t_end / dt))):
        t = k * dt
        pl.on_attitude(t, LEVEL)
        frame = world.observe(t, np.asarray(p_W, dtype=float), LEVEL)
        rep = pl.on_frame(frame)
        out.append((t, rep, frame_identity(frame, rep.chosen.box) if rep.chosen is not None else None))
    return out


def _candidate(box, confidence, p_T=(0.0, 0.0, 0.0)):
    return Candidate(Det(box, confidence), 8.0, np.asarray(p_T, dtype=float), NOT_CUT)


# ---------------------------------------------------------------------------------------------- the rule alone


def test_the_first_box_is_the_most_confident_the_index_th_or_the_smallest_holding_the_pixel():
    big = _candidate((300, 240, 200, 200), 0.5)
    best = _candidate((100, 100, 40, 80), 0.9)
    small = _candidate((320, 250, 40, 60), 0.7)  # inside big
    cands = [big, best, small]
    assert Prompter(PromptConfig()).first(cands) is best
    assert [Prompter(PromptConfig(choose="index", index=k)).first(cands) for k in range(4)] == \
        [best, small, big, None]
    assert Prompter(PromptConfig(choose="pixel", pixel=[325, 255])).first(cands) is small
    assert Prompter(PromptConfig(choose="pixel", pixel=[250, 160])).first(cands) is big
    assert Prompter(PromptConfig(choose="pixel", pixel=[600, 20])).first(cands) is None
    assert Prompter(PromptConfig()).first([]) is None


def test_the_reprompt_scores_inside_the_gate_by_position_and_size():
    prompter = Prompter(PromptConfig())
    size = lambda c: (c.detection.box[2] / 100, c.detection.box[3] / 100)  # noqa: E731 - metres from the box
    near_wrong_size = _candidate((0, 0, 60, 180), 0.9, (3.0, 0.0, 0.0))
    far_right_size = _candidate((0, 0, 120, 160), 0.6, (6.0, 0.0, 0.0))
    outside = _candidate((0, 0, 120, 160), 0.9, (16.0, 0.0, 0.0))
    cands = [near_wrong_size, far_right_size, outside]
    target = np.array([1.2, 1.6])
    assert prompter.reprompted(cands, np.zeros(3), 15.0, target, size, sigma_p_m=8.0) is far_right_size
    # Without a tracked size the distance decides; nothing outside the gate, ever.
    assert prompter.reprompted(cands, np.zeros(3), 15.0, None, size, sigma_p_m=8.0) is near_wrong_size
    assert prompter.reprompted([outside], np.zeros(3), 15.0, target, size, sigma_p_m=8.0) is None
    assert prompter.wants_reprompt(True, 2.0) and not prompter.wants_reprompt(True, 1.9)
    assert not prompter.wants_reprompt(False, 5.0)
    assert not Prompter(PromptConfig(reprompt_after_s=None)).wants_reprompt(True, 100.0)


@pytest.mark.parametrize("kwargs, message", [
    ({"choose": "pixel"}, "needs prompt.pixel"),
    ({"choose": "pixel", "pixel": [1.0]}, "needs prompt.pixel"),
    ({"choose": "pixel", "pixel": [float("nan"), 2.0]}, "needs prompt.pixel"),
    ({"pixel": [1.0, 2.0]}, "prompt.pixel is for choose 'pixel'"),
    ({"model_path": "x.onnx"}, "model_path is for backend 'onnx'"),
    ({"index": -1}, "greater than or equal to 0"),
    ({"reprompt_after_s": 0.0}, "greater than 0"),
])
def test_the_prompt_section_refuses_what_it_cannot_do(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PromptConfig(**kwargs)


def test_the_prompt_argument_sets_the_rule_and_names_its_forms():
    cfg = NovaConfig()
    assert with_prompt(cfg, None) is cfg
    assert with_prompt(cfg, "index:2").perception.prompt.index == 2
    p = with_prompt(cfg, "pixel:320.5,240").perception.prompt
    assert (p.choose, p.pixel) == ("pixel", [320.5, 240.0])
    assert with_prompt(with_prompt(cfg, "pixel:1,2"), "most-confident").perception.prompt.choose == "most_confident"
    for bad in ("nearest", "index:", "index:x", "index:-1", "pixel:1", "pixel:a,b", "pixel:nan,1", "most-confident:1"):
        with pytest.raises(ValueError, match="--prompt must be most-confident, index:K or pixel:X,Y"):
            with_prompt(cfg, bad)


def test_the_prompt_detector_is_the_crop_detector_unless_the_shipped_network_flies(tmp_path):
    cfg = NovaConfig()
    assert prompt_backend(cfg) == "detector" and prompt_detector(cfg) is None
    onnx = cfg.updated({"perception": {"detector": {"backend": "onnx"}}})
    assert prompt_backend(onnx) == "onnx"
    twin = prompt_detector(onnx)
    assert twin.input_size == (640, 480)  # the shipped 640×480 twin, on the whole frame
    # A user's own crop model: its own file on the whole frame, unless a prompt model is named.
    own = onnx.updated({"perception": {"detector": {"model_path": str(tmp_path / "mine.onnx")}}})
    assert prompt_backend(own) == "detector"
    missing = onnx.updated({"perception": {"prompt": {"backend": "onnx", "model_path": str(tmp_path / "no.onnx")}}})
    with pytest.raises(ValueError, match="perception.prompt.model_path .* is not a file"):
        prompt_detector(missing)


# ------------------------------------------------------------------------------------------- in the pipeline


def _side_by_side(prompt=None, confidence=None, seed_frames=2):
    """The target at the origin and a decoy of the same look 4 m to its right; the drone 9 m behind."""
    world = FakeWorld(speed=0.0, decoys=[(0.0, -4.0, 0.9)])
    cfg = CFG if prompt is None else with_prompt(CFG, prompt)
    det = LabelledDetector(confidence or (lambda t: {TARGET: 0.9, DECOY: 0.6}))
    pl = fake_pipeline(cfg, det, FakeMono(), PipelineSettings(seed_frames=seed_frames))
    return _fly(pl, world, (-9.0, -2.0, 1.0), 1.0), pl


@pytest.mark.parametrize("prompt, identity", [(None, TARGET), ("index:1", DECOY), ("index:0", TARGET)])
def test_the_pipeline_acquires_the_box_the_rule_chooses_and_keeps_it(prompt, identity):
    frames, pl = _side_by_side(prompt)
    assert pl.acquired
    assert {ident for _, rep, ident in frames if rep.accepted} == {identity}


def test_the_pipeline_honours_a_users_pixel():
    world = FakeWorld(speed=0.0, decoys=[(0.0, -4.0, 0.9)])
    frame = world.observe(0.0, np.array([-9.0, -2.0, 1.0]), LEVEL)
    ys, xs = np.nonzero(frame.sim_truth.seg == DECOY)
    pixel = f"pixel:{xs.mean():.1f},{ys.mean():.1f}"  # where the user clicked: on the (less confident) decoy
    frames, pl = _side_by_side(pixel)
    assert pl.acquired and {ident for _, rep, ident in frames if rep.accepted} == {DECOY}
    # A pixel on no box: nothing is acquired (the frames wait for a box there).
    frames, pl = _side_by_side("pixel:5,5")
    assert not pl.acquired and {rep.reason for _, rep, _ in frames} == {"not prompted"}


def test_seeding_continues_the_prompted_box_when_another_becomes_more_confident():
    # Frame 0 prompts the target; from then on the decoy is the more confident one.
    frames, pl = _side_by_side(confidence=lambda t: {TARGET: 0.9, DECOY: 0.6} if t < 0.01 else
                               {TARGET: 0.6, DECOY: 0.95}, seed_frames=3)
    assert [rep.reason for _, rep, _ in frames[:3]] == ["seeding", "seeding", "acquired"]
    assert {ident for _, rep, ident in frames if rep.chosen is not None} == {TARGET}


def _lost_for_3_s(reprompt_after_s):
    """The target (a 1.2 × 1.2 × 1.6 m vehicle) drives away along +x at 2 m/s from a drone standing 8 m behind;
    the detectors are blind from 1 s to 4 s. A person-sized decoy (0.6 × 0.6 × 1.8 m) stands 3.0 m from where
    the target is when the detectors see again, nearer than the target to where it was lost."""
    world = FakeWorld(speed=2.0, accel_time=0.5, target_half_m=(0.6, 0.6, 0.8))
    x_back = world.target_state(4.0).p_W[0]
    world.decoys = [np.array([x_back - 2.6, 1.5, 0.9])]
    assert np.linalg.norm(world.decoys[0][:2] - world.target_state(4.0).p_W[:2]) == pytest.approx(3.0, abs=0.01)
    conf = lambda t: {TARGET: 0.9, DECOY: 0.8}  # noqa: E731
    det, prompt_det = LabelledDetector(conf, blind=(1.0, 4.0)), LabelledDetector(conf, blind=(1.0, 4.0))
    cfg = CFG.updated({"perception": {"prompt": {"reprompt_after_s": reprompt_after_s}}})
    pl = fake_pipeline(cfg, det, FakeMono(), PipelineSettings(seed_frames=2), prompt_detector=prompt_det)
    frames = _fly(pl, world, (-8.0, 0.0, 1.0), 4.5)
    back = [(t, rep, ident) for t, rep, ident in frames if t >= 4.0 and rep.accepted]
    return frames, back, pl, det, prompt_det


def test_a_reprompt_after_a_3_s_loss_reacquires_the_target_not_a_decoy_3_m_away():
    frames, back, pl, det, prompt_det = _lost_for_3_s(2.0)
    assert pl.acquired and back and back[0][0] < 4.05
    assert {ident for _, _, ident in back} == {TARGET}
    assert pl.counters["reprompts"] > 0
    # The prompt's own detector ran the seeding frames and the re-prompts (2 s after the last accepted frame), on
    # the whole frame; the crop detector everything else.
    t_last = max(t for t, rep, _ in frames if rep.accepted and t < 1.0)
    whole = pl.camera.full_frame()
    assert all(crop == whole for _, crop in prompt_det.calls)
    assert [t for t, _ in prompt_det.calls if t < 1.0] == [t for t, _, _ in frames[:2]]
    reprompt_times = [t for t, _ in prompt_det.calls if t >= 1.0]
    assert reprompt_times and min(reprompt_times) >= t_last + 2.0 - 1e-9
    assert not set(reprompt_times) & {t for t, _ in det.calls}
    # Without the re-prompt, the stale track's nearest-to-the-last-position rule takes the decoy.
    _, back, pl, _, _ = _lost_for_3_s(None)
    assert back and back[0][2] == DECOY


def test_without_reprompt_the_prompt_detector_is_released_once_acquired():
    cfg = CFG.updated({"perception": {"prompt": {"reprompt_after_s": None}}})
    pl = fake_pipeline(cfg, FakeDetector(), FakeMono(), PipelineSettings(seed_frames=1),
                       prompt_detector=FakeDetector())
    assert pl.prompt_detector is not None
    _fly(pl, FakeWorld(), (-8.0, 0.0, 1.0), 0.1)
    assert pl.acquired and pl.prompt_detector is None


@pytest.mark.parametrize("command", [["sim", "--scenario", "urban-maze", "--fast", "--duration", "1"],
                                     ["run", "--camera", "sitl", "--fc", "udp:127.0.0.1:14540", "--duration", "1"]])
def test_nova_sim_and_run_refuse_a_prompt_they_cannot_follow(command, capsys, tmp_path):
    from nova.cli import main

    assert main([*command, "--out", str(tmp_path), "--prompt", "pixel:3"] if command[0] == "sim"
                else [*command, "--prompt", "pixel:3"]) == 2
    assert "--prompt must be most-confident, index:K or pixel:X,Y" in capsys.readouterr().err


def test_nova_sim_flies_with_a_prompt_rule(tmp_path):
    """index:0 is the default rule spelt out: the same flight."""
    from nova.cli import main

    outs = []
    for extra in ([], ["--prompt", "index:0"]):
        out = tmp_path / str(len(outs))
        assert main(["sim", "--scenario", "urban-maze", "--fast", "--duration", "2", "--no-plots", "--no-progress",
                     "--out", str(out), *extra]) == 0
        m = json.loads((out / "metrics.json").read_text())
        outs.append({k: v for k, v in m.items() if k not in ("wall_seconds", "realtime_factor")})
    assert outs[0] == outs[1] and outs[0]["target_detection_rate"] > 0.9


def test_a_detector_blackout_blinds_the_prompt_detector_too():
    from nova.campaigns.faults import FaultyPipeline, activate, parse_faults

    prompt_det = LabelledDetector(lambda t: {TARGET: 0.9})
    pl = fake_pipeline(CFG, LabelledDetector(lambda t: {TARGET: 0.9}), FakeMono(), PipelineSettings(seed_frames=1),
                       prompt_detector=prompt_det)
    active = activate(parse_faults("detector-blackout:duration_s=1:onset_frac=0/0"), 0, 10.0)
    faulty = FaultyPipeline(pl, active)
    frames = _fly(faulty, FakeWorld(), (-8.0, 0.0, 1.0), 1.5)
    assert not any(rep.detections for t, rep, _ in frames if t < 1.0)
    assert prompt_det.calls and min(t for t, _ in prompt_det.calls) >= 1.0  # blind before, not even called
    assert pl.acquired
