"""Reading a run folder (fptfc_mj.output.rundir): damaged and hostile folders give one line
naming the file and the array, before anything big is allocated; every folder the project
writes (a swarm's included) reads back."""

from __future__ import annotations

import hashlib
import io
import json
import shutil
import struct
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fptfc_mj import cli
from fptfc_mj import trajectory as log
from fptfc_mj.errors import ScenarioError
from fptfc_mj.output import rundir
from fptfc_mj.output.manifest import sha256

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.yaml"
SWARM = ROOT / "scenarios" / "swarm_100.yaml"


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    out = tmp_path_factory.mktemp("good") / "run"
    assert cli.main(["run", str(PAPER), "--horizon", "0.02", "--no-video", "--no-figures",
                     "--no-report", "--quiet", "--out", str(out)]) == 0
    return out


def test_a_run_folder_reads_back_exactly(good):
    run = rundir.read(good)
    direct = log.load(good / "trajectory.npz")
    assert sorted(run.arrays) == sorted(direct)
    for k, v in direct.items():
        np.testing.assert_array_equal(run.arrays[k], v)
    assert run.scenario.name == "paper"


def test_a_swarm_run_folder_reads_back(tmp_path, restore_signals):
    out = tmp_path / "swarm"
    assert cli.main(["run", str(SWARM), "--horizon", "0.01", "--no-video", "--no-figures",
                     "--no-report", "--quiet", "--out", str(out)]) == 0
    run = rundir.read(out)
    assert run.arrays["pos"].shape[1] == 101
    assert cli.main(["figures", str(out), "--no-variants", "--only", "1"]) == 0
    assert (out / "figures" / "fig01_position_error.png").is_file()


def _write_npz(path: Path, arrays: dict, raw: dict[str, bytes] | None = None) -> None:
    """An npz of ``arrays`` (object arrays pickled, as a hostile file would) plus raw
    entries written byte for byte."""
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, a in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.asanyarray(a), allow_pickle=True)
            zf.writestr(f"{name}.npy", buf.getvalue())
        for name, data in (raw or {}).items():
            zf.writestr(f"{name}.npy", data)


def _header_claiming(shape: tuple, dtype: str = "<f8") -> bytes:
    """A .npy header claiming ``shape`` followed by a few bytes of data."""
    d = repr({"descr": dtype, "fortran_order": False, "shape": shape})
    pad = 64 - (10 + len(d) + 1) % 64
    text = (d + " " * pad + "\n").encode()
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(text)) + text + b"\0" * 16


