"""Reading a run folder back, held to the scenario file's standard.

A run folder (written by ``fptfc-mj run``, one controller's folder of ``compare``) is input
like a scenario: it may be damaged or hostile. :func:`read` checks, before it loads
anything big:

- ``manifest.json`` (and ``metrics.json`` when asked for): a regular file of at most
  :data:`MAX_JSON_BYTES`, UTF-8, strict JSON (no NaN), nested at most :data:`MAX_JSON_DEPTH`
  deep; the manifest's ``scenario`` is validated like a scenario file (a swarm's generated
  keys are read as written), its ``complete`` and ``files_sha256`` are of the kinds a run
  writes (:func:`check_keys`);
- ``trajectory.npz``: a regular file no larger than a run of the scenario writes
  (:func:`max_npz_bytes`; checked before its digest is taken), a zip of ``.npy`` entries;
  every array's dtype and shape are read from its ``.npy`` header first and must match the
  scenario (K samples of R robots, K at most the horizon's; the dtypes of
  fptfc_mj/trajectory.py; no object arrays: nothing is unpickled), and each entry's
  declared size must be exactly its header's, and the arrays it does not know hold
  :data:`EXTRA_BYTES_PER_ROBOT_SAMPLE` per robot and sample all together, so neither a
  header that claims 10 GB nor a zip bomb (one entry or many) allocates anything.

Every failure is a ScenarioError naming the file and the array or key: one line, exit 2.
"""

from __future__ import annotations

import json
import re
import stat
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fptfc_mj.errors import ScenarioError
from fptfc_mj.scenario.derived import derived
from fptfc_mj.scenario.schema import MAX_COORDINATE
from fptfc_mj.trajectory import robot_name

MAX_JSON_BYTES = 64 * 2**20
"""manifest.json holds the resolved scenario: a 10000-robot swarm's is a few MB."""
MAX_JSON_DEPTH = 64
MAX_HEADER_BYTES = 10_000
MAX_NAME_CHARS = 256

# name -> (shape in symbols K, R and numbers; dtype kinds accepted); required unless optional
ARRAYS: dict[str, tuple[tuple, str]] = {
    "t": (("K",), "f"), "rho": (("K",), "f"), "rho_dot": (("K",), "f"),
    "pos": (("K", "R", 2), "f"), "vel": (("K", "R", 2), "f"), "s1": (("K", "R", 2), "f"),
    "pos_hat": (("K", "R", 2), "f"), "vel_hat": (("K", "R", 2), "f"),
    "u_cmd": (("K", "R", 2), "f"), "attack": (("K", "R", 2), "f"),
    "u_applied": (("K", "R", 2), "f"), "sigma_hat": (("K", "R", 2), "f"),
    "sigma_bar": (("K", "R", 2), "f"), "offset": (("K", "R", 2), "f"),
    "clipped": (("K", "R", 2), "b"), "r_hat": (("K", "R", 2, 2), "f"),
    "beta_norm": (("K", "R", 2, 2), "f"), "leader": (("K", 3, 2), "f"),
    "roles": (("R",), "iu"), "names": (("R",), "U"), "steps": ((), "iu"),
    "disturbance_hat": (("K", "R", 2), "f"), "sensor_attack": (("K", "R", 2), "f"),
    "broadcast_error": (("K", "R", 2, 2), "f"), "attack_active": (("K", "R"), "u"),
}
OPTIONAL = frozenset({"s1", "disturbance_hat", "sensor_attack", "broadcast_error", "attack_active"})
EXTRA_BYTES_PER_ROBOT_SAMPLE = 64
"""The arrays this reader does not know (a newer log's; a wheeled plant's ``joint_pos``) may
hold at most this much per robot and sample, all of them together; each must be numeric
with K rows."""


@dataclass
class RunFolder:
    folder: Path
    arrays: dict
    scenario: object
    manifest: dict


