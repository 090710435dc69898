"""The trajectory log: preallocated arrays at the control rate, written as trajectory.npz.

Array names, shapes (K samples, R robots, 2 axes) and meanings:

- ``t`` (K,): control times t_k, s.
- ``pos`` (K,R,2): true position s_{m,0}, m.
- ``vel`` (K,R,2): the robots' physical velocity, the rate of ``pos`` (MuJoCo's qvel; the
  ODE plant's s1 + r1(s)), m/s.
- ``s1`` (K,R,2): the plant's velocity state: the paper's s_{m,1} of (4.1) on the slide and
  ODE plants (the body moves at s1 + r1); the tracked point's velocity on the wheeled
  robots, which have no separate state, m/s.
- ``pos_hat``, ``vel_hat`` (K,R,2): observer estimates; NaN for leaders.
- ``u_cmd`` (K,R,2): the controller's mu (the leaders' own tracking command for leaders).
- ``attack`` (K,R,2): ground truth of the actuator attacks: the injected omega
  (``target: actuator``; a replay's omega is the replayed command minus the true one).
- ``sensor_attack`` (K,R,2): ground truth of the sensor attacks: what they added to the
  reading, m (``target: sensor``); the controllers saw ``pos`` + ``sensor_attack``, plus
  ``realism.sensor``'s noise and bias where it is on (a realism effect, not logged here).
- ``broadcast_error`` (K,R,2,2): ground truth of the communication attacks: delivered minus
  sent observer state of each follower's broadcast (last axis: position, velocity state);
  NaN for leaders (they broadcast no observer state).
- ``joint_pos`` (K, nq) float32: every joint position of the scene (chassis, heading,
  wheels), logged by plants that have a ``telemetry()`` (the wheeled robots), so that the
  video shows headings and turning wheels.
- ``attack_active`` (K,R) uint8: labels, bit 1 an actuator attack, bit 2 a sensor attack,
  bit 4 a broadcast attack is scheduled on that robot at t_k.
- ``u_applied`` (K,R,2): the acceleration-channel input the plant received over
  [t_k, t_{k+1}): mu + omega after any limit, without the plant's own nonlinearity.
- ``sigma_hat``, ``sigma_bar`` (K,R,2): sliding variable (4.19) and its normalisation (4.21).
- ``clipped`` (K,R,2): whether sigma_bar was clipped before the ln transform.
- ``r_hat`` (K,R,2,2): network outputs r_hat_{m,1}, r_hat_{m,2} (last axis n).
- ``beta_norm`` (K,R,2,2): |beta_hat_{m,n}| per axis (last axis n).
- ``disturbance_hat`` (K,R,2): an extended state observer's total-disturbance estimate
  (``adrc`` controller only; NaN otherwise), m/s^2.
- ``rho``, ``rho_dot`` (K,): performance function and its derivative.
- ``offset`` (K,R,2): l_{m,0}(t).
- ``leader`` (K,3,2): the reference's position, velocity, acceleration.
- ``roles`` (R,): 0 leader, 1 follower. ``names`` (R,): robot names.
- ``steps`` (): how many samples were filled (K when the run completed).

A log holds ``batch`` variants that stepped together (a sweep's batch); the buffers are
(K, batch, ...) and :meth:`TrajectoryLog.finished` gives one variant's arrays as above.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import zipfile
import zlib
from pathlib import Path

import numpy as np


def robot_name(number: int, is_leader: bool) -> str:
    """The name of robot ``number`` (1-based) in the scene and in ``names``."""
    return f"{'leader' if is_leader else 'follower'}_{number}"


ROBOT_ARRAYS = ("pos", "vel", "s1", "pos_hat", "vel_hat", "u_cmd", "attack", "u_applied",
                "sigma_hat", "sigma_bar", "offset", "disturbance_hat")


class TrajectoryLog:
    """Preallocated buffers for K samples of R robots.

    With ``batch`` None (one run) the buffers have the shapes above and ``steps`` is an int;
    with ``batch`` = B (a sweep's variants stepping together) every buffer but ``t`` has a
    batch axis after K, (K, B, ...), and ``steps`` is (B,).
    """

    def __init__(self, K: int, R: int, names, roles, *, batch: int | None = None):
        self.K, self.R, self.batch = K, R, batch
        with _small_pages():
            self._allocate(K, R, batch)
        self.names = np.array(names)
        self.roles = np.asarray(roles, dtype=np.int8)
        self.steps = 0 if batch is None else np.zeros(batch, dtype=int)

    def _allocate(self, K: int, R: int, batch: int | None) -> None:
        lead = (K,) if batch is None else (K, batch)
        self.arrays: dict[str, np.ndarray] = {
            name: np.full(lead + (R, 2), np.nan) for name in ROBOT_ARRAYS}
        self.arrays["clipped"] = np.zeros(lead + (R, 2), dtype=bool)
        self.arrays["sensor_attack"] = np.zeros(lead + (R, 2))
        self.arrays["broadcast_error"] = np.full(lead + (R, 2, 2), np.nan)
        self.arrays["attack_active"] = np.zeros(lead + (R,), dtype=np.uint8)
        self.arrays["r_hat"] = np.full(lead + (R, 2, 2), np.nan)
        self.arrays["beta_norm"] = np.full(lead + (R, 2, 2), np.nan)
        self.arrays["t"] = np.full(K, np.nan)
        self.arrays["rho"] = np.full(lead, np.nan)
        self.arrays["rho_dot"] = np.full(lead, np.nan)
        self.arrays["leader"] = np.full(lead + (3, 2), np.nan)

    def finished(self, variant: int | None = None) -> dict[str, np.ndarray]:
        """The filled part of every array (of one ``variant`` of a batched log), plus
        ``roles``, ``names`` and ``steps``."""
        if self.batch is None:
            n = int(self.steps)
            out = {k: v[:n] for k, v in self.arrays.items()}
        else:
            n = int(self.steps[variant])
            out = {k: (v[:n] if k == "t" else v[:n, variant]) for k, v in self.arrays.items()}
        out["roles"] = self.roles
        out["names"] = self.names
        out["steps"] = np.array(n)
        return out


@contextlib.contextmanager
def _small_pages():
    """Within: numpy asks for no transparent huge pages for its large arrays (it does by
    default, with ``madvise``). A log's buffers are written once, a row at a time, and
    their first touch with huge pages asked for took 0.03 s or 0.8-1.6 s for the 543 MB of a
    16-variant sweep cut, with the kernel's memory state (measured here; no compaction
    stalls counted), 0.22-0.26 s without. ``sweep attacks --workers 1`` with only this
    switched, four interleaved rounds: 9.7-11.4 s without the advice, 11.7-14.1 s with it.
    numpy's switch is process-wide: it is set back on the way out."""
    try:
        from numpy._core.multiarray import _set_madvise_hugepage
    except ImportError:    # a numpy without the switch: its default
        yield
        return
    previous = _set_madvise_hugepage(False)
    try:
        yield
    finally:
        _set_madvise_hugepage(previous)


