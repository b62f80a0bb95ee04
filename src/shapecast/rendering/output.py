"""Writing rendered frames: GIF, MP4 (imageio / imageio-ffmpeg) and PNG, always atomically; and an MP4
written frame by frame as a stream produces them, on a thread of its own (``Mp4Writer``)."""

from __future__ import annotations

import logging
import queue
import threading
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
    images[0].save(
        path, format="GIF", save_all=True, append_images=images[1:], duration=gif_durations_ms(len(frames), fps), loop=0
    )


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
                str(tmp),
                (w, h),
                fps=float(fps),
                codec="libx264",
                pix_fmt_out="yuv420p",
                quality=7,
                macro_block_size=2,
                ffmpeg_log_level="error",
                output_params=["-movflags", "+faststart"],
            )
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


class Mp4Writer:
    """An MP4 encoder fed from its own thread through a bounded queue (``maxsize`` frames; a full
    queue makes ``send`` wait), so that the pipe to ffmpeg does not hold up the next frame. Opened
    before a live source starts: ffmpeg's start (~0.15 s) would otherwise stall the first frames."""

    def __init__(self, path: Path, size: tuple[int, int], fps: float, maxsize: int = 8):
        import imageio_ffmpeg

        self._out = imageio_ffmpeg.write_frames(
            str(path),
            size,
            fps=fps,
            quality=7,
            macro_block_size=1,
            ffmpeg_log_level="error",
            output_params=["-preset", "ultrafast"],
        )
        self._out.send(None)
        self._queue: queue.Queue = queue.Queue(maxsize=maxsize)
        self._failed: list[BaseException] = []
        self.sent = 0
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="shapecast-mp4-writer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while (frame := self._queue.get()) is not None:
            if not self._failed:
                try:
                    self._out.send(frame)
                except Exception as e:  # noqa: BLE001 - re-raised by close() in the caller's thread
                    self._failed.append(e)

    def send(self, frame: np.ndarray) -> None:
        self.sent += 1
        self._queue.put(frame)

    def __enter__(self) -> Mp4Writer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Idempotent: flushes the queue, ends ffmpeg, re-raises the encoder thread's error."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._thread.join()
        # No frame sent: the run fails and the file is discarded; the encoder's warning is noise.
        quiet = logging.getLogger("imageio_ffmpeg")
        level = quiet.level
        quiet.setLevel(logging.ERROR if not self.sent else level)
        try:
            self._out.close()
        finally:
            quiet.setLevel(level)
        if self._failed:
            raise self._failed[0]