def _fail(where: str, message: str):
    raise ScenarioError(where, message)


def read_json(path: Path, what: str | None = None) -> object:
    """Strict JSON from ``path`` within the size and depth limits; ScenarioError naming it."""
    path = Path(path)
    shown = what or str(path)
    try:
        st = path.stat()
    except FileNotFoundError:
        _fail(shown, "missing (not a run folder?)")
    except OSError as exc:
        _fail(shown, f"cannot read it: {exc.strerror}")
    if not stat.S_ISREG(st.st_mode):
        _fail(shown, "not a regular file")
    if st.st_size > MAX_JSON_BYTES:
        _fail(shown, f"{st.st_size} bytes; the limit is {MAX_JSON_BYTES}")
    try:
        with open(path, "rb") as fh:
            text = fh.read(MAX_JSON_BYTES + 1).decode("utf-8")
    except UnicodeDecodeError as exc:
        _fail(shown, f"not UTF-8 (byte {exc.start})")
    except OSError as exc:
        _fail(shown, f"cannot read it: {exc.strerror}")
    _check_depth(text, shown)

    def no_constant(name):
        raise ValueError(f"{name} is not JSON")

    try:
        return json.loads(text, parse_constant=no_constant)
    except RecursionError:
        _fail(shown, f"nested deeper than {MAX_JSON_DEPTH} levels")
    except ValueError as exc:
        _fail(shown, f"not valid JSON: {_said(exc)}")


