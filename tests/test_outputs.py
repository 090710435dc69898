"""Output folders: no command writes outside its output folder or deletes a file it did not
write; destinations are validated before any work; publishing is safe under concurrency."""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import os
import stat
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from fptfc_mj import cli
from fptfc_mj.errors import OutputError
from fptfc_mj.output import files

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.yaml"


def snapshot(root: Path) -> dict[str, str]:
    """Every path under ``root``: a hash of each file's bytes, 'dir' for folders."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for d in dirnames:
            out[os.path.relpath(os.path.join(dirpath, d), root)] = "dir"
        for f in filenames:
            p = os.path.join(dirpath, f)
            out[os.path.relpath(p, root)] = hashlib.sha256(Path(p).read_bytes()).hexdigest()
    return out


def sweep_file(folder: Path) -> Path:
    path = folder / "tiny_sweep.yaml"
    path.write_text(f"name: tiny\nbase: {PAPER}\nset: [horizon=0.01]\n"
                    "grid:\n  controller.gamma: [1.0, 2.0]\n")
    return path


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("rf") / "run"
    assert cli.main(["run", str(PAPER), "--horizon", "0.02", "--no-video", "--no-figures",
                     "--no-report", "--quiet", "--out", str(out)]) == 0
    return out


def command(name: str, out: Path, tmp: Path, run_folder: Path) -> list[str]:
    """argv of command ``name`` writing to ``out``, with the shortest horizon it takes."""
    return {
        "run": ["run", str(PAPER), "--horizon", "0.01", "--no-video", "--no-figures",
                "--no-report", "--quiet", "--out", str(out)],
        "compare": ["compare", str(PAPER), "--horizon", "0.01", "--controllers", "linear",
                    "--quiet", "--out", str(out)],
        "sweep": ["sweep", str(sweep_file(tmp)), "--workers", "1", "--quiet", "--out",
                  str(out)],
        # the open-loop study's default: 1 s, or the horizon where that is shorter
        "validate": ["validate", str(PAPER), "--horizon", "0.02", "--ladder-horizon",
                     "0.01", "--quiet", "--out", str(out)],
        "figures": ["figures", str(run_folder), "--no-variants", "--only", "1,15", "--out",
                    str(out)],
    }[name]


COMMANDS = ("run", "compare", "sweep", "validate", "figures")


def user_sandbox(root: Path) -> Path:
    """A user's tree: files at the top, a folder that looks like a run (metrics.json,
    manifest.json) but is not one, a nested note."""
    root.mkdir()
    (root / "thesis.tex").write_text("precious")
    work = root / "work"
    work.mkdir()
    (work / "metrics.json").write_text('{"complete": true}')
    (work / "manifest.json").write_text("{}")
    (work / "notes.md").write_text("keep me")
    return root


@pytest.mark.parametrize("name", COMMANDS)
def test_every_command_writes_only_into_its_output_folder(name, tmp_path, run_folder,
                                                          restore_signals, monkeypatch):
    sandbox = user_sandbox(tmp_path / "sandbox")
    monkeypatch.chdir(sandbox)
    aside = tmp_path / "aside"
    aside.mkdir()
    out = sandbox / "results" / "out"
    before = snapshot(sandbox)
    rc = cli.main(command(name, out, aside, run_folder))
    assert rc == 0
    after = snapshot(sandbox)
    changed = {p for p in set(before) | set(after) if before.get(p) != after.get(p)}
    inside = {"results", "results/out"}
    assert changed and all(p in inside or p.startswith("results/out/") for p in changed), \
        sorted(p for p in changed if not p.startswith("results/out"))
    for p, h in before.items():
        assert after[p] == h  # nothing of the user's touched
    if name == "validate":  # horizon 0.02 s < T_phi: no row has a number to judge
        lad = json.loads((out / "validation.json").read_text())["ladder"]
        assert lad["worst"] is None and "no ladder row" in lad["worst_reason"]
    # published with normal permissions
    mask = files._umask()
    assert stat.S_IMODE(out.stat().st_mode) == 0o777 & ~mask
    for f in out.rglob("*"):
        if f.is_file():
            assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~mask, f
    # a rerun into its own folder is allowed and leaves nothing beside it (validate, the
    # slowest, publishes through the same files.publish as the others)
    if name != "validate":
        assert cli.main(command(name, out, aside, run_folder)) == 0
    assert sorted(p.name for p in out.parent.iterdir()) == ["out"]


@pytest.mark.parametrize("name", COMMANDS)
def test_every_command_refuses_user_folders_before_any_work(name, tmp_path, run_folder,
                                                            restore_signals, monkeypatch,
                                                            capsys):
    sandbox = user_sandbox(tmp_path / "sandbox")
    aside = tmp_path / "aside"
    aside.mkdir()
    monkeypatch.chdir(sandbox / "work")
    targets = [sandbox / "work", sandbox, Path("."), Path(""), Path("/"), sandbox / "thesis.tex",
               sandbox / ("x" * 240), Path("..")]
    before = snapshot(sandbox)
    for target in targets:
        argv = command(name, target, aside, run_folder)
        rc = cli.main(argv)
        err = capsys.readouterr().err
        assert rc == 2, (target, err)
        assert err.count("\n") == 1 and "Traceback" not in err, err
        assert snapshot(sandbox) == before, target


names = st.sampled_from(["metrics.json", "manifest.json", files.MARKER, "figures", "notes.txt",
                         "trajectory.npz", "REPORT.md", "variants", "a b", "ü"])
contents = st.one_of(
    st.binary(max_size=40),
    st.just(b'{"complete": true}'),
    st.builds(lambda fs: json.dumps({"written_by": "fptfc-mj", "kind": "run", "files": fs})
              .encode(), st.lists(st.sampled_from(["metrics.json", "REPORT.md"]), max_size=2)))


@settings(max_examples=15, deadline=None, suppress_health_check=list(HealthCheck))
@given(layout=st.dictionaries(names, contents, min_size=1, max_size=5),
       name=st.sampled_from(COMMANDS), nested=st.booleans())
def test_generated_user_folders_are_never_replaced(tmp_path_factory, run_folder, layout, name,
                                                   nested, restore_signals):
    """Whatever a user's folder holds (names and contents a run has, a forged marker that
    does not list everything), a command given it as --out refuses it and changes nothing."""
    tmp = tmp_path_factory.mktemp("gen")
    folder = tmp / "user"
    folder.mkdir()
    for n, data in layout.items():
        (folder / n).write_bytes(data)
    if nested:
        (folder / "sub").mkdir()
        (folder / "sub" / "deep.txt").write_text("x")
    before = snapshot(folder)
    assume(files.foreign_entry(folder) is not None)  # a listed marker: the project's folder
    rc = cli.main(command(name, folder, tmp, run_folder)[:-2] + ["--out", str(folder)])
    assert rc == 2
    assert snapshot(folder) == before


def test_a_folder_holding_a_run_and_a_user_file_is_refused(tmp_path, restore_signals, capsys):
    out = tmp_path / "run"
    argv = ["run", str(PAPER), "--horizon", "0.01", "--no-video", "--no-figures",
            "--no-report", "--quiet", "--out", str(out)]
    assert cli.main(argv) == 0
    (out / "my_analysis.py").write_text("print(1)")
    assert cli.main(argv) == 2
    assert "my_analysis.py" in capsys.readouterr().err
    assert (out / "my_analysis.py").read_text() == "print(1)"


KINDS = {"run": "run", "compare": "compare", "sweep": "sweep", "validate": "validation",
         "figures": "figures"}


@pytest.fixture(scope="module")
def folders_of_each_kind(tmp_path_factory, run_folder):
    """An output folder written by each command."""
    tmp = tmp_path_factory.mktemp("kinds")
    out = {}
    for name in COMMANDS:
        out[name] = tmp / name
        assert cli.main(command(name, out[name], tmp, run_folder)) == 0
    return out


@pytest.mark.parametrize("name", COMMANDS)
def test_a_command_refuses_the_folder_of_another_command(name, folders_of_each_kind,
                                                         run_folder, tmp_path, capsys,
                                                         restore_signals):
    """`figures RUN --out RUN` would replace the run with its figures, `run --out SWEEP` a
    sweep with a run: each command replaces only a folder of its own kind (exit 2, one
    line, nothing changed)."""
    for other, folder in folders_of_each_kind.items():
        if other == name:
            continue
        before = snapshot(folder)
        assert cli.main(command(name, folder, tmp_path, run_folder)) == 2, other
        assert capsys.readouterr().err.strip().splitlines() == [
            f"fptfc-mj: error: output folder {str(folder)!r} holds a {KINDS[other]} folder, "
            f"not a {KINDS[name]} folder; choose another --out"]
        assert snapshot(folder) == before


@pytest.mark.parametrize("name", COMMANDS)
def test_a_command_refuses_a_sub_folder_that_is_part_of_another_commands_folder(
        name, folders_of_each_kind, run_folder, tmp_path, capsys, restore_signals):
    """A sweep's variants/ (its records, no marker of their own) was replaced by figures, a
    run or a second sweep, exit 0: the sub-folder's kind is its parent's; only `figures`
    redraws a run's figures/."""
    sweep = folders_of_each_kind["sweep"]
    records = sweep / "variants"
    before = snapshot(sweep)
    assert cli.main(command(name, records, tmp_path, run_folder)) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        f"fptfc-mj: error: output folder {str(records)!r} is part of a sweep folder "
        f"({str(sweep)!r}), not a {KINDS[name]} folder; choose another --out"]
    assert snapshot(sweep) == before
    assert cli.main(["run", str(PAPER), "--horizon", "0.02", "--no-video", "--quiet",
                     "--out", str(tmp_path / "drawn")]) == 0
    drawn = tmp_path / "drawn" / "figures"
    assert cli.main(command(name, drawn, tmp_path, tmp_path / "drawn")) == (
        0 if name == "figures" else 2)


