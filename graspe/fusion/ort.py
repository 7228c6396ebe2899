"""Modules run by ONNX Runtime (``GraspePredictor(runtime="onnxruntime")``: ImgNet, PointNet and, in a
model with camera rows, the obstacle segmenter).

The ``paper`` profile's cycle is the encoders' arithmetic: ResNet18 at full width on 320 x 240 and
PointNet's shared layers over N_p = 10,000 points. On a CPU without bfloat16 instructions (AVX2, no
AVX-512) ONNX Runtime's kernels do the same float32 arithmetic in less time than PyTorch's
(measured on the 2-core AMD EPYC of docs/measured.md's tables, two threads: ImgNet 51 -> 36 ms, PointNet
20 -> 6 ms against PyTorch's frozen traces). :class:`OrtEncoder` wraps one encoder: on its first call
for a given input layout it exports the module to ONNX (in memory, the batch dimension dynamic),
opens a session, and checks the session's output against the module's own on that call; a module
whose export fails or whose session disagrees keeps running in PyTorch (logged once). The sessions
release the interpreter lock while they run, as the frozen traces do, so the planner's second thread
keeps working beside them.
"""

from __future__ import annotations

import ctypes
import io
import logging
import os
import tempfile
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from graspe.fusion.choices import RUNTIMES

__all__ = ["INT8_OPERATORS", "INT8_TOLERANCE", "ORT_ENCODERS", "ORT_TOLERANCE", "RUNTIMES", "OrtEncoder"]

ORT_ENCODERS = ("img_net", "point_net")
"""The encoders ``runtime="onnxruntime"`` hands to ONNX Runtime: the two bound by arithmetic. TrajNet
(its first pooling on the uint8 image) took 13 ms in a session against PyTorch's 5 ms for the
paper profile's 16 candidates, and VelNet is too small to gain; both stay frozen traces."""

ORT_TOLERANCE = 1e-4
"""Largest difference from the PyTorch module's output a float32 session may show on its first call.
The encoders end in a sigmoid, so their outputs lie in [0, 1]; float32 kernels that sum in another
order differ by about 1e-7 there (the segmenter's logits, of a few units, by about 1e-5)."""

INT8_TOLERANCE = 0.1
"""The same for an int8 session: a feature further than this from float32's on the first call means
the calibration did not cover the input (the session is dropped, the module runs in PyTorch)."""

INT8_OPERATORS: tuple[str, ...] = ("Conv", "Relu", "Add")
"""The operators an int8 session quantizes: the convolutions, and the ReLUs and residual sums between
them, so that a residual block's activations stay uint8 from one convolution to the next instead of
being dequantized and quantized again around each (ImgNet's int8 session took 0.91 of the time of one
with the convolutions alone: medians of 150 interleaved pairs, 25.5 and 23.6 ms against 28.1 and 26.2
ms in two runs, `paper` profile, 2 threads). CBAM's pooling, sigmoid and products stay float32."""

_log = logging.getLogger(__name__)

_MAX_SESSIONS = 8


def _abandon(obj: object) -> None:
    """Keep ``obj`` alive to the end of the process, interpreter shutdown included (one more
    reference that nothing drops)."""
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


class _Present(nn.Module):
    """``module`` called with the inputs that are not None (the export takes tensors only)."""

    def __init__(self, module: nn.Module, present: tuple[bool, ...]) -> None:
        super().__init__()
        self.module = module
        self.present = present

    def forward(self, *xs: Tensor) -> Tensor:
        it = iter(xs)
        out: Tensor = self.module(*(next(it) if p else None for p in self.present))
        return out


