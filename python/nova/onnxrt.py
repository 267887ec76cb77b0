"""One way to open an ONNX model with onnxruntime for NOVA's network backends (the detector, the prompt, the
monocular depth network): CPU by default, a fixed image input, errors that say what was expected."""

from __future__ import annotations

import os
from typing import Any, Tuple, Union

__all__ = ["fixed_image_input", "open_session"]


def open_session(model_path: Union[str, os.PathLike], threads: int, example: str) -> Any:
    """An ``onnxruntime.InferenceSession`` on the CPU with ``threads`` intra-op threads; TypeError / ValueError for a
    path that is not a file or a file that onnxruntime cannot load (``example`` names a model that would do)."""
    if not isinstance(model_path, (str, os.PathLike)):
        raise TypeError(f"model_path must be a path (str or os.PathLike), got {type(model_path).__name__}")
    path = os.fspath(model_path)
    if not os.path.isfile(path):
        raise ValueError(f"ONNX model file {path!r} does not exist (expected a .onnx file, e.g. {example})")
    if not (isinstance(threads, int) and not isinstance(threads, bool) and threads >= 1):
        raise ValueError(f"threads must be an int ≥ 1, got {threads!r}")
    try:
        import onnxruntime as ort
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise RuntimeError("NOVA's ONNX backends need the 'detect' extra (pip install 'nova-autonomy[detect]'): "
                           + str(exc)) from None
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    try:
        return ort.InferenceSession(path, sess_options=opts, providers=["CPUExecutionProvider"])
    except Exception as exc:  # noqa: BLE001 - onnxruntime raises its own exception types for a bad file
        raise ValueError(f"{path!r} is not a loadable ONNX model ({type(exc).__name__}: "
                         f"{str(exc).strip()[:200]})") from None


def fixed_image_input(session: Any, path: str, why: str = "") -> Tuple[str, Tuple[int, int]]:
    """(name, (w, h)) of the session's one image input [1, 3, H, W] of fixed size; ValueError otherwise (``why`` is
    appended to the fixed-size message)."""
    inputs = session.get_inputs()
    if len(inputs) != 1:
        raise ValueError(f"{path!r}: expected one input [1, 3, H, W], the model has {len(inputs)}")
    shape = list(inputs[0].shape)
    if len(shape) != 4 or shape[1] != 3 or not all(isinstance(s, int) for s in shape[2:]):
        raise ValueError(f"{path!r}: expected a fixed input shape [1, 3, H, W], got {shape}{why}")
    return inputs[0].name, (int(shape[3]), int(shape[2]))
