"""The bundled video sample: SMPL motion fitted to real RGB videos by shapecast's own video pipeline,
packed as a store (``smpl72``, 25 fps, every clip in split ``test``), so the demo can score the
models on motion from a source outside their (motion-capture) training data.

Per video: ``run_video`` (MediaPipe landmarks from the frame and its mirror image, one person
track, the SMPL fit with the bundled pose prior; its forecast is not used), then the longest
fitted segment, resampled to ``fps``. Attributes
record the source file, its fps and frame counts (video, detected, fitted, the kept segment), the
fit settings as JSON and the pose prior's SHA-256 (the fit depends on it: a refitted prior means
this store is rebuilt, ``make sample-data``).

Frame rates: resampling (``shapecast.data.resample``) slerps the rotations whenever the ratio is not
an integer. ``pose_1.mp4`` (30 fps) -> 25 fps samples between real frames. ``pose_squats.mp4`` is
only 5 fps: at 25 fps four frames in five are interpolated, so the motion is a geodesic at constant
angular velocity over each 0.2 s source interval. The short horizons (80, 160 ms) then fall mostly
inside the interval of the last observed frame, where continuing its velocity is exact up to the
next source frame and zero-velocity's error grows linearly: errors on that clip are smoother than
on native 25 fps motion and not comparable with it frame for frame (``source_fps`` tells them apart).

Deterministic: the pipeline seeds torch (``VideoConfig.seed``) and MediaPipe's CPU graph is fixed,
so the same videos, prior and settings give the same arrays (a test rebuilds one clip and compares).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from shapecast.body.pose_prior import BUNDLED_POSE_PRIOR
from shapecast.data.resample import resample
from shapecast.data.store import StoreWriter
from shapecast.errors import InputError
from shapecast.progress import progress_bar
from shapecast.tasks.video import VideoConfig, run_video

__all__ = [
    "build_video_sample",
    "list_videos",
    "longest_segment",
    "VIDEO_EXTENSIONS",
    "TFJS_ACKNOWLEDGEMENT",
    "SOURCE_GROUP",
]

VIDEO_EXTENSIONS = (".mp4", ".mov", ".avi", ".mkv", ".webm")
SOURCE_GROUP = "video"
TFJS_ACKNOWLEDGEMENT = (
    "The videos pose_1.mp4 and pose_squats.mp4 are test data of the TensorFlow.js models repository "
    "(github.com/tensorflow/tfjs-models, pose-detection/test_data), licensed under the Apache License, "
    "Version 2.0 (http://www.apache.org/licenses/LICENSE-2.0; full text in this store's licence_text "
    "attribute). Changes: the SMPL motion stored here was fitted to them by shapecast's video pipeline; "
    "no video frames are stored."
)


def list_videos(folder: str | Path) -> list[Path]:
    """The video files directly in ``folder`` (``VIDEO_EXTENSIONS``), sorted by name."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("video folder not found", folder)
    videos = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in VIDEO_EXTENSIONS)
    if not videos:
        raise InputError(f"no video files ({', '.join('*' + e for e in VIDEO_EXTENSIONS)})", folder)
    return videos


def longest_segment(segment: np.ndarray) -> tuple[int, int]:
    """segment (T,) per-frame id (-1: not fitted) -> [start, stop) of the longest run (first on ties)."""
    counts = np.bincount(segment[segment >= 0])
    idx = np.flatnonzero(segment == int(np.argmax(counts)))
    return int(idx[0]), int(idx[-1]) + 1


def _licence_text(videos: list[Path]) -> str:
    """The text of the ``LICENSE*`` files beside the videos (each folder once)."""
    files = sorted({p for v in videos for p in v.resolve().parent.glob("LICENSE*") if p.is_file()})
    return "\n\n".join(f.read_text() for f in files)


def build_video_sample(
    videos: list[Path],
    output: str | Path,
    fps: float = 25.0,
    progress: bool = True,
    acknowledgement: str = TFJS_ACKNOWLEDGEMENT,
) -> dict:
    """Fit every video, keep its longest fitted segment at ``fps`` and write the store ``output``
    (one ``test.<stem>`` sequence per video, action ``<stem>``); returns a summary (sequences, frames
    per sequence at ``fps``, source fps per sequence, seconds per clip)."""

    if not videos:
        raise InputError("no videos given")
    cfg = VideoConfig()
    prior = BUNDLED_POSE_PRIOR  # what the default FitConfig (pose_prior "") loads
    attrs = {
        "source_dataset": (
            "real RGB videos, SMPL fitted by shapecast's video pipeline (outside the models' motion-capture training "
            "data)"
        ),
        "source_groups": SOURCE_GROUP,
        "video_config": json.dumps(cfg.to_dict(), sort_keys=True),
        "pose_prior": prior.name,
        "pose_prior_sha256": hashlib.sha256(prior.read_bytes()).hexdigest(),
        "licence_text": _licence_text(videos),
        "resample_notes": "longest fitted segment of each clip, slerp (rotations) / linear (trans) to the store's fps; "
        "a 5 fps source has 4 of 5 frames interpolated (see source_fps)",
    }
    folders = {Path(v).parent for v in videos}
    if len(folders) == 1:  # as the command lists them: the videos of one folder
        attrs["build_command"] = f"shapecast build-video-sample --videos {folders.pop()} -o {output}"
    frames: dict[str, int] = {}
    source_fps: dict[str, float] = {}
    seconds: dict[str, float] = {}
    with (
        StoreWriter(
            output,
            kind="video",
            representation="smpl72",
            fps=fps,
            acknowledgement=acknowledgement,
            actions=[v.stem for v in videos],
            attrs=attrs,
        ) as writer,
        progress_bar("fit video -> SMPL", progress) as bar,
    ):
        task = bar.add_task("clips", total=len(videos))
        for video in videos:
            result = run_video(video, None, cfg)
            start, stop = longest_segment(result.segment)
            motion = resample(result.motion.slice(start, stop).replace(action=video.stem, source=video.name), fps)
            name = f"test.{video.stem}"
            writer.add_motion(
                name,
                motion,
                split="test",
                source_group=SOURCE_GROUP,
                source_fps=result.motion.fps,
                video_frames=result.motion.num_frames,
                detected_frames=int(result.detected.sum()),
                fitted_frames=int(result.fitted.sum()),
                segments=int(result.segment.max()) + 1,
                segment_start=start,
                segment_stop=stop,
                notes="; ".join(result.notes),
            )
            frames[name] = motion.num_frames
            source_fps[name] = result.motion.fps
            seconds[name] = sum(result.timings_s.values())
            bar.advance(task)
        # No train split: the statistics are over the clips themselves (the models bring their own).
        writer.finish(stats_over="all")
    return {
        "output": str(output),
        "sequences": len(videos),
        "frames": frames,
        "source_fps": source_fps,
        "seconds": seconds,
    }