def _said(exc: BaseException) -> str:
    """An exception's first non-empty line, at most 120 characters, or its type's name when
    it says nothing (zipfile's EOFError of an entry cut short: indexing the lines of "" was
    an IndexError, a traceback)."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return lines[0][:120] if lines else type(exc).__name__


def _check_depth(text: str, shown: str) -> None:
    """Bracket depth outside strings, without building anything."""
    depth, in_str, escape = 0, False, False
    for ch in text:
        if in_str:
            if escape:
                escape = False
            elif ch == "\\":
                escape = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            if depth > MAX_JSON_DEPTH:
                _fail(shown, f"nested deeper than {MAX_JSON_DEPTH} levels")
        elif ch in "]}":
            depth -= 1


def scenario_of(manifest: object, where: str = "manifest.json"):
    """The validated scenario a manifest records."""
    from fptfc_mj.scenario import from_dict

    if not isinstance(manifest, dict) or not isinstance(manifest.get("scenario"), dict):
        _fail(where, "has no 'scenario' mapping (not a run's manifest)")
    data = dict(manifest["scenario"])
    if data.get("swarm") is not None:
        data["swarm"] = None  # the generated robots, graph and formation are written out
    try:
        return from_dict(data)
    except ScenarioError as exc:
        _fail(f"{where}: scenario.{exc.path}" if exc.path else f"{where}: scenario",
              exc.message)


def read(folder: Path | str) -> RunFolder:
    """The arrays, scenario and manifest of a run folder, validated (module docstring)."""
    folder = Path(folder)
    if not folder.is_dir():
        _fail(str(folder), "not a folder (give a run folder: fptfc-mj run's --out)")
    for name in ("manifest.json", "trajectory.npz"):
        if (folder / name).is_symlink():
            _fail(f"{folder}/{name}", "a symbolic link; a run folder holds the files its run "
                  "wrote")
    manifest = read_json(folder / "manifest.json", f"{folder}/manifest.json")
    sc = scenario_of(manifest, f"{folder}/manifest.json")
    check_keys(manifest, f"{folder}/manifest.json")
    # a regular file of a size this scenario's run can write, before its digest is taken
    # (a FIFO made the hash wait for ever; a 1 TB file took an hour)
    _check_file(folder / "trajectory.npz", sc, f"{folder}/trajectory.npz")
    check_hash(folder, "trajectory.npz", manifest)
    arrays = read_npz(folder / "trajectory.npz", sc, f"{folder}/trajectory.npz")
    return RunFolder(folder, arrays, sc, manifest)


SHA256_HEX = re.compile(r"[0-9a-f]{64}")


def check_keys(manifest: dict, where: str) -> None:
    """The manifest's keys that the readers act on, of the kinds a run writes: ``complete``
    true or false (absent in an older run's), ``files_sha256`` a mapping of file names to
    SHA-256 digests (absent in an older run's). ``view`` took ``complete: "no"`` for a
    complete run where ``figures`` refused it, and a ``files_sha256`` of another kind
    turned the digest checks off without a word."""
    complete = manifest.get("complete", True)
    if not isinstance(complete, bool):
        _fail(f"{where}: complete", f"expected true or false, got "
              f"{json.dumps(complete)[:60]}")
    recorded = manifest.get("files_sha256", {})
    if not isinstance(recorded, dict):
        _fail(f"{where}: files_sha256", f"expected a mapping of file names to SHA-256 "
              f"digests, got {json.dumps(recorded)[:60]}")
    for name, digest in recorded.items():
        if not isinstance(digest, str) or not SHA256_HEX.fullmatch(digest):
            _fail(f"{where}: files_sha256.{name[:60]}", f"expected a SHA-256 digest (64 hex "
                  f"digits), got {json.dumps(digest)[:60]}")


def check_hash(folder: Path, name: str, manifest: dict) -> None:
    """``name`` must be the file the run wrote: the SHA-256 digest its manifest's
    ``files_sha256`` records (a manifest without one, an older run's, is taken as it is)."""
    from fptfc_mj.output.manifest import sha256

    recorded = manifest.get("files_sha256")
    want = recorded.get(name) if isinstance(recorded, dict) else None
    if not isinstance(want, str):
        return
    shown = f"{folder}/{name}"
    try:
        # a named pipe or a device would be read for good: refused before it is opened
        if not stat.S_ISREG((folder / name).stat().st_mode):
            _fail(shown, "not a regular file")
        got = sha256(folder / name)
    except FileNotFoundError:
        _fail(shown, "missing (not a run folder?)")
    except OSError as exc:
        _fail(shown, f"cannot read it: {exc.strerror}")
    if got != want:
        _fail(shown, "is not the file its run wrote: its SHA-256 differs from the one "
              "manifest.json records (changed after the run)")


_UNREADABLE = (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error,
               NotImplementedError)
"""What reading a damaged zip entry raises (a broken deflate stream, a feature zipfile
lacks): one line naming the array, not a traceback."""

MAX_BYTES_PER_ROBOT_SAMPLE = 1024
"""More than the arrays of :data:`ARRAYS` hold per robot and sample at the widest dtypes they
accept (16-byte floats: about 630), with :data:`EXTRA_BYTES_PER_ROBOT_SAMPLE`."""
MAX_BYTES_PER_SAMPLE = 256
"""More than ``t``, ``rho``, ``rho_dot`` and ``leader`` hold per sample (16-byte floats)."""
MAX_BYTES_PER_ROBOT = 2048
"""More than ``roles`` and ``names`` hold per robot."""
MAX_ZIP_OVERHEAD = 16 * 2**20
"""The zip's own headers and directory, and the arrays' .npy headers."""


def max_npz_bytes(sc) -> int:
    """The largest trajectory.npz a run of scenario ``sc`` can write, with room to spare."""
    from fptfc_mj.scenario.load import time_grid

    R, K = derived(sc).robots, int(time_grid(sc).size)
    return (K * (R * MAX_BYTES_PER_ROBOT_SAMPLE + MAX_BYTES_PER_SAMPLE)
            + R * MAX_BYTES_PER_ROBOT + MAX_ZIP_OVERHEAD)


def _check_file(path: Path, sc, shown: str) -> None:
    try:
        st = path.stat()
    except OSError:
        _fail(shown, "missing (not a run folder?)")
    if not stat.S_ISREG(st.st_mode):
        _fail(shown, "not a regular file")
    limit = max_npz_bytes(sc)
    if st.st_size > limit:
        _fail(shown, f"{st.st_size} bytes, more than a run of the manifest's scenario writes "
              f"(at most {limit})")


def _expected(shape: tuple, K: int, R: int) -> tuple:
    return tuple(K if s == "K" else R if s == "R" else s for s in shape)


def read_npz(path: Path, sc, shown: str | None = None) -> dict[str, np.ndarray]:
    """The arrays of a trajectory.npz of scenario ``sc`` (a regular file of a size its run
    can write: :func:`read` checks that first), every header checked first."""
    from fptfc_mj.scenario.load import time_grid

    shown = shown or str(path)
    path = Path(path)
    R = derived(sc).robots
    K_max = int(time_grid(sc).size)
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError, NotImplementedError) as exc:
        _fail(shown, f"not an npz (zip) file: {_said(exc)}")
    with zf:
        infos = {}
        for info in zf.infolist():
            name = info.filename
            if not name.endswith(".npy") or "/" in name or "\\" in name:
                _fail(shown, f"entry {name[:60]!r} is not an array (.npy) of a trajectory")
            if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                _fail(f"{shown}: {name[:-4]}", "unsupported compression")
            if info.flag_bits & 0x1:   # zipfile's open raised RuntimeError (a traceback)
                _fail(f"{shown}: {name[:-4]}", "an encrypted entry (a trajectory has none)")
            if name[:-4] in infos:
                _fail(f"{shown}: {name[:-4]}", "the array is stored twice")
            infos[name[:-4]] = info
        for key in ARRAYS:
            if key not in infos and key not in OPTIONAL:
                _fail(f"{shown}: {key}", "missing array (trajectory arrays: "
                      "fptfc_mj/trajectory.py)")
        headers = {k: _header(zf, info, f"{shown}: {k}") for k, info in infos.items()}
        t_shape = headers["t"][0]
        if len(t_shape) != 1:
            _fail(f"{shown}: t", f"shape {t_shape}; expected (K,)")
        K = t_shape[0]
        if K > K_max:
            _fail(f"{shown}: t", f"{K} samples; the scenario's horizon has {K_max}")
        extra_budget = EXTRA_BYTES_PER_ROBOT_SAMPLE * max(K, 1) * R
        extra_total = 0
        for key, (shape, dtype, header_len) in headers.items():
            where = f"{shown}: {key}"
            if key in ARRAYS:
                want, kinds = ARRAYS[key]
                want = _expected(want, K, R)
                if shape != want:
                    _fail(where, f"shape {shape}; expected {want} (K = {K} samples, R = {R} "
                          "robots)")
                if dtype.kind not in kinds:
                    _fail(where, f"dtype {dtype}; expected kind {kinds!r}")
                if dtype.kind == "U" and dtype.itemsize > 4 * MAX_NAME_CHARS:
                    _fail(where, f"names longer than {MAX_NAME_CHARS} characters")
            else:
                if dtype.kind not in "biuf" or not shape or shape[0] != K:
                    _fail(where, f"unknown array of dtype {dtype} and shape {shape}")
                if _nbytes(shape, dtype) > extra_budget:
                    _fail(where, f"unknown array of {_nbytes(shape, dtype)} bytes")
                # a total, not only each: many small entries deflated from zeros would
                # otherwise allocate any amount from a small file
                extra_total += _nbytes(shape, dtype)
                if extra_total > extra_budget:
                    _fail(where, f"the arrays this reader does not know hold "
                          f"{extra_total} bytes with this one; the limit is {extra_budget} "
                          f"({EXTRA_BYTES_PER_ROBOT_SAMPLE} per robot and sample)")
            if dtype.itemsize > 16 and dtype.kind != "U":
                _fail(where, f"dtype {dtype} is not a trajectory dtype")
            if infos[key].file_size != header_len + _nbytes(shape, dtype):
                _fail(where, f"entry holds {infos[key].file_size} bytes; its header describes "
                      f"{header_len + _nbytes(shape, dtype)} (damaged file)")
        arrays = {}
        for key, info in infos.items():
            try:
                with zf.open(info) as fp:
                    arrays[key] = np.lib.format.read_array(
                        fp, allow_pickle=False, max_header_size=MAX_HEADER_BYTES)
            except _UNREADABLE as exc:
                _fail(f"{shown}: {key}", f"cannot read the array: {_said(exc)}")
    steps = int(arrays["steps"])
    if steps != K:
        _fail(f"{shown}: steps", f"{steps}, but the arrays hold {K} samples")
    if not set(np.unique(arrays["roles"]).tolist()) <= {0, 1}:
        _fail(f"{shown}: roles", "roles are 0 (leader) or 1 (follower)")
    want_roles = np.ones(R, int)
    want_roles[np.array(sc.robots.leaders, int) - 1] = 0
    if not np.array_equal(arrays["roles"].astype(int), want_roles):
        _fail(f"{shown}: roles", "do not match the manifest's robots.leaders")
    # the scene names robot m leader_m or follower_m; the figures' columns and legends and
    # the viewer's lookups are by name (two robots of one name: a CSV column lost)
    for i, (got, role) in enumerate(zip(arrays["names"].tolist(), want_roles)):
        want = robot_name(i + 1, role == 0)
        if got != want:
            _fail(f"{shown}: names", f"robot {i + 1} is named {got[:60]!r}; the manifest's "
                  f"robots name it {want!r}")
    grid = time_grid(sc)[:K]
    if not np.allclose(arrays["t"], grid, rtol=1e-12, atol=1e-12 * (sc.horizon + 1.0)):
        _fail(f"{shown}: t", "not the scenario's control times t_k = k dt")
    for key in FINITE:     # a diverged run's last sample may hold what diverged
        if not np.isfinite(arrays[key][:-1]).all():
            _fail(f"{shown}: {key}", "non-finite values before the last sample")
    if not (np.abs(arrays["leader"]) < MAX_COORDINATE).all():
        _fail(f"{shown}: leader", "not the scenario's reference: a value non-finite or of "
              f"{MAX_COORDINATE:g} or more (the scenario's expressions stay below it)")
    return arrays


FINITE = ("pos", "leader")
"""Arrays finite in every sample of a run but a diverged one's last (what the figures and
the viewer scale their axes by). ``leader``, the reference, is finite and below
MAX_COORDINATE in every sample, the last included: the scenario's expressions are
validated so at every control time."""


def _nbytes(shape: tuple, dtype: np.dtype) -> int:
    n = 1
    for s in shape:
        n *= int(s)
    return n * dtype.itemsize


def _header(zf: zipfile.ZipFile, info: zipfile.ZipInfo, where: str):
    """(shape, dtype, header length in bytes) from an entry's .npy header alone."""
    try:
        with zf.open(info) as fp:
            version = np.lib.format.read_magic(fp)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(
                    fp, max_header_size=MAX_HEADER_BYTES)
            elif version in ((2, 0), (3, 0)):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(
                    fp, max_header_size=MAX_HEADER_BYTES)
            else:
                _fail(where, f"unsupported .npy version {version}")
            header_len = fp.tell()
    except ScenarioError:
        raise
    except (*_UNREADABLE, SyntaxError) as exc:
        _fail(where, f"not a valid .npy header: {_said(exc)}")
    if dtype.hasobject or dtype.fields is not None or dtype.subdtype is not None:
        _fail(where, f"dtype {dtype}: object or structured arrays are refused")
    if not all(isinstance(s, int) and s >= 0 for s in shape):
        _fail(where, f"bad shape {shape}")
    return tuple(shape), dtype, header_len
