"""The video pipeline as one task: ``run_video`` (``pipeline``), its config and result
(``config``), the forecasting policy (``forecast``), the stage timings (``stages``) and the
outputs (``output``)."""

from shapecast.tasks.video.config import VideoConfig, VideoResult
from shapecast.tasks.video.forecast import forecast_latest, forecast_sliding
from shapecast.tasks.video.pipeline import run_video

__all__ = ["VideoConfig", "VideoResult", "run_video", "forecast_latest", "forecast_sliding"]
