"""A predictor's network alone as an in-memory onnxruntime session, the ``Forecaster``'s optional
``backend="onnx"``: on one 50-frame window onnxruntime runs the bundled dct_mlp in a third of
torch eager's time (docs/live.md). The steps around the network stay where they are.

    net = OnnxNetwork(predictor)          # exports once per forecast length, on first use
    out = net(norm, 25)                    # (T, D) normalised float32 -> (25, D) normalised
"""

from __future__ import annotations

import logging
import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import torch
from torch import nn

from shapecast.errors import InputError

__all__ = ["OnnxNetwork", "quiet_exporter", "OPSET"]

OPSET = 18  # onnxruntime >= 1.14, and what most mobile / C++ builds in use run


@contextmanager
def quiet_exporter() -> Iterator[None]:
    """torch.export / onnxscript log their steps and warn about optional packages: not the user's business."""
    loggers = [logging.getLogger(n) for n in ("torch.onnx", "torch.export", "torch._export", "onnxscript")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


class _Rollout(nn.Module):
    def __init__(self, model: nn.Module, frames: int):
        super().__init__()
        self.model, self.frames = model, frames

    def forward(self, past: torch.Tensor) -> torch.Tensor:
        return self.model(past, self.frames, None)


class OnnxNetwork:
    """predictor's network (no action labels) through onnxruntime on one thread:
    ``__call__(norm (T, D) float32, frames, action=None) -> (frames, D) float32``, both normalised.
    Each forecast length is exported on its first call (``export_s`` holds the seconds it took)."""

    def __init__(self, predictor, threads: int = 1):
        if predictor.actions:
            raise InputError(
                f"the onnx backend runs networks without action labels; {predictor.model_name} has "
                f"{len(predictor.actions)}",
                predictor.source or None,
            )
        if predictor.model.stochastic:
            raise InputError(
                f"{predictor.model_name} draws futures from random codes: the onnx backend covers deterministic models",
                predictor.source or None,
            )
        self.predictor, self.threads = predictor, threads
        self.sessions: dict[int, object] = {}
        self.export_s: dict[int, float] = {}

    def session(self, frames: int):
        if frames not in self.sessions:
            import onnxruntime as ort

            t0 = time.perf_counter()
            p = self.predictor
            example = torch.zeros(1, p.past_frames, p.rep.dim)
            with quiet_exporter():
                program = torch.onnx.export(
                    _Rollout(p.model, frames).eval(),
                    (example,),
                    input_names=["past"],
                    output_names=["forecast"],
                    opset_version=OPSET,
                    dynamo=True,
                    optimize=False,
                    verbose=False,
                )
            options = ort.SessionOptions()
            options.intra_op_num_threads = options.inter_op_num_threads = self.threads
            self.sessions[frames] = ort.InferenceSession(
                program.model_proto.SerializeToString(), options, providers=["CPUExecutionProvider"]
            )
            self.export_s[frames] = time.perf_counter() - t0
        return self.sessions[frames]

    def __call__(self, norm: np.ndarray, frames: int, action=None) -> np.ndarray:
        return self.session(frames).run(None, {"past": norm[None]})[0][0]
