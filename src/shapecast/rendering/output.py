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


def gif_durations_ms(num_frames: int, fps: float) -> list[int]:
    """Per-frame GIF delays: GIF stores 10 ms units, so delays alternate (e.g. 30, 30, 40 ms at
    30 fps) to keep the clip's total duration exact."""
    ends = np.round(np.arange(1, num_frames + 1) * (100.0 / fps)) * 10
    return np.diff(ends, prepend=0).astype(int).tolist()


def _write_gif(frames: np.ndarray, path: Path, fps: float) -> None:
    """One palette for the whole clip, from a montage of frames spread over it: 8x faster than a
    palette per frame, no colour flicker, smaller files."""
    from PIL import Image

    picks = np.unique(np.linspace(0, len(frames) - 1, min(len(frames), 8)).round().astype(int))
    montage = Image.fromarray(np.concatenate([frames[i, ::2, ::2] for i in picks], axis=0))
    palette = montage.quantize(colors=256, method=Image.Quantize.FASTOCTREE)
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=gif_durations_ms(len(frames), fps), loop=0)


def write_frames(frames: np.ndarray, path: str | Path, fps: float) -> Path:
    """frames: (T, H, W, 3) uint8 -> a looping GIF or an H.264 MP4 at ``fps``."""
    path = check_output_path(path, VIDEO_SUFFIXES)
    frames = np.ascontiguousarray(frames)
    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".gif":
            _write_gif(frames, tmp, fps)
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