def _mutations(a: dict) -> dict:
    """name -> a function (folder) that damages a copy of a good folder."""
    K, R = a["pos"].shape[:2]

    def npz(**changes):
        def f(folder):
            arrays = {k: v for k, v in a.items()}
            raw = changes.pop("_raw", None)
            for k, v in changes.items():
                if v is None:
                    arrays.pop(k)
                else:
                    arrays[k] = v
            _write_npz(folder / "trajectory.npz", arrays, raw)
        return f

    def text(name, content):
        def f(folder):
            (folder / name).write_bytes(content)
        return f

    def manifest_edit(fn):
        def f(folder):
            m = json.loads((folder / "manifest.json").read_text())
            fn(m)
            (folder / "manifest.json").write_text(json.dumps(m))
        return f

    return {
        "object array": npz(pos=np.array([object()] * 3, dtype=object)),
        "object names": npz(names=np.array(["a"] * R, dtype=object)),
        "missing pos": npz(pos=None),
        "missing t": npz(t=None),
        "wrong shape": npz(vel=np.zeros((K, R, 3))),
        "wrong dtype": npz(pos=a["pos"].astype(np.complex128)),
        "too many samples": npz(t=np.zeros(10**6)),
        "10 GB header": npz(_raw={"u_cmd_big": _header_claiming((10**9, R, 2))},
                            u_cmd=None),
        "10 GB header on a known array": npz(pos=None, _raw={"pos": _header_claiming(
            (K, R, 2 * 10**8))}),
        "short data": npz(pos=None, _raw={"pos": _header_claiming((K, R, 2))}),
        "structured dtype": npz(rho=np.zeros(K, dtype=[("a", "f8")])),
        "steps lie": npz(steps=np.array(K + 5)),
        "roles lie": npz(roles=np.ones(R, dtype=np.int8)),
        # names are the scene's (leader_m, follower_m): a duplicate lost a figure's CSV
        # column, a newline split INDEX.md's lines
        "names duplicated": npz(names=np.array(["follower_3" if i == 4 else n
                                                for i, n in enumerate(a["names"])])),
        "names with a newline": npz(names=np.array([n + ("\nx" if i == 4 else "")
                                                    for i, n in enumerate(a["names"])])),
        "names swapped": npz(names=a["names"][::-1].copy()),
        # the figures' axes and the viewer's clock come from these (tracebacks before)
        "t reversed": npz(t=a["t"][::-1].copy()),
        "t not a number": npz(t=np.full(K, np.nan)),
        "pos infinite inside": npz(pos=np.where(np.arange(K)[:, None, None] == K // 2,
                                                np.inf, a["pos"])),
        "leader infinite inside": npz(leader=np.where(
            np.arange(K)[:, None, None] == 1, np.inf, a["leader"])),
        # the reference is the scenario's, finite and below mjMAXVAL in every sample (a
        # last one that was not raised in Figures 3 and 6)
        "leader not finite at the end": npz(leader=np.where(
            np.arange(K)[:, None, None] == K - 1, np.nan, a["leader"])),
        "leader huge at the end": npz(leader=np.where(
            np.arange(K)[:, None, None] == K - 1, 1e300, a["leader"])),
        "not a zip": text("trajectory.npz", b"PK\x03\x04garbage"),
        "empty npz": text("trajectory.npz", b""),
        "npz is a folder": lambda folder: ((folder / "trajectory.npz").unlink(),
                                           (folder / "trajectory.npz").mkdir()),
        "manifest missing": lambda folder: (folder / "manifest.json").unlink(),
        "manifest broken": text("manifest.json", b'{"scenario": {'),
        "manifest deep": text("manifest.json", b"[" * 100_000 + b"]" * 100_000),
        "manifest nan": text("manifest.json", b'{"scenario": NaN}'),
        "manifest not utf-8": text("manifest.json", b'{"a": "\xff"}'),
        "manifest list": text("manifest.json", b"[1, 2]"),
        "manifest bad scenario": manifest_edit(lambda m: m["scenario"].update(horizon=-1)),
        "manifest no scenario": manifest_edit(lambda m: m.pop("scenario")),
        "zip bomb": npz(pos=None, _raw={"pos": _bomb_entry(K, R)}),
        "encrypted entry": _encrypted,
        "path in zip": npz(_raw={"../../evil": b"x"}),
        "last entry's data past the end": _data_past_the_end,
        # zipfile raises NotImplementedError for what it cannot read
        "zip version 18.6": lambda folder: _central(folder, 6, b"\xba"),
        "compressed patched data": lambda folder: _central(folder, 8, b"\x20"),
        "strong encryption": lambda folder: _central(folder, 8, b"\x40"),
        "deflate stream broken at its start": lambda folder: _broken_deflate(folder, a, 0),
        "deflate stream broken in the data": lambda folder: _broken_deflate(folder, a, None),
    }


def _encrypted(folder: Path) -> None:
    """The first entry of trajectory.npz flagged encrypted in the central directory (its
    bytes unchanged): zipfile's open raised RuntimeError, a traceback."""
    path = folder / "trajectory.npz"
    data = bytearray(path.read_bytes())
    at = data.find(b"PK\x01\x02")
    data[at + 8] |= 0x1                    # general purpose flag bit 0: encrypted
    path.write_bytes(bytes(data))


def _central(folder: Path, at: int, value: bytes) -> None:
    """Byte ``at`` of trajectory.npz's first central directory header ORed with ``value``
    (6: the version needed to extract; 8: the flags)."""
    path = folder / "trajectory.npz"
    data = bytearray(path.read_bytes())
    first = data.find(b"PK\x01\x02")
    data[first + at] |= value[0]
    path.write_bytes(bytes(data))


def _data_past_the_end(folder: Path) -> None:
    """The last entry's local header says 65535 bytes of extra field, so that its data
    starts past the end of the file: zipfile raises an EOFError with no message, and the
    reader's first line of "" was an IndexError."""
    path = folder / "trajectory.npz"
    data = bytearray(path.read_bytes())
    last = data.rfind(b"PK\x03\x04")
    data[last + 28:last + 30] = struct.pack("<H", 0xFFFF)
    assert len(data) - last < 0xFFFF
    path.write_bytes(bytes(data))


