"""The live pipeline as one task: ``run_live`` (``pipeline``: the start and the frame loop), its
config and result (``config``) and its per-frame records (``record``); the pieces it ties together
live in their layers: the frame source and the detector thread (``video.live_source``,
``video.live_detection``), the causal fit (``video.causal_fit``), the streaming forecast
(``forecast.stream``), the panel (``video.live_panel``) and the MP4 encoder's thread
(``rendering.output.Mp4Writer``)."""

from shapecast.tasks.live.config import LiveConfig, LiveResult
from shapecast.tasks.live.pipeline import compile_kernels, run_live
from shapecast.tasks.live.record import save_live_npz

__all__ = ["LiveConfig", "LiveResult", "compile_kernels", "run_live", "save_live_npz"]