def test_an_output_path_nested_past_the_limit_is_refused_before_any_work(tmp_path, capsys):
    # a RecursionError from pathlib (1.2 MB of traceback), after the simulation
    deep = tmp_path.joinpath(*["d"] * files.MAX_DEPTH)
    assert cli.main(command("run", deep, tmp_path, tmp_path)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"folders; the limit is {files.MAX_DEPTH}" in err
    assert not (tmp_path / "d").exists()


def test_another_commands_output_nested_in_a_folder_outlives_its_replacement(
        tmp_path, run_folder, restore_signals, capsys):
    """`validate` writes renders/<name>/validation/ inside the run folder renders/<name>/:
    a rerun of the run keeps it (moved into the new folder, its bytes unchanged), before
    or after the first run; figures drawn from the replaced run go with it; a nested output
    where the command writes a file of its own is never removed."""
    run = ["run", str(PAPER), "--horizon", "0.01", "--no-video", "--no-figures",
           "--quiet"]
    out = tmp_path / "paper"
    validation = command("validate", out / "validation", tmp_path, run_folder)
    assert cli.main(validation) == 0                       # before any run
    kept = snapshot(out / "validation")
    assert cli.main(run + ["--out", str(out)]) == 0
    assert snapshot(out / "validation") == kept
    assert files.foreign_entry(out) is None
    assert cli.main(["figures", str(out), "--no-variants", "--only", "1", "--out",
                     str(out / "drawn")]) == 0
    assert cli.main(run + ["--out", str(out), "--set", "seed=1"]) == 0   # a rerun
    assert snapshot(out / "validation") == kept
    assert not (out / "drawn").exists()   # drawn from the run replaced
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []
    other = tmp_path / "other"
    assert cli.main(command("validate", other / "REPORT.md", tmp_path, run_folder)) == 0
    kept = snapshot(other)
    assert cli.main(run + ["--out", str(other)]) == 2
    assert "holds 'REPORT.md', another fptfc-mj output" in capsys.readouterr().err
    assert snapshot(other) == kept


def test_a_nested_output_that_cannot_be_carried_is_kept_and_named(tmp_path):
    """Where the new folder already has the nested output's name (a race), the replaced
    folder is kept under a name no clean-up removes, and the error names it."""
    old, dest = tmp_path / ".out.old-1-ab", tmp_path / "out"
    for folder in (old / "validation", dest / "validation"):
        folder.mkdir(parents=True)
        files.write_marker(folder, "validation")
    (old / "validation" / "ladder.csv").write_text("kept")
    with pytest.raises(OutputError, match=r"could not keep 'validation' in .*the replaced "
                                          r"folder, with it, is '.*/out\.replaced-[0-9a-f]{8}'"):
        files._carry(old, dest, ["validation"])
    (kept,) = tmp_path.glob("out.replaced-*")
    assert (kept / "validation" / "ladder.csv").read_text() == "kept" and not old.exists()
    assert files.remove_leftovers(dest) == [] and kept.exists()


def _publisher(args):
    dest, tag, rounds = args
    for i in range(rounds):
        staging = files.staging_dir(Path(dest))
        (staging / "who.txt").write_text(f"{tag} {i}")
        (staging / "metrics.json").write_text('{"complete": true}')
        files.publish(staging, Path(dest), complete=True)
    return tag


def test_concurrent_publishes_last_complete_writer_wins(tmp_path):
    dest = tmp_path / "out"
    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        done = pool.map(_publisher, [(str(dest), "a", 15), (str(dest), "b", 15)])
    assert sorted(done) == ["a", "b"]
    who = (dest / "who.txt").read_text()
    assert who in ("a 14", "b 14")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert files.foreign_entry(dest) is None


def test_a_folder_of_another_kind_made_since_the_check_is_not_replaced(tmp_path):
    """A sweep that began writing in place after a compare had checked the same --out:
    the compare's publish replaced the sweep's folder (its records and results.csv gone,
    the sweep had said 'wrote'). It is refused at the publish, as it is up front."""
    dest = tmp_path / "out"
    staging = files.staging_dir(dest, kind="compare")
    (staging / "table1.md").write_text("t")
    sweep = files.OwnedFolder(dest, "sweep")
    sweep.claim("results.csv")
    (dest / "results.csv").write_text("id\n")
    with pytest.raises(OutputError, match="now holds a sweep folder, not a compare folder"):
        files.publish(staging, dest, complete=True)
    assert (dest / "results.csv").read_text() == "id\n"
    assert files.read_marker(dest)["kind"] == "sweep"


@pytest.mark.parametrize("entry", [["x"], {"a": 1}, 5, None])
def test_a_marker_whose_entries_are_not_paths_is_not_the_projects(tmp_path, entry):
    """A marker listing a list or a mapping (never written by the project) was taken as
    the project's: a sweep into the folder ended in a TypeError traceback (unhashable
    type), exit 1. The folder is another's now: refused, one line, nothing touched."""
    dest = tmp_path / "out"
    dest.mkdir()
    (dest / "results.csv").write_text("mine\n")
    (dest / files.MARKER).write_text(json.dumps(
        {"written_by": "fptfc-mj", "kind": "sweep", "files": ["results.csv", entry]}))
    assert files.read_marker(dest) == {}
    with pytest.raises(OutputError, match="holds 'results.csv', which fptfc-mj did not "
                       "write"):
        files.OwnedFolder(dest, "sweep")
    assert (dest / "results.csv").read_text() == "mine\n"


def test_leftovers_of_a_killed_run_are_removed_by_the_next(tmp_path):
    dest = tmp_path / "out"
    staging = files.staging_dir(dest)
    (staging / "half.npz").write_bytes(b"x")
    dead = 2**22 + 12345  # above the usual pid_max: no such process
    left = staging.with_name(f".out.{dead}.deadbeef.partial")
    staging.rename(left)
    old = tmp_path / f".out.old-{dead}-cafe0001"
    old.mkdir()
    files.write_marker(old, "run")
    foreign = tmp_path / f".out.{dead}.00.partial"   # matches the pattern, but no marker
    foreign.mkdir()
    s2 = files.staging_dir(dest)
    (s2 / "metrics.json").write_text('{"complete": true}')
    files.publish(s2, dest, complete=True)
    assert not left.exists() and not old.exists()
    assert foreign.exists()  # never removed: the project did not mark it


def test_destination_errors_name_the_problem(tmp_path):
    with pytest.raises(OutputError, match="file-system root"):
        files.check_destination("/")
    with pytest.raises(OutputError, match="empty"):
        files.check_destination("")
    f = tmp_path / "f"
    f.write_text("x")
    with pytest.raises(OutputError, match="not a folder"):
        files.check_destination(f / "sub")
    link = tmp_path / "link"
    link.symlink_to(tmp_path)
    with pytest.raises(OutputError, match="is a symbolic link"):
        files.check_destination(link)


def test_a_mount_point_as_the_output_is_refused_before_any_work(tmp_path, monkeypatch,
                                                                capsys):
    """``--out /out`` where /out is a mounted volume (a container's): the run used to
    simulate, render and then fail to rename its folder into place (EBUSY, exit 4). It is
    refused first, exit 2, nothing written; a folder inside it is fine."""
    mnt = tmp_path / "volume"
    mnt.mkdir()
    real = os.path.ismount
    monkeypatch.setattr(os.path, "ismount", lambda p: Path(p) == mnt or real(p))
    assert cli.main(["run", str(PAPER), "--out", str(mnt), "--horizon", "0.01",
                     "--no-video", "--no-figures", "--no-report", "--quiet"]) == 2
    assert capsys.readouterr().err == (
        f"fptfc-mj: error: output {str(mnt)!r} is a mount point, which a command cannot "
        "replace (it publishes its folder by renaming it into place); give a folder inside "
        "it\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["volume"]
    assert list(mnt.iterdir()) == []
    assert files.check_destination(mnt / "run") == mnt / "run"


def test_two_cli_runs_into_one_folder_at_once(tmp_path):
    """The stress case of the issue through the command line: two processes publish into
    the same folder at the same time; both succeed, one complete run is left, nothing
    beside it."""
    import subprocess
    import sys

    out = tmp_path / "out"
    argv = [sys.executable, "-m", "fptfc_mj.cli", "run", str(PAPER), "--horizon", "0.01",
            "--no-video", "--no-figures", "--no-report", "--quiet", "--out", str(out)]
    procs = [subprocess.Popen(argv + ["--set", f"seed={i}"], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, cwd=tmp_path)
             for i in (1, 2)]
    results = [p.communicate(timeout=300) + (p.returncode,) for p in procs]
    for _, err, rc in results:
        assert rc == 0 and "Traceback" not in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    assert files.foreign_entry(out) is None
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["seed"] in (1, 2) and manifest["complete"] is True


def _published(dest: Path, tag: str) -> None:
    staging = files.staging_dir(dest)
    (staging / "who.txt").write_text(tag)
    (staging / "metrics.json").write_text('{"complete": true}')
    files.publish(staging, dest, complete=True)


@pytest.mark.parametrize("replaced", [True, False])
def test_a_folder_moved_aside_while_it_is_checked_is_read_again(tmp_path, monkeypatch,
                                                                replaced):
    """Another writer moving the destination aside while a command checks it (between the
    folder's listing and its marker), then renaming its own in (or not yet): the check
    reads the folder again instead of calling the marker a file fptfc-mj did not write
    (the round-2 corpus: 23 of 4000 concurrent publishes raised)."""
    import shutil

    dest = tmp_path / "out"
    _published(dest, "first")
    real = files.read_marker
    done = []

    def interleaved(folder):
        if Path(folder) == dest and not done:
            done.append(1)
            aside = tmp_path / ".out.old-other"
            os.replace(dest, aside)              # the other writer moves it aside ...
            found = real(folder)                 # ... while this one reads the marker
            if replaced:
                _published(dest, "second")      # ... and renames its own in
            shutil.rmtree(aside)
            return found
        return real(folder)

    monkeypatch.setattr(files, "read_marker", interleaved)
    assert files.check_destination(dest) == dest
    assert done
    monkeypatch.undo()
    _published(dest, "third")
    assert (dest / "who.txt").read_text() == "third"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def _racer(args):
    dest, tag, rounds = args
    failures = []
    for i in range(rounds):
        try:
            staging = files.staging_dir(Path(dest))
            (staging / "who.txt").write_text(f"{tag} {i}")
            (staging / "metrics.json").write_text('{"complete": true}')
            files.publish(staging, Path(dest), complete=i % 3 != 0)
        except Exception as exc:  # noqa: BLE001  (counted: the test asserts there are none)
            failures.append(f"{type(exc).__name__}: {exc}")
    return failures


def test_many_concurrent_publishes_never_raise(tmp_path):
    """Four writers, 150 publishes each into one folder, complete and incomplete runs
    mixed (the .incomplete sibling too): none raises, nothing is left beside the two."""
    dest = tmp_path / "out"
    ctx = mp.get_context("spawn")       # not fork: this process has threads (and locks)
    with ctx.Pool(4) as pool:
        failures = pool.map(_racer, [(str(dest), f"w{k}", 150) for k in range(4)])
    assert [f for fs in failures for f in fs] == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "out.incomplete"]
    assert files.foreign_entry(dest) is None and files.foreign_entry(
        tmp_path / "out.incomplete") is None