PROBE_BYTES = 1 << 14
"""How much of an array :func:`save` deflates to decide whether deflating it pays: its
``.npy`` header and :data:`PROBE_PIECES` pieces spread over its bytes (an array that is
mostly NaN, zeros or flags is so over the whole run, not only at its start)."""
PROBE_PIECES = 4
DEFLATE_BELOW = 1 / 3
"""An array is deflated when its probe shrinks below this fraction, else stored."""


class _HashingSink:
    """The file a zip is written into, seen by :mod:`zipfile` as a stream that cannot seek
    back: zipfile then writes each entry's CRC and sizes after its data (a data
    descriptor, which every zip reader and numpy.load read) instead of seeking back to
    patch its header, so every byte goes out once, in order, and the SHA-256 taken on the
    way is the finished file's."""

    def __init__(self, fh):
        self.fh, self.sha256, self.offset = fh, hashlib.sha256(), 0

    def write(self, data) -> int:
        n = memoryview(data).nbytes
        self.sha256.update(data)
        self.fh.write(data)
        self.offset += n
        return n

    def tell(self) -> int:
        return self.offset

    def flush(self) -> None:
        self.fh.flush()


def _npy_header(array: np.ndarray) -> bytes:
    """The ``.npy`` header of C-ordered ``array`` (format 1.0, 2.0 when it does not fit),
    as numpy.save writes it."""
    buf = io.BytesIO()
    fields = np.lib.format.header_data_from_array_1_0(array)
    try:
        np.lib.format.write_array_header_1_0(buf, fields)
    except ValueError:
        buf = io.BytesIO()
        np.lib.format.write_array_header_2_0(buf, fields)
    return buf.getvalue()


