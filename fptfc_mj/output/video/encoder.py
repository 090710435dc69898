"""H.264 encoding through imageio-ffmpeg, fed by a background thread.

Single-threaded libx264 with bit-exact flags and no metadata, so identical frames give
bit-identical files on one machine (same MuJoCo, GL driver and ffmpeg). Frames go through a
bounded queue, so rendering (calling thread) and encoding (ffmpeg's process) overlap.
"""

from __future__ import annotations

import queue
import threading
import time
from pathlib import Path

import numpy as np

QUEUE_FRAMES = 8
"""Rendered frames that may wait for the encoder."""

X264_PARAMS = [
    "-preset", "superfast", "-crf", "20",
    "-threads", "1", "-x264-params", "threads=1:sliced-threads=0:lookahead-threads=1",
    "-fflags", "+bitexact", "-flags", "+bitexact", "-map_metadata", "-1",
    "-movflags", "+faststart",
]
"""ffmpeg output options: deterministic, single-threaded libx264 without metadata.

``superfast`` without the animation tune: on the paper's 720p frames ffmpeg takes 13
against 24 ms of CPU per frame for ``veryfast -tune animation`` (on a 2-core machine that
is CPU the renderer needs), at a higher PSNR against the frames (40.5 against 39.3 dB);
the file is ~1.8x larger (measured on 150 frames of the paper video)."""


class Encoder:
    """Writes (H, W, 3) uint8 frames to ``path`` as an MP4 (yuv420p) from a worker thread.

    Odd frame sizes are padded by one replicated pixel column/row (yuv420p needs even
    sizes); even sizes are encoded unscaled.
    """

    def __init__(self, path: Path, width: int, height: int, fps: float):
        self.path, self.width, self.height, self.fps = path, width, height, fps
        self.out_w, self.out_h = width + width % 2, height + height % 2
        self.frames: queue.Queue = queue.Queue(maxsize=QUEUE_FRAMES)
        self.encode_s = 0.0
        self.error: BaseException | None = None
        self.worker = threading.Thread(target=self._run, name="fptfc-video-encode",
                                       daemon=True)

    def start(self) -> Encoder:
        """Start ffmpeg (from the calling thread: forking it from the worker thread made
        Python's after-fork hook fail in the child, printed as an ignored SystemError) and
        the worker that feeds it."""
        import imageio_ffmpeg

        self._gen = imageio_ffmpeg.write_frames(
            str(self.path), (self.out_w, self.out_h), fps=self.fps, codec="libx264",
            pix_fmt_in="rgb24", pix_fmt_out="yuv420p", quality=None, macro_block_size=2,
            ffmpeg_log_level="error", output_params=list(X264_PARAMS))
        self._gen.send(None)
        self.worker.start()
        return self

    def _run(self) -> None:
        gen = self._gen
        try:
            while (item := self.frames.get()) is not None:
                t0 = time.perf_counter()
                gen.send(item)
                self.encode_s += time.perf_counter() - t0
            t0 = time.perf_counter()
            gen.close()
            gen = None
            self.encode_s += time.perf_counter() - t0
        except BaseException as exc:  # reported by the rendering thread
            self.error = exc
            while self.frames.get() is not None:       # drain so the producer never blocks
                pass
        finally:
            if gen is not None:
                gen.close()

    def put(self, img: np.ndarray) -> None:
        if self.out_w != self.width or self.out_h != self.height:
            img = np.pad(img, ((0, self.out_h - self.height), (0, self.out_w - self.width),
                               (0, 0)), mode="edge")
        self.frames.put(np.ascontiguousarray(img))

    def finish(self) -> None:
        """End the stream and wait for the worker."""
        self.frames.put(None)
        self.worker.join()


def children_cpu_s() -> float | None:
    """CPU seconds of this process's finished children (the ffmpeg encoder), or None."""
    try:
        import resource
    except ImportError:  # not on Windows
        return None
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime
