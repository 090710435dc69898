"""H.264 encoding by an ffmpeg process, fed by a background thread.

Single-threaded libx264 with bit-exact flags and no metadata, so identical frames give
bit-identical files on one machine (same MuJoCo, GL driver and ffmpeg). Frames go through a
bounded queue, so rendering (calling thread) and encoding (ffmpeg's process) overlap.

ffmpeg (imageio-ffmpeg's binary, with the command line imageio-ffmpeg's ``write_frames``
gives these options) runs in its own session with its messages kept in a temporary file:
a failure becomes one exception, an OSError with the file's errno when the disk is full,
over quota or over a file-size limit (:data:`DISK_ERRORS`), else a RuntimeError with
ffmpeg's last message.
"""

from __future__ import annotations

import contextlib
import errno
import os
import queue
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from fractions import Fraction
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

DISK_ERRORS = {errno.ENOSPC: ("No space left on device", "error code: -28"),
               errno.EDQUOT: ("Disk quota exceeded", "error code: -122"),
               errno.EFBIG: ("File too large", "error code: -27")}
"""errno of a failed encode, by what ffmpeg says of its output file."""


def ffmpeg_command(path: Path, width: int, height: int, fps: float) -> list[str]:
    """ffmpeg reading raw RGB frames of ``width`` x ``height`` px from stdin and writing
    ``path`` as H.264 yuv420p at ``fps`` (:data:`X264_PARAMS`)."""
    import imageio_ffmpeg

    rate = str(Fraction(fps).limit_denominator())
    return [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-f", "rawvideo", "-vcodec", "rawvideo",
            "-s", f"{width:d}x{height:d}", "-pix_fmt", "rgb24", "-r", rate, "-i", "-", "-an",
            "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-v", "error", *X264_PARAMS,
            str(path)]


def encode_failure(path: Path, returncode: int, messages: str) -> BaseException:
    """The exception of an ffmpeg that ended with ``returncode`` writing ``path``, having
    said ``messages``: OSError of the disk's errno (:data:`DISK_ERRORS`; a SIGXFSZ is
    EFBIG), else RuntimeError with ffmpeg's last message."""
    for code, marks in DISK_ERRORS.items():
        if any(mark in messages for mark in marks):
            return OSError(code, os.strerror(code), str(path))
    if returncode == -getattr(signal, "SIGXFSZ", -1000):
        return OSError(errno.EFBIG, os.strerror(errno.EFBIG), str(path))
    try:
        if shutil.disk_usage(Path(path).parent).free == 0:
            return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
    except OSError:
        pass
    last = next((x.strip() for x in reversed(messages.splitlines()) if x.strip()), "")
    return RuntimeError(f"ffmpeg exited with code {returncode}" + (f": {last[:300]}"
                                                                 if last else ""))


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
        self._log = tempfile.TemporaryFile()
        self._proc = subprocess.Popen(
            ffmpeg_command(self.path, self.out_w, self.out_h, self.fps),
            stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self._log,
            start_new_session=True)
        self.worker.start()
        return self

    def _run(self) -> None:
        proc = self._proc
        try:
            while (item := self.frames.get()) is not None:
                t0 = time.perf_counter()
                proc.stdin.write(item)
                self.encode_s += time.perf_counter() - t0
            t0 = time.perf_counter()
            proc.stdin.close()
            proc.wait()
            self.encode_s += time.perf_counter() - t0
        except BaseException as exc:  # reported by the rendering thread
            self.error = exc
            while self.frames.get() is not None:       # drain so the producer never blocks
                pass
        finally:
            with contextlib.suppress(OSError):
                proc.stdin.close()
            proc.wait()
            self._log.seek(0)
            messages = self._log.read().decode("utf-8", "replace")
            self._log.close()
            if proc.returncode != 0:   # ffmpeg's own reason (a broken pipe follows from it)
                self.error = encode_failure(self.path, proc.returncode, messages)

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
