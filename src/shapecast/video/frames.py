"""Reading video frames with imageio-ffmpeg, with bad files turned into ``InputError``."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shapecast.errors import InputError


@dataclass(frozen=True)
class VideoInfo:
    """What the container says: frame size (width, height), frame rate and an estimated frame count."""

    path: Path
    width: int
    height: int
    fps: float
    num_frames_estimate: int


def read_header(
    start: Callable[[], Iterator], readable: str, noun: str, where
) -> tuple[Iterator, int, int, float, float]:
    """Start an imageio-ffmpeg reader (``start()``) and check its stream header -> (reader, width,
    height, fps, duration_s as given); a source ffmpeg cannot read, or without picture or frame
    rate, is an ``InputError`` about ``where`` ("not a readable {readable} (...)", "{noun} has no
    picture stream", "{noun} has no frame rate"; the reader closed)."""
    try:
        reader = start()
        meta = next(reader)
    except (OSError, RuntimeError, StopIteration) as e:
        text = str(e).strip()
        raise InputError(
            f"not a readable {readable} ({text.splitlines()[-1] if text else type(e).__name__})", where
        ) from None
    width, height = (int(v) for v in meta.get("size", (0, 0)))
    fps = float(meta.get("fps") or 0.0)
    if width <= 0 or height <= 0:
        reader.close()
        raise InputError(f"{noun} has no picture stream", where)
    if not np.isfinite(fps) or fps <= 0:
        reader.close()
        raise InputError(f"{noun} has no frame rate", where)
    return reader, width, height, fps, float(meta.get("duration") or 0.0)


def _open(path: Path):
    import imageio_ffmpeg

    if not path.is_file():
        raise InputError("file not found", path)
    reader, width, height, fps, duration = read_header(
        lambda: imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb24"), "video", "video", path
    )
    return reader, VideoInfo(path, width, height, fps, max(int(round(duration * fps)), 0))


def probe_video(path: str | Path) -> VideoInfo:
    """Open ``path`` and read its stream description (size, fps, estimated frame count)."""
    reader, info = _open(Path(path))
    reader.close()
    return info


def iter_frames(path: str | Path) -> tuple[VideoInfo, Iterator[np.ndarray]]:
    """``(info, frames)``: frames are (H, W, 3) uint8 RGB arrays, decoded one at a time."""
    path = Path(path)
    reader, info = _open(path)
    frame_bytes = info.width * info.height * 3

    def frames() -> Iterator[np.ndarray]:
        try:
            while True:
                try:
                    raw = next(reader)
                except StopIteration:
                    return
                except (OSError, RuntimeError) as e:
                    raise InputError(
                        f"video is corrupt ({str(e).strip().splitlines()[-1] if str(e).strip() else 'decode error'})",
                        path,
                    ) from None
                if len(raw) != frame_bytes:
                    raise InputError("video is truncated (short frame)", path)
                yield np.frombuffer(raw, np.uint8).reshape(info.height, info.width, 3)
        finally:
            reader.close()

    return info, frames()