def _probe(header: bytes, data) -> bytes:
    """What :func:`save` deflates to judge an entry: ``header`` and :data:`PROBE_PIECES`
    evenly spaced pieces of ``data``, :data:`PROBE_BYTES` in all (all of it when shorter)."""
    room = max(0, PROBE_BYTES - len(header))
    if len(data) <= room:
        return header + bytes(data)
    piece = room // PROBE_PIECES
    starts = [i * (len(data) - piece) // (PROBE_PIECES - 1) for i in range(PROBE_PIECES)]
    return header + b"".join(bytes(data[s:s + piece]) for s in starts)


def save(path: Path, arrays: dict[str, np.ndarray]) -> str:
    """Write ``arrays`` as an npz that numpy.load reads; returns the file's SHA-256 (hex),
    taken while it is written.

    Each array is an uncompressed ``.npy`` entry of the zip unless deflating
    :data:`PROBE_BYTES` of it (:func:`_probe`, zlib level 1) leaves less than
    :data:`DEFLATE_BELOW`: the arrays that are mostly NaN, zeros or flags (a leader's
    estimates, the attack signals of unattacked robots, ``clipped``) shrink 30-1000x at
    ~2 ms per MB, while the trajectories themselves shrink by 10-25% at ~30 ms per MB,
    several times the step loop's cost. An array's bytes go from its own memory to the
    file (no copy of the ``.npy`` in between); each entry's CRC-32 and the file's SHA-256
    are computed on the way (:class:`_HashingSink`). The paper's 40 s run: 83 MB in
    ~0.2 s, a third of it deflating the NaN and zero arrays, a quarter each the CRCs and
    the hash.

    Unlike numpy.savez, every zip entry gets a fixed timestamp, so identical arrays give
    identical bytes (same scenario, same seed: bit-identical outputs).
    """
    with open(path, "wb") as fh:
        sink = _HashingSink(fh)
        with zipfile.ZipFile(sink, "w") as zf:
            for name in sorted(arrays):
                array = np.asarray(arrays[name])
                if not array.flags.c_contiguous:
                    array = array.copy(order="C")
                if array.dtype.hasobject:
                    raise ValueError(f"{name}: object arrays are not written")
                header = _npy_header(array)
                data = memoryview(array.reshape(-1).view(np.uint8)) if array.nbytes else b""
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.file_size = len(header) + array.nbytes  # zip64 decided up front
                probe = _probe(header, data)
                if len(zlib.compress(probe, 1)) < DEFLATE_BELOW * len(probe):
                    info.compress_type = zipfile.ZIP_DEFLATED
                    info._compresslevel = 1  # what writestr(compresslevel=1) sets
                else:
                    info.compress_type = zipfile.ZIP_STORED
                with zf.open(info, "w") as entry:
                    entry.write(header)
                    entry.write(data)
    return sink.sha256.hexdigest()


def load(path: str | Path) -> dict[str, np.ndarray]:
    """Read a trajectory.npz into a dict of arrays."""
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}
