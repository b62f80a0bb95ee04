"""Writing rendered frames: GIF, MP4 (imageio / imageio-ffmpeg) and PNG, always atomically."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from shapecast.errors import InputError
from shapecast.fileio import atomic_path

VIDEO_SUFFIXES = (".gif", ".mp4")
GIF_MAX_FPS = 50.0  # browsers show GIF frame delays under 20 ms as 100 ms


def check_output_path(path: str | Path, allowed=(".gif", ".mp4", ".png")) -> Path:
    path = Path(path)
    if path.suffix.lower() not in allowed:
        raise InputError(f"output must end in one of {', '.join(allowed)}", path)
    return path


def write_frames(frames: np.ndarray, path: str | Path, fps: float) -> Path:
    """frames: (T, H, W, 3) uint8 -> a looping GIF or an H.264 MP4 at ``fps``."""
    import imageio.v3 as iio

    path = check_output_path(path, VIDEO_SUFFIXES)
    frames = np.ascontiguousarray(frames)
    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".gif":
            # Durations in ms; Pillow stores them in 10 ms units. One shared palette per frame.
            iio.imwrite(tmp, frames, extension=".gif", duration=1000.0 / fps, loop=0)
        else:
            import imageio_ffmpeg

            h, w = frames.shape[1:3]
            writer = imageio_ffmpeg.write_frames(
                str(tmp), (w, h), fps=float(fps), codec="libx264", pix_fmt_out="yuv420p", quality=7,
                macro_block_size=2, ffmpeg_log_level="error", output_params=["-movflags", "+faststart"],
            )  # fmt: skip
            writer.send(None)
            for f in frames:
                writer.send(f)
            writer.close()
    return path


def write_png(image: np.ndarray, path: str | Path) -> Path:
    import imageio.v3 as iio

    path = check_output_path(path, (".png",))
    with atomic_path(path) as tmp:
        iio.imwrite(tmp, np.ascontiguousarray(image), extension=".png")
    return path
