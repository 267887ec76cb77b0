"""Perception section: detector input, adaptive zoom, depth completion, histogram depth, obstacle points."""

from __future__ import annotations

import math
from typing import List, Literal, Optional

from pydantic import Field, model_validator

from nova.config.base import Section


class DetectorConfig(Section):
    """The light detector that runs on the zoom crop (docs/detector.md, "In the loop")."""

    backend: Literal["simulated", "onnx"] = Field(
        "simulated", description="'simulated': the simulator's stand-in (reads the renderer's labels; simulation "
                                 "only); 'onnx': a YOLO-layout ONNX model on the RGB image (nova.detection."
                                 "OnnxDetector), NOVA's shipped model unless model_path says otherwise")
    model_path: Optional[str] = Field(
        None, description="the ONNX model for backend 'onnx' (None: NOVA's shipped nova_det_320x256.onnx)")
    classes: Optional[List[str]] = Field(
        None, description="the model's class names that can be the target (None: 'vehicle' for the shipped model, "
                          "every class for another)")
    threads: int = Field(2, ge=1, le=64, description="onnxruntime intra-op threads for backend 'onnx'")
    input_width: int = Field(320, ge=32, le=4096, description="detector input width (px)")
    input_height: int = Field(256, ge=32, le=4096, description="detector input height (px)")
    min_confidence: float = Field(0.25, ge=0, le=1, description="detections below are ignored")

    @model_validator(mode="after")
    def _model_for_onnx(self) -> "DetectorConfig":
        if self.model_path is not None and self.backend != "onnx":
            raise ValueError(f"model_path is for backend 'onnx'; backend is {self.backend!r}")
        if self.classes is not None and not self.classes:
            raise ValueError("classes must name at least one class (or be None)")
        return self


class PromptConfig(Section):
    """The prompt: the target's first box from a detector on the whole frame, and the box again after a long loss
    (docs/detector.md, "The prompt"). The seed runs a larger network once on the first frame, takes its most
    confident box and unloads it."""

    backend: Literal["auto", "detector", "onnx"] = Field(
        "auto", description="'detector': the crop detector itself on the whole frame; 'onnx': a separate whole-frame "
                            "ONNX model (model_path; None: NOVA's shipped 640×480 twin of its detector); 'auto': "
                            "'onnx' when perception.detector is NOVA's shipped network, else 'detector'")
    model_path: Optional[str] = Field(
        None, description="the whole-frame ONNX model for backend 'onnx' (None: nova_det_320x256_640x480.onnx)")
    choose: Literal["most_confident", "index", "pixel"] = Field(
        "most_confident", description="which box is the target: the most confident one (the seed's rule), the "
                                      "index-th by decreasing confidence, or the smallest one containing pixel")
    index: int = Field(0, ge=0, le=1000, description="for choose 'index': 0 is the most confident box")
    pixel: Optional[List[float]] = Field(
        None, description="for choose 'pixel': (x, y) in full-image pixels; the frame waits until a box holds it")
    reprompt_after_s: Optional[float] = Field(
        2.0, gt=0, le=600,
        description="a stale track not re-acquired for this long after its last accepted measurement (s) runs the "
                    "prompt's detector on the whole frame, candidates inside the stale gate scored by position and "
                    "size; None: never (the prompt detector is released after the acquisition, as the seed does)")
    size_sigma: float = Field(
        0.25, gt=0, le=5, description="a re-prompt's size score: the log-ratio of a box's metric width and height to "
                                      "the target's tracked size, in units of this")

    @model_validator(mode="after")
    def _choice(self) -> "PromptConfig":
        if self.model_path is not None and self.backend != "onnx":
            raise ValueError(f"prompt.model_path is for backend 'onnx'; backend is {self.backend!r}")
        if self.choose == "pixel":
            if self.pixel is None or len(self.pixel) != 2 or not all(math.isfinite(c) for c in self.pixel):
                raise ValueError(f"prompt.choose 'pixel' needs prompt.pixel = [x, y] (full-image px), got "
                                 f"{self.pixel!r}")
        elif self.pixel is not None:
            raise ValueError(f"prompt.pixel is for choose 'pixel'; choose is {self.choose!r}")
        return self


class DepthNetworkConfig(Section):
    """The monocular relative-disparity network that completes the stereo depth (docs/perception.md, "A monocular
    network")."""

    backend: Literal["simulated", "onnx", "none"] = Field(
        "simulated", description="'simulated': the simulator's stand-in (reads the true depth; simulation only, a "
                                 "real camera then has none); 'onnx': a fixed-size ONNX network on the RGB image "
                                 "(nova.depth.OnnxRelativeDisparity), NOVA's shipped one unless model_path; "
                                 "'none': the stereo depth alone, no completion")
    model_path: Optional[str] = Field(
        None, description="the ONNX model for backend 'onnx' (None: NOVA's shipped nova_depth_160x120.onnx)")
    threads: int = Field(2, ge=1, le=64, description="onnxruntime intra-op threads for backend 'onnx'")
    mean: List[float] = Field([0.485, 0.456, 0.406], min_length=3, max_length=3,
                              description="input normalisation: (RGB / 255 − mean) / std (Depth-Anything-V2's)")
    std: List[float] = Field([0.229, 0.224, 0.225], min_length=3, max_length=3,
                             description="input normalisation std per channel (> 0)")

    @model_validator(mode="after")
    def _model_for_onnx(self) -> "DepthNetworkConfig":
        if self.model_path is not None and self.backend != "onnx":
            raise ValueError(f"depth_network.model_path is for backend 'onnx'; backend is {self.backend!r}")
        if not all(math.isfinite(v) for v in self.mean) or not all(math.isfinite(v) and v > 0 for v in self.std):
            raise ValueError(f"depth_network.mean must be finite and std finite and > 0, got {self.mean}, {self.std}")
        return self