def _broken_deflate(folder: Path, arrays: dict, cut: int | None) -> None:
    """trajectory.npz written whole but for ``r_hat``, a deflated entry whose stream turns
    invalid (a reserved block type) at byte ``cut`` of its .npy, or (None) at its last 64
    bytes (past the 4096 that zipfile inflates for the header's read), the whole array's
    size declared: zlib.error, which the reader did not catch, came from the header's read
    or the array's."""
    import zlib

    def deflated(npy: bytes, upto: int) -> bytes:
        packer = zlib.compressobj(1, zlib.DEFLATED, -15)
        good = packer.compress(npy[:upto])
        if upto == len(npy):
            return good + packer.flush()
        return good + packer.flush(zlib.Z_FULL_FLUSH) + b"\x07" * 64

    local, central = bytearray(), bytearray()
    for name, array in arrays.items():
        buf = io.BytesIO()
        np.lib.format.write_array(buf, np.asanyarray(array))
        npy = buf.getvalue()
        upto = len(npy)
        if name == "r_hat":
            assert len(npy) > 4096 + 64
            upto = len(npy) - 64 if cut is None else cut
        data = deflated(npy, upto)
        fields = struct.pack("<HHHHHIIIHH", 20, 0, zipfile.ZIP_DEFLATED, 0, 0x21,
                             zlib.crc32(npy), len(data), len(npy), len(name) + 4, 0)
        central += (b"PK\x01\x02" + struct.pack("<H", 20) + fields
                    + struct.pack("<HHHII", 0, 0, 0, 0, len(local)) + f"{name}.npy".encode())
        local += b"PK\x03\x04" + fields + f"{name}.npy".encode() + data
    n = len(arrays)
    (folder / "trajectory.npz").write_bytes(bytes(
        local + central + b"PK\x05\x06" + struct.pack("<HHHHIIH", 0, 0, n, n, len(central),
                                                      len(local), 0)))


def _bomb_entry(K: int, R: int) -> bytes:
    """A valid header for (K, R, 2) followed by far more data than it describes."""
    return _header_claiming((K, R, 2))[:-16] + b"\0" * (K * R * 2 * 8 + 50_000_000)


@pytest.fixture(scope="module")
def cases(good):
    return _mutations(log.load(good / "trajectory.npz"))


def _rehash(folder: Path) -> None:
    """The manifest's digest of trajectory.npz made that of the file there now: a hostile
    folder can forge it, so the reader's own checks of the arrays must hold without it."""
    path, npz = folder / "manifest.json", folder / "trajectory.npz"
    try:
        m = json.loads(path.read_text())
    except (OSError, ValueError, RecursionError):
        return
    if isinstance(m, dict) and isinstance(m.get("files_sha256"), dict) and npz.is_file():
        m["files_sha256"]["trajectory.npz"] = sha256(npz)
        path.write_text(json.dumps(m))


def _damaged(good: Path, tmp: Path, mutate, rehash: bool = True) -> Path:
    folder = tmp / "damaged"
    shutil.copytree(good, folder)
    mutate(folder)
    if rehash:
        _rehash(folder)
    return folder


def test_every_damage_is_one_line_naming_file_and_array(good, cases, tmp_path, capsys):
    for name, mutate in cases.items():
        folder = _damaged(good, tmp_path / name.replace(" ", "_"), mutate)
        rc = cli.main(["figures", str(folder), "--no-variants", "--only", "1", "--out",
                       str(tmp_path / "figs")])
        err = capsys.readouterr().err
        assert rc == 2, (name, err)
        assert err.count("\n") == 1 and "Traceback" not in err, (name, err)
        assert "trajectory.npz" in err or "manifest.json" in err, (name, err)
        assert "SHA-256" not in err, (name, err)   # the arrays' own checks, not the digest
        assert not (tmp_path / "figs").exists(), name


