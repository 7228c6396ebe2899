"""The names of a predictor's run-time options, importable without torch: the command line offers them
in its help, and building the parser should not load torch."""

from __future__ import annotations

__all__ = ["PRECISIONS", "RUNTIMES"]

RUNTIMES = ("torch", "onnxruntime")
"""What runs a predictor's encoders: PyTorch (the default) or ONNX Runtime
(:class:`~graspe.fusion.ort.OrtEncoder`)."""

PRECISIONS = ("float32", "bfloat16", "int8")
"""The precisions a predictor's encoders can run in (bfloat16: :class:`~graspe.fusion.runtime.CastEncoder`;
int8: ImgNet's convolutions in ONNX Runtime, :class:`~graspe.fusion.ort.OrtEncoder`)."""