class ZoomConfig(Section):
    """Adaptive zoom window around the last box."""

    alpha: float = Field(2.0, gt=1.0, le=20.0, description="box enlargement factor α > 1 for the crop")
    grow_factor: float = Field(1.5, gt=1.0, le=10.0, description="crop growth per consecutive miss")


class HistogramConfig(Section):
    """Histogram-mode target depth."""

    bin_m: float = Field(0.15, gt=0, le=100, description="histogram bin width (m)")
    min_depth_m: float = Field(0.3, ge=0, le=200, description="depths below are invalid (m)")
    max_depth_m: float = Field(20.0, gt=0, le=500, description="depths above are invalid (m)")
    estimate: Literal["bin_mean", "bin_centre"] = Field(
        "bin_mean", description="returned depth: mean of the modal bin's samples, or the bin's centre"
    )

    @model_validator(mode="after")
    def _range(self) -> "HistogramConfig":
        if self.min_depth_m >= self.max_depth_m:
            raise ValueError(f"min_depth_m ({self.min_depth_m}) must be < max_depth_m ({self.max_depth_m})")
        return self


class DepthCompletionConfig(Section):
    """Stereo + monocular relative disparity → completed depth (2nd-order polynomial fit)."""

    epsilon: float = Field(1e-6, gt=0, le=1.0, description="ε in Δ = f·B / (D + ε)")
    min_valid_px: int = Field(200, ge=3, le=10_000_000, description="fewer valid stereo pixels: keep last fit")
    speckle_max_px: int = Field(40, ge=0, le=100_000, description="stereo blobs up to this size are removed")
    speckle_max_diff_m: float = Field(0.3, gt=0, le=100, description="neighbour depth step that splits blobs (m)")
    robust: Literal["none", "huber"] = Field("huber", description="robust re-weighting of the fit")
    huber_delta_px: float = Field(1.0, gt=0, le=1000, description="Huber threshold on the disparity residual")
    robust_iterations: int = Field(3, ge=0, le=50, description="IRLS iterations")
    smoothing_alpha: float = Field(0.1, gt=0, le=1.0, description="exponential average of (a, b, c); 1 = none")
    min_relative_spread: float = Field(1e-4, ge=0, lt=1.0, description="Δ_rel range / its magnitude below this: "
                                                                        "rank_deficient, no fit from the frame")
    flat_tolerance: float = Field(1e-2, ge=0, lt=1.0, description="the fit may fall by this fraction of the mean "
                                                                   "disparity across the Δ_rel range and still "
                                                                   "count as increasing")
    fit_stride: int = Field(1, ge=1, le=16, description="fit (speckle filter, least squares, IRLS) on every n-th "
                                                         "pixel of every n-th row, applied to all pixels; 1 = full "
                                                         "resolution (default)")


class ObstacleConfig(Section):
    """Time-to-collision obstacle points (seed: high-risk collision points)."""

    grid_cols: int = Field(17, ge=1, le=640, description="grid cells across the image")
    grid_rows: int = Field(17, ge=1, le=480, description="grid cells down the image")
    cell_px: int = Field(0, ge=0, le=4096, description="> 0: square cells of this size P (px) instead of the counts")
    k: int = Field(10, ge=0, le=100, description="number of points kept (top-K smallest TTC)")
    robot_qx_m: float = Field(0.4, gt=0, le=10, description="robot width Q_x (m)")
    robot_qy_m: float = Field(0.2, gt=0, le=10, description="robot height Q_y (m)")
    corridor: Literal["optical_axis", "velocity", "plan"] = Field(
        "optical_axis", description="corridor: the seed's tube around the optical axis, the same around the focus of "
        "expansion, or 'plan': the points within cbf_radius + plan_margin_m of the NMPC's planned path through the "
        "static world, anywhere in the image, with the target and the ground left out before the top-K "
        "(docs/control.md, 'Which obstacle points, which barrier')"
    )
    plan_margin_m: float = Field(
        1.0, ge=0, le=20,
        description="plan corridor: the tube's radius beyond control.nmpc.cbf_radius_m (m): what the flown path may "
        "deviate from the last plan before a point outside the tube could come within the CBF radius")
    min_speed_mps: float = Field(
        0.3, ge=0, le=10, description="below this speed |v_C|, rank points by depth (TTC is then reported as inf)"
    )


class PerceptionConfig(Section):
    detector: DetectorConfig = DetectorConfig()
    prompt: PromptConfig = PromptConfig()
    depth_network: DepthNetworkConfig = DepthNetworkConfig()
    zoom: ZoomConfig = ZoomConfig()
    histogram: HistogramConfig = HistogramConfig()
    depth_completion: DepthCompletionConfig = DepthCompletionConfig()
    obstacles: ObstacleConfig = ObstacleConfig()