@pytest.mark.parametrize("damage,why", [
    ("edited", "its SHA-256 differs from the one manifest.json records"),
    ("symlink", "trajectory.npz: a symbolic link"),
    ("manifest symlink", "manifest.json: a symbolic link"),
])
def test_a_trajectory_that_is_not_the_one_its_run_wrote_is_refused(good, tmp_path, capsys,
                                                                  damage, why):
    """An array changed after the run (a NaN written into pos, every header still right),
    or a file that is a link to elsewhere: one line, exit 2, nothing drawn."""
    def mutate(folder):
        npz = folder / "trajectory.npz"
        if damage == "edited":
            a = log.load(npz)
            a["pos"][1, 2, 0] = np.nan
            _write_npz(npz, a)
        else:
            name = "trajectory.npz" if damage == "symlink" else "manifest.json"
            (folder / name).rename(tmp_path / name)
            (folder / name).symlink_to(tmp_path / name)

    folder = _damaged(good, tmp_path, mutate, rehash=False)
    rc = cli.main(["figures", str(folder), "--no-variants", "--only", "1", "--out",
                   str(tmp_path / "figs")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and why in err, err
    assert not (tmp_path / "figs").exists()


def test_unknown_arrays_are_bounded_together_not_only_each(good, tmp_path):
    """Arrays the reader does not know may hold EXTRA_BYTES_PER_ROBOT_SAMPLE per robot and
    sample all together: many entries each within that limit, deflated from zeros, made a
    small file allocate any amount (2000 of them: a 0.9 MB file, 230 MB read)."""
    a = log.load(good / "trajectory.npz")
    K, R = a["pos"].shape[:2]
    each = np.zeros((K, rundir.EXTRA_BYTES_PER_ROBOT_SAMPLE * R // 8))   # at the limit
    folder = tmp_path / "run"
    shutil.copytree(good, folder)
    _write_npz(folder / "trajectory.npz", {**a, "extra_a": each})
    _rehash(folder)
    assert rundir.read(folder).arrays["extra_a"].shape == each.shape   # one: read
    _write_npz(folder / "trajectory.npz", {**a, **{f"extra_{i}": each for i in range(3)}})
    _rehash(folder)
    with pytest.raises(ScenarioError) as info:
        rundir.read(folder)
    assert "trajectory.npz: extra_1" in str(info.value), info.value
    assert "does not know" in str(info.value) and "\n" not in str(info.value)


@pytest.mark.parametrize("scenario", ["paper_omni3", "paper_diffdrive"])
def test_a_wheeled_run_folder_reads_back_with_its_joint_positions(tmp_path, scenario):
    """joint_pos (K, nq) float32, an array the reader does not know, is within the bound."""
    out = tmp_path / "run"
    assert cli.main(["run", scenario, "--horizon", "0.02", "--no-video", "--no-figures",
                     "--no-report", "--quiet", "--out", str(out)]) == 0
    run = rundir.read(out)
    assert run.arrays["joint_pos"].shape[0] == run.arrays["t"].size


@pytest.mark.parametrize("edit,where", [
    ({"complete": "no"}, "manifest.json: complete: expected true or false"),
    ({"complete": 1}, "manifest.json: complete: expected true or false"),
    ({"files_sha256": [1]}, "manifest.json: files_sha256: expected a mapping"),
    ({"files_sha256": {"trajectory.npz": 5}},
     "manifest.json: files_sha256.trajectory.npz: expected a SHA-256 digest"),
    ({"files_sha256": {"model.xml": "beef"}},
     "manifest.json: files_sha256.model.xml: expected a SHA-256 digest"),
])
def test_the_manifests_keys_the_readers_act_on_are_checked(good, tmp_path, capsys, edit,
                                                           where):
    """complete and files_sha256 of another kind: `view` replayed a run whose complete is
    "no" as complete (figures refused it), and a files_sha256 that is not a mapping of
    digests turned the digest checks off without a word (both read it, exit 0). One line,
    exit 2, from both now."""
    from fptfc_mj.viewer import app

    folder = tmp_path / "run"
    shutil.copytree(good, folder)
    m = json.loads((folder / "manifest.json").read_text())
    m.update(edit)
    (folder / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ScenarioError) as info:
        app.ReplaySource(folder)
    assert where in str(info.value), info.value
    rc = cli.main(["figures", str(folder), "--no-variants", "--only", "1", "--out",
                   str(tmp_path / "figs")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and where in err, err
    assert not (tmp_path / "figs").exists()


def test_a_trajectory_larger_than_its_run_writes_is_refused_before_its_digest(good, tmp_path,
                                                                              capsys):
    """Its digest was taken first, whatever the size: a 4 GB file took 14 s to be refused,
    a 1 TB one an hour. A size beyond what a run of the manifest's scenario writes is
    refused at once now, one line, exit 2; a run's own is far below the bound."""
    import re

    folder = tmp_path / "run"
    shutil.copytree(good, folder)
    size = 2**30
    with open(folder / "trajectory.npz", "r+b") as fh:
        fh.truncate(size)                                            # sparse: no disk used
    rc = cli.main(["figures", str(folder), "--no-variants", "--only", "1", "--out",
                   str(tmp_path / "figs")])
    err = capsys.readouterr().err
    assert rc == 2 and re.fullmatch(
        f"fptfc-mj: error: {re.escape(str(folder))}/trajectory.npz: {size} bytes, more than a "
        r"run of the manifest's scenario writes \(at most (\d+)\)\n", err), err
    assert not (tmp_path / "figs").exists()
    limit = rundir.max_npz_bytes(rundir.read(good).scenario)
    assert (good / "trajectory.npz").stat().st_size < limit / 4 and f"at most {limit})" in err


def test_a_fifo_in_the_trajectorys_place_is_refused_not_waited_on(good, tmp_path):
    """trajectory.npz a FIFO: its digest's read waited for a writer for ever (figures and
    view hung). 'not a regular file', exit 2."""
    import os
    import subprocess
    import sys

    folder = tmp_path / "run"
    shutil.copytree(good, folder)
    (folder / "trajectory.npz").unlink()
    os.mkfifo(folder / "trajectory.npz")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    try:
        done = subprocess.run([sys.executable, "-m", "fptfc_mj.cli", "figures", str(folder),
                               "--no-variants", "--only", "1", "--out", str(tmp_path / "figs")],
                              capture_output=True, text=True, timeout=60, env=env)
    except subprocess.TimeoutExpired:
        pytest.fail("figures waited on the FIFO")
    assert (done.returncode, done.stderr) == (
        2, f"fptfc-mj: error: {folder}/trajectory.npz: not a regular file\n")


def test_reading_a_run_folder_imports_no_mujoco(good):
    """rundir.read checks the arrays against the scenario alone: the check of the names
    took the scene's naming from fptfc_mj.sim.model, which imports MuJoCo."""
    import os
    import subprocess
    import sys

    code = ("import sys; from fptfc_mj.output import rundir; rundir.read(sys.argv[1]); "
            "print('mujoco' in sys.modules)")
    done = subprocess.run([sys.executable, "-c", code, str(good)], capture_output=True,
                          text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert (done.returncode, done.stdout) == (0, "False\n"), done.stderr


KEYS = st.sampled_from(sorted(rundir.ARRAYS))
DTYPES = st.sampled_from(["<f8", "<f4", "|b1", "<i8", "|u1", "<U8", "<c16", "|O", "|V8"])
SHAPES = st.lists(st.integers(0, 2**40), min_size=0, max_size=4).map(tuple)


@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
@given(key=KEYS, dtype=DTYPES, shape=SHAPES)
def test_generated_headers_never_allocate_or_crash(good, tmp_path_factory, key, dtype, shape):
    """Any header for any array: the reader accepts only what matches the scenario and
    otherwise raises one ScenarioError naming that array; it never allocates what the
    header claims (shapes up to 2^40 per axis)."""
    folder = tmp_path_factory.mktemp("hdr")
    shutil.copy(good / "manifest.json", folder / "manifest.json")
    a = log.load(good / "trajectory.npz")
    a.pop(key)
    _write_npz(folder / "trajectory.npz", a, {key: _header_claiming(shape, dtype)})
    _rehash(folder)
    with pytest.raises(ScenarioError) as info:
        rundir.read(folder)
    assert "trajectory.npz" in str(info.value) and "\n" not in str(info.value)


def test_the_trajectory_stores_what_does_not_compress_and_loads_with_numpy(tmp_path):
    """trajectory.npz: entries that deflate well (NaN, zeros, flags) are deflated, the
    trajectories themselves stored; numpy.load reads every array back exactly, each
    entry the bytes numpy.save writes; two saves of the same arrays are the same bytes, and
    the digest save returns is the file's SHA-256."""
    rng = np.random.default_rng(0)
    arrays = {"noisy": rng.normal(size=(4000, 9, 2)), "nan": np.full((4000, 9, 2), np.nan),
              "zeros": np.zeros((4000, 9, 2)), "flags": np.zeros((4000, 9), bool),
              "names": np.array(["leader_1", "follower_2"]), "steps": np.array(4000)}
    arrays["fortran"] = np.asfortranarray(rng.normal(size=(50, 3)))
    arrays["strided"] = rng.normal(size=(100, 4))[::3]
    digest = log.save(tmp_path / "a.npz", arrays)
    log.save(tmp_path / "b.npz", arrays)
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    assert digest == hashlib.sha256((tmp_path / "a.npz").read_bytes()).hexdigest()
    with zipfile.ZipFile(tmp_path / "a.npz") as zf:
        for name, value in arrays.items():
            npy = io.BytesIO()
            np.save(npy, np.ascontiguousarray(value) if value.ndim else value)
            assert zf.read(f"{name}.npy") == npy.getvalue(), name
    with zipfile.ZipFile(tmp_path / "a.npz") as zf:
        kinds = {i.filename[:-4]: i.compress_type for i in zf.infolist()}
    assert kinds["noisy"] == zipfile.ZIP_STORED
    assert {kinds[k] for k in ("nan", "zeros", "flags")} == {zipfile.ZIP_DEFLATED}
    with np.load(tmp_path / "a.npz", allow_pickle=False) as back:
        assert sorted(back.files) == sorted(arrays)
        for k, v in arrays.items():
            np.testing.assert_array_equal(back[k], v, strict=True)
