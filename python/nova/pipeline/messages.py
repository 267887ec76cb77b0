"""The messages between the pipeline's stages and to its sinks.

Frames: W world ENU; T the target frame (gravity aligned, at the target; T shares W's axes); B body FLU; C camera
optical. Quaternions [w, x, y, z]. Boxes are (cx, cy, w, h) px; crops (x0, y0, w, h) px.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional, Protocol, Tuple

import numpy as np

__all__ = ["Box", "Candidate", "Command", "Crop", "Cut", "FramePerception", "FrameReport", "ObstacleScope", "PlannedPath",
           "TrackStatus"]

Box = Tuple[float, float, float, float]
Crop = Tuple[int, int, int, int]
Cut = Tuple[bool, bool, bool, bool]
"""Sides (left, top, right, bottom) of a box cut by the crop's border."""

NOT_CUT: Cut = (False, False, False, False)


def grown_box(box: Box, margin: float) -> Box:
    """The box (cx, cy, w, h) px grown by margin × its size on every side (the same centre)."""
    g = 1.0 + 2.0 * margin
    return (float(box[0]), float(box[1]), float(box[2]) * g, float(box[3]) * g)


class Detection(Protocol):
    box: Box
    confidence: float


def _no_points() -> np.ndarray:
    return np.zeros((0, 3))


@dataclass(frozen=True)
class Candidate:
    """A detection that could be the target: its histogram depth and the drone's position in T it implies."""

    detection: Any
    depth_m: float
    p_T: np.ndarray
    """Drone position in T from the (completed) box centre at depth_m (m)."""
    cut: Cut
    """Sides of the box cut by the crop's border (completed from the target's size before the back-projection)."""


@dataclass(frozen=True)
class PlannedPath:
    """The NMPC's plan of a control tick: node k is the drone's planned position at t + k·dt_s."""

    t: float
    """The tick's time (s)."""
    p_T: np.ndarray
    """(N + 1, 3) planned positions in T (m), node 0 = the state the tick started from."""
    dt_s: float
    """Node spacing (s)."""


@dataclass(frozen=True)
class ObstacleScope:
    """What the TTC selector may know beside the image, at the frame's time (m, T): the plan corridor's path through
    the static world and what is not an obstacle (:meth:`nova._core.perception.CollisionPointSelector.select_in_scope`)."""

    path_T: Optional[np.ndarray]
    """(N, 3) the planned positions moved into the static world at the frame's time; None: no plan yet."""
    path_radius_m: float
    """A cell's point within this of the path is in the corridor (m)."""
    exclude_radius_m: float
    """Pixels within this of T's origin are the target (m)."""
    min_z_T: Optional[float]
    """Pixels at or below this height are the ground (m); None: no ground estimate."""
    exclude_box: Optional[Tuple[float, float, float, float]] = None
    """(x0, y0, x1, y1) px: the target's box, grown; its pixels are the target. None: no box."""
    min_z_per_depth2: float = 0.0
    """The ground's height grows per pixel by this × D² |r_z| (m⁻¹; ``pipeline.ground_margin_sigmas``)."""


@dataclass(frozen=True)
class TrackStatus:
    """What association needs to know of the track at a frame's capture time."""

    acquired: bool
    stale: bool
    """The last accepted measurement is older than the estimator's stale_after_s (or there is none)."""
    age_s: float
    """Time since the last accepted measurement (s; 0 without one)."""
    p_T_predicted: Optional[np.ndarray] = None
    """The estimator's position in T (m), None before acquisition."""
    p_T_last_update: Optional[np.ndarray] = None
    """The position in T after the last accepted measurement (m)."""


@dataclass(frozen=True)
class FramePerception:
    """The frame part of one camera frame (:meth:`nova.pipeline.Pipeline.perceive`): what the detector, the depth
    network and the depth kernels made of the frame alone, before any of the pipeline's state is touched. The arrays
    may be the kernels' reused buffers: valid until the next :meth:`~nova.pipeline.Pipeline.perceive`."""

    frame: Any
    crop: Crop
    """The window the detector ran on (the zoom crop, the full frame before acquisition)."""
    acquired: bool
    """Whether the pipeline had acquired the target when the crop was chosen."""
    detections: list
    """The detector's boxes at or above ``min_confidence``."""
    detector_error: Optional[str]
    """None, or why the detector raised (the frame is then a missed frame)."""
    depth_network_error: Optional[str]
    """None, or why the relative-disparity network failed (the frame's depth is then the stereo alone)."""
    relative_disparity: Optional[np.ndarray]
    completed_depth_m: np.ndarray
    """The stereo depth completed with the relative disparity (the stereo depth itself without a network)."""
    interpolated_depth_m: Optional[np.ndarray]
    """The completed depth without the extrapolated pixels (only with ``perception.obstacles.corridor: plan``)."""
    ranged: list
    """(detection, histogram-mode depth m or None) for each detection."""
    epoch: int = 0
    """The pipeline's count of integrated frames when the crop was chosen (integrate checks it is still that)."""
    prompt: bool = False
    """The frame ran the prompt (:mod:`nova.pipeline.prompt`): before the acquisition, or a re-prompt of a stale
    track; the whole frame, with the prompt's detector."""


@dataclass(frozen=True)
class FrameReport:
    """What one camera frame did in the pipeline (for logs, plots and the metrics)."""

    t: float
    crop: Crop
    detections: list
    chosen: Optional[Any] = None
    depth_m: Optional[float] = None
    p_T_measured: Optional[np.ndarray] = None
    accepted: bool = False
    reason: str = ""
    obstacles_T: np.ndarray = field(default_factory=_no_points)
    v_W_est: Optional[np.ndarray] = None
    """The drone's world-velocity estimate after this frame (m/s, T axes)."""
    odometry: str = ""
    """Depth odometry of this frame pair: "" (not run), its status, and the filter outcome, e.g. "ok/applied"."""
    cut: Cut = NOT_CUT
    """Sides (left, top, right, bottom) of the chosen box cut by the crop's border (completed before use)."""


@dataclass(frozen=True)
class Command:
    """The command sent to the flight controller: collective thrust and body rates."""

    t: float
    thrust_N: float
    thrust_normalized: float
    body_rates: np.ndarray
    armed: bool
    mode: str
    """"idle" (disarmed, target never acquired), "track" (NMPC), "hold" (stale estimate: level hover), "fallback"
    (the NMPC returned its fallback: level hover)."""
    nmpc_status: str = ""
    solve_us: float = 0.0

    @staticmethod
    def idle(t: float) -> "Command":
        """Disarmed, nothing commanded."""
        return Command(t, 0.0, 0.0, np.zeros(3), armed=False, mode="idle")