class OrtEncoder(nn.Module):
    """``module`` run by an ONNX Runtime session, one per input layout (which inputs are given,
    their dtypes and their shapes but the first, the batch, which may vary). The module stays
    inside (its weights are what is exported, and what a ``state_dict`` holds).

    Args:
        module: The encoder, in eval mode (batch norms folded or not).
        name: Its name in log messages.
        threads: The session's intra-op threads (default: ``torch.get_num_threads()`` at the first
            call).
        spinning: Whether the session's threads spin while they wait for work (ONNX Runtime's
            default). Off by default: in the planning cycle the second core runs the reliabilities
            and the LiDAR geometry, which spinning threads would take time from (with them on, the
            paper profile's cycle took twice as long).
        calibration: Inputs (tuples laid out as the calls' are) that calibrate an int8 session:
            the exported graph's convolutions, ReLUs and sums (:data:`INT8_OPERATORS`) are quantized
            statically (ONNX Runtime's ``quantize_static``, QDQ format, weights int8 per output
            channel, activations uint8 from the calibration's min-max ranges); everything else stays
            float32. ``None``: float32.
    """

    def __init__(
        self, module: nn.Module, name: str = "encoder", threads: int | None = None, spinning: bool = False,
        calibration: Sequence[tuple[Tensor, ...]] | None = None,
    ) -> None:
        super().__init__()
        self.module = module.eval()
        self.name = name
        self.threads = threads
        self.spinning = spinning
        self.calibration = None if calibration is None else list(calibration)
        self._sessions: dict[tuple[Any, ...], Any] = {}
        self._pid = os.getpid()

    @property
    def quantized(self) -> bool:
        """Whether the sessions run the convolutions in int8."""
        return self.calibration is not None

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_sessions"] = {}  # sessions do not pickle; a copy opens its own
        return state

    def _own_sessions(self) -> dict[tuple[Any, ...], Any]:
        """This process's sessions: a forked child opens its own (the parent's thread pools did not
        come with it). The parent's are never destroyed there: a session's destructor joins its pool's
        threads, which the fork did not copy, and would wait for them forever (measured: a 2-thread
        session deleted in a forked child hangs, a 1-thread one does not)."""
        if self._pid != os.getpid():
            _abandon(self._sessions)
            self._sessions, self._pid = {}, os.getpid()
        return self._sessions

    def sessions(self) -> int:
        """The layouts that run in ONNX Runtime in this process (not those that fell back to PyTorch)."""
        return sum(1 for s in self._own_sessions().values() if s is not None)

    def forward(self, *inputs: Tensor | None) -> Tensor:
        xs = [x for x in inputs if x is not None]
        present = tuple(x is not None for x in inputs)
        key = (present, *((x.dtype, tuple(x.shape[1:])) for x in xs))
        sessions = self._own_sessions()
        if key not in sessions:
            if len(sessions) >= _MAX_SESSIONS:
                out: Tensor = self.module(*inputs)
                return out
            session, out = self._open(present, inputs, xs)
            sessions[key] = session
            return out
        session = sessions[key]
        if session is None:
            out = self.module(*inputs)
            return out
        feed = {f"x{i}": np.ascontiguousarray(x.numpy()) for i, x in enumerate(xs)}
        return torch.from_numpy(session.run(None, feed)[0])

    def _open(
        self, present: tuple[bool, ...], inputs: tuple[Tensor | None, ...], xs: list[Tensor]
    ) -> tuple[Any, Tensor]:
        """A session for this layout (or None: run the module) and the module's output on ``inputs``."""
        expected: Tensor = self.module(*inputs)
        try:
            import onnxruntime as ort

            names = [f"x{i}" for i in range(len(xs))]
            buf = io.BytesIO()
            with torch.inference_mode(False), torch.no_grad(), warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the exporter's deprecation and tracer notices
                example = tuple(x.clone() for x in xs)
                torch.onnx.export(
                    _Present(self.module, present).eval(), example, buf,  # type: ignore[arg-type]
                    dynamo=False, input_names=names,
                    output_names=["y"], dynamic_axes={n: {0: "batch"} for n in [*names, "y"]},
                    opset_version=17,
                )
            model = buf.getvalue()
            if self.calibration is not None:
                model = _quantize(model, names, self.calibration)
            options = ort.SessionOptions()
            options.intra_op_num_threads = self.threads or torch.get_num_threads()
            options.inter_op_num_threads = 1
            options.add_session_config_entry("session.intra_op.allow_spinning", "1" if self.spinning else "0")
            options.log_severity_level = 3
            session = ort.InferenceSession(model, options, providers=["CPUExecutionProvider"])
            feed = {n: np.ascontiguousarray(x.numpy()) for n, x in zip(names, xs, strict=True)}
            got = session.run(None, feed)
        except Exception as exc:  # no runtime, an operator it lacks: the module runs in PyTorch
            _log.warning("OrtEncoder: %s runs in PyTorch: the ONNX Runtime session failed (%s)",
                         self.name, exc)
            return None, expected
        diff = float(np.max(np.abs(got[0] - expected.float().numpy()))) if got[0].size else 0.0
        tolerance = INT8_TOLERANCE if self.quantized else ORT_TOLERANCE
        if got[0].shape != tuple(expected.shape) or not diff <= tolerance:
            _log.warning(
                "OrtEncoder: %s runs in PyTorch: the session's output differs from the module's by %s",
                self.name, diff,
            )
            return None, expected
        return session, expected


def _quantize(model: bytes, names: list[str], calibration: Sequence[tuple[Tensor, ...]]) -> bytes:
    """``model`` with :data:`INT8_OPERATORS` quantized to int8, activation ranges from ``calibration``."""
    from onnxruntime.quantization import (
        CalibrationDataReader,
        QuantFormat,
        QuantType,
        quant_pre_process,
        quantize_static,
    )

    class Reader(CalibrationDataReader):
        def __init__(self) -> None:
            self.rows: Iterator[tuple[Tensor, ...]] = iter(calibration)

        def get_next(self) -> dict[str, np.ndarray] | None:
            row = next(self.rows, None)
            if row is None:
                return None
            return {n: np.ascontiguousarray(x.numpy()) for n, x in zip(names, row, strict=True)}

    if not calibration:
        raise ValueError("OrtEncoder: int8 needs at least one calibration input")
    with tempfile.TemporaryDirectory(prefix="graspe-int8-") as tmp:
        src, pre, out = (Path(tmp) / f for f in ("model.onnx", "pre.onnx", "int8.onnx"))
        src.write_bytes(model)
        quant_pre_process(str(src), str(pre))  # shape inference and graph clean-up first
        quantize_static(
            str(pre), str(out), Reader(), quant_format=QuantFormat.QDQ, per_channel=True,
            activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
            op_types_to_quantize=list(INT8_OPERATORS),
        )
        return out.read_bytes()
