"""The interfaces of the pipeline's pluggable parts: the native implementations are in :mod:`nova.pipeline.native`
and :class:`nova.control.NmpcController`; tests inject fakes with the same methods."""

from __future__ import annotations

from typing import Any, List, Optional, Protocol, Tuple

import numpy as np

from nova.control import ControlInput, ControlOutput
from nova.pipeline.messages import Box, Crop, Detection, ObstacleScope

__all__ = ["Controller", "Detector", "Estimator", "Kernels", "RelativeDisparity"]


class Detector(Protocol):
    input_size: Tuple[int, int]

    def detect(self, frame: Any, crop: Crop) -> List[Detection]: ...


class RelativeDisparity(Protocol):
    def relative_disparity(self, frame: Any) -> np.ndarray: ...


class Kernels(Protocol):
    """Zoom window, depth completion, histogram depth in a box, TTC obstacle points."""

    def crop(self) -> Crop: ...

    def zoom_update(self, box: Optional[Box]) -> None: ...

    def complete_depth(self, depth_m: np.ndarray, rel: Optional[np.ndarray]) -> np.ndarray: ...

    def target_depth(self, stereo_m: np.ndarray, completed_m: np.ndarray, box: Box) -> Optional[float]: ...

    def interpolated_depth(self, stereo_m: np.ndarray, completed_m: np.ndarray,
                           rel: Optional[np.ndarray]) -> np.ndarray: ...

    def obstacle_points(self, depth_m: np.ndarray, v_C: np.ndarray, p_T: np.ndarray,
                        q_TB: np.ndarray, scope: Optional[ObstacleScope] = None) -> np.ndarray: ...

    def geometry_points(self, depth_m: np.ndarray, p_T: np.ndarray, q_TB: np.ndarray,
                        scope: ObstacleScope) -> np.ndarray:
        """The nearest point of each grid cell (n, 3) in T, outside what the scope excludes (the geometry memory's
        input, ``pipeline.geometry_memory``)."""
        ...


class Estimator(Protocol):
    """The target-relative state estimator (the UKF)."""

    def initialize(self, t: float, p_T: np.ndarray, q_TB: np.ndarray) -> None: ...

    def predict(self, sample: Any) -> None: ...

    def update_attitude(self, t: float, q_TB: np.ndarray) -> None: ...

    def update_position(self, t: float, p_T: np.ndarray, depth_m: float) -> bool: ...

    def state(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p_T, v_T, q_TB, ω_B)."""
        ...

    def biases(self) -> Tuple[np.ndarray, np.ndarray]:
        """(accelerometer bias, gyroscope bias) in B."""
        ...


class Controller(Protocol):
    """The control stage (:class:`nova.control.NmpcController`)."""

    def restart(self, t: float) -> None: ...

    def command(self, inp: ControlInput) -> ControlOutput: ...

    def note_command(self, thrust_N: float) -> None: ...

    @property
    def hover_thrust_N(self) -> Optional[float]:
        """The estimated hover thrust (model newtons) the hold flies with; None: the model's m g."""
        ...
