"""Figures 1-16: written by `run` and by `figures` from a run folder, the same bytes."""

from __future__ import annotations

import numpy as np
import pytest

from fptfc_mj import cli
from fptfc_mj.output import figures
from tests.conftest import PAPER, signal_inside
from tests.short_run import SHORT, short_run


def _sets(overrides):
    out = []
    for o in overrides:
        out += ["--set", o]
    return out


def test_run_writes_sixteen_figures_and_figures_redraws_them(tmp_path):
    out = tmp_path / "run"
    rc = cli.main(["run", str(PAPER), "--out", str(out), "--no-video", "--quiet",
                   *_sets(SHORT)])
    assert rc == 0
    pngs = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert pngs == sorted(figures.NAMES.values())
    assert len(pngs) >= 16
    report = (out / "REPORT.md").read_text()
    assert report.count("\n| ") >= 7                          # header + six claims
    for name in pngs:
        assert (out / "figures" / name).stat().st_size > 10_000
    # `figures` reads only trajectory.npz and manifest.json: the same bytes again
    again = tmp_path / "again"
    only = (1, 4, 10, 14)
    assert cli.main(["figures", str(out), "--only", ",".join(map(str, only)), "--out",
                     str(again)]) == 0
    drawn = sorted(p.name for p in again.glob("*.png") if not p.name.startswith("."))
    assert drawn == sorted(figures.NAMES[n] for n in only)
    for n in only:
        name = figures.NAMES[n]
        assert (again / name).read_bytes() == (out / "figures" / name).read_bytes(), name


def test_network_figures_of_a_controller_without_network(tmp_path):
    sc, arrays = short_run("ppc_oracle")
    paths = figures.draw_all(arrays, sc, tmp_path, only=[4, 10, 13])
    assert len(paths) == 3 and all(p.stat().st_size > 5_000 for p in paths)


def test_figures_rejects_a_folder_that_is_not_a_run(tmp_path, capsys):
    assert cli.main(["figures", str(tmp_path)]) == 2
    assert "not a run folder" in capsys.readouterr().err
    assert cli.main(["figures", str(tmp_path), "--only", "17"]) == 2


@pytest.mark.parametrize("args,says", [
    (["--only", ""], "--only: figure numbers are 1-16, got ''"),
    (["--only", "1,,2"], "--only: figure numbers are 1-16, got '1,,2'"),
    (["--figure-format", "png,,pdf"], "--figure-format: '' is not one of png, pdf, svg"),
    (["--figure-format", ","], "--figure-format: '' is not one of png, pdf, svg"),
])
def test_an_empty_entry_in_a_figure_list_is_refused(tmp_path, capsys, args, says):
    """An empty --only is not "every figure", an empty format entry not skipped: refused
    before the folder is read (it is not a run folder here)."""
    assert cli.main(["figures", str(tmp_path), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0], err


def test_every_figure_in_every_format_with_its_csv(tmp_path):
    import csv

    from PIL import Image

    sc, arrays = short_run()
    paths = figures.draw_all(arrays, sc, tmp_path, formats=("png",), dpi=50)
    assert [p.name for p in paths] == list(figures.NAMES.values())
    # every format of two figures (each format is a full draw of every figure: ~1 s each)
    vector = tmp_path / "vector"
    figures.draw_all(arrays, sc, vector, formats=("png", "pdf", "svg"), dpi=50, only=[7, 14])
    for number in (7, 14):
        stem = vector / figures.NAMES[number]
        for ext, magic in ((".png", b"\x89PNG"), (".pdf", b"%PDF"), (".svg", b"<?xml")):
            f = stem.with_suffix(ext)
            assert f.read_bytes()[:len(magic)] == magic, f.name
    for number, name in figures.NAMES.items():
        stem = tmp_path / name
        assert stem.with_suffix(".png").read_bytes()[:4] == b"\x89PNG", name
        with Image.open(stem.with_suffix(".png")) as im:
            # the run tag lives in the metadata, not in the title
            assert "scenario paper" in im.info["Description"]
            assert "[" not in im.info["Title"] and f"Fig. {number}" in im.info["Title"]
        with stem.with_suffix(".csv").open() as fh:
            rows = list(csv.reader(fh))
        assert len(rows) >= 2 and all(len(r) == len(rows[0]) for r in rows), name
    # 50 dpi: a figure of w x h inches is 50 w x 50 h pixels (Fig. 7 is 11 x 4.8 in)
    with Image.open(tmp_path / figures.NAMES[7]) as im:
        assert im.size == (550, 240)
    index = (tmp_path / "INDEX.md").read_text()
    for number in figures.NAMES:
        assert f"(paper Fig. {number}" in index
    # a time series' CSV holds the plotted values: Fig. 7's norms at its sampled times
    with (tmp_path / "fig07_control_input_norm.csv").open() as fh:
        rows = list(csv.reader(fh))
    t = [float(r[0]) for r in rows[1:]]
    k = [int(round(x / (arrays["t"][1] - arrays["t"][0]))) for x in t]
    u = np.linalg.norm(arrays["u_cmd"][k][:, arrays["roles"] == 1], axis=-1)
    got = np.array([[float(c) for c in r[1:]] for r in rows[1:]])
    assert np.allclose(got, u, rtol=1e-6)


def test_figure_flags_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["run", str(PAPER), "--out", str(out), "--no-video", "--no-report",
                     "--quiet", "--figure-format", "svg,png", "--dpi", "40",
                     *_sets(SHORT)]) == 0
    assert (out / "figures" / "fig14_normalized_sliding_error.svg").is_file()
    assert (out / "figures" / "fig14_normalized_sliding_error.png").is_file()
    assert not list((out / "figures").glob("*.pdf"))
    for bad, flag in ((["--figure-format", "png,gif"], "--figure-format"),
                      (["--dpi", "5"], "--dpi")):
        assert cli.main(["figures", str(out), *bad]) == 2
        err = capsys.readouterr().err
        assert flag in err and "Traceback" not in err


def test_each_figure_is_registered_once_with_its_caption_and_paper_figure():
    """Numbers 1-16, one function each; its files, INDEX.md line and NAMES all come from
    that one registration."""
    from fptfc_mj.output.figures import registry

    specs = registry.specs()
    assert list(specs) == list(range(1, 17))
    assert len({s.draw for s in specs.values()}) == 16
    assert len({s.stem for s in specs.values()}) == 16
    for n, s in specs.items():
        assert s.stem == f"fig{n:02d}_{s.draw.__name__}"
        assert s.paper == f"Fig. {n}"
        assert s.index_caption.endswith(f"(paper Fig. {n}" + (f", {s.differs}"
                                                               if s.differs else "") + ").")
        assert figures.NAMES[n] == f"{s.stem}.png" and figures.CAPTIONS[n] == s.index_caption
    import pytest

    with pytest.raises(ValueError, match="registered twice"):
        registry.figure(1, caption="x", paper="Fig. 1")(lambda r: None)


def test_figures_return_what_they_drew(tmp_path):
    """Each figure function returns its figure and its data columns (one length each, or
    the figure's own table)."""
    from matplotlib.figure import Figure

    from fptfc_mj.output.figures import registry
    from fptfc_mj.output.figures.common import Drawn, Run

    sc, arrays = short_run()
    run = Run(arrays, sc)
    for spec in registry.specs().values():
        drawn = spec.draw(run)
        assert isinstance(drawn, Drawn) and isinstance(drawn.figure, Figure), spec.name
        assert drawn.data is None or all(np.ndim(v) == 1 for v in drawn.data.values())


def test_importing_the_figures_package_loads_no_matplotlib():
    import subprocess
    import sys

    code = ("import sys\nfrom fptfc_mj.output.figures import DPI, parse_formats\n"
            "parse_formats('png,svg')\nprint(any(m.startswith('matplotlib') for m in "
            "sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip()
    assert out == "False"


def test_every_figure_of_an_incomplete_run_says_so(tmp_path):
    """A diverged run's figures read like a complete run's cut short (a PNG copied out of
    its folder said nothing of it): each title gets a second line, and INDEX.md a first."""
    from PIL import Image

    from fptfc_mj.scenario.derived import derived

    sc, arrays = short_run()
    K = derived(sc).t.size
    cut = {k: (v[:K // 2] if isinstance(v, np.ndarray) and v.ndim and v.shape[0] == K else v)
           for k, v in arrays.items()}
    end = f"{arrays['t'][K // 2 - 1]:.4f}"
    note = (f"INCOMPLETE RUN: it stopped at t = {end} s of its {sc.horizon:g} s (metrics.json "
            "says why); the data end there")
    for folder, given, said in ((tmp_path / "cut", cut, True), (tmp_path / "whole", arrays,
                                                                  False)):
        paths = figures.draw_all(given, sc, folder)
        assert len(paths) >= 16
        for path in paths:
            assert Image.open(path).text["Title"].endswith("\n" + note) == said, path.name
        index = (folder / "INDEX.md").read_text().splitlines()
        assert (index[2] == f"**{note}.**") == said


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf, 1e308])
def test_a_diverged_last_sample_does_not_stop_the_figures(tmp_path, value):
    """A diverged run's last sample holds what its divergence check stopped at (the reader
    accepts it): a non-finite position, or one whose square overflows. Figures 3 and 6
    scaled their axes by it and raised (Axis limits cannot be NaN or Inf; arange: cannot
    compute length); now they span the other samples."""
    sc, arrays = short_run()
    pos = arrays["pos"].copy()
    pos[-1, -1] = value
    paths = figures.draw_all(dict(arrays, pos=pos), sc, tmp_path, only=[3, 6])
    assert len(paths) == 2 and all(p.stat().st_size > 5_000 for p in paths)


def test_a_run_diverged_at_its_last_sample_has_figures_that_say_so(tmp_path, capsys):
    """A run whose divergence came at its last step logs every sample of its horizon:
    its figures (of run, and redrawn by figures) read as a complete run's, titles and
    INDEX.md saying nothing, though manifest.json says complete: false; figures also ran
    Fig. 8's T_phi runs that run skips for a diverged run. Now both say it, the same
    bytes, and a manifest's 'complete' that is no boolean is refused."""
    import json

    from PIL import Image

    probe = tmp_path / "probe"
    quiet = ["--no-video", "--no-report", "--quiet", "--set", "observer.y1=3000"]
    assert cli.main(["run", str(PAPER), "--out", str(probe), "--horizon", "0.5",
                     "--no-figures", *quiet]) == 1
    t = np.load(probe / "trajectory.npz")["t"]
    horizon = f"{t[-1] + (t[1] - t[0]):.6g}"           # its last step is the diverging one
    out = tmp_path / "run"
    assert cli.main(["run", str(PAPER), "--out", str(out), "--horizon", horizon, *quiet]) == 1
    assert np.load(out / "trajectory.npz")["t"].size == t.size
    assert json.loads((out / "manifest.json").read_text())["complete"] is False
    note = (f"INCOMPLETE RUN: its data reach t = {t[-1]:.4f} s of its {float(horizon):g} s, "
            "but it is complete: false (metrics.json says why)")
    index = (out / "figures" / "INDEX.md").read_text().splitlines()
    assert index[2] == f"**{note}.**"
    png = out / "figures" / figures.NAMES[8]
    assert Image.open(png).text["Title"].endswith("\n" + note)
    again = tmp_path / "again"
    assert cli.main(["figures", str(out), "--only", "1,8", "--out", str(again)]) == 0
    for n in (1, 8):
        name = figures.NAMES[n]
        assert (again / name).read_bytes() == (out / "figures" / name).read_bytes(), name
    m = json.loads((out / "manifest.json").read_text())
    m["complete"] = "no"
    (out / "manifest.json").write_text(json.dumps(m))
    capsys.readouterr()
    assert cli.main(["figures", str(out), "--only", "1", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err == (f"fptfc-mj: error: {out}/manifest.json: complete: expected true or false, "
                   'got "no"\n'), err


@pytest.mark.parametrize("signame, dropped", [("SIGTERM", False), ("SIGINT", True)])
def test_a_signal_while_drawing_publishes_nothing_and_leaves_no_staging(tmp_path, signame,
                                                                       dropped):
    """A SIGTERM while `figures` draws killed the process and left its staging folder in
    the run folder; a Ctrl-C whose KeyboardInterrupt fell inside a weakref callback (where
    Python drops it) let the figures publish. Both: exit 128 + the signal, one line, no
    figures folder and nothing else left in the run folder."""
    run = tmp_path / "run"
    assert cli.main(["run", str(PAPER), "--out", str(run), "--horizon", "0.05", "--no-video",
                     "--no-figures", "--no-report", "--quiet"]) == 0
    before = sorted(p.name for p in run.iterdir())
    done = signal_inside("fptfc_mj.output.figures.draw_all", signame, dropped,
                         ["figures", run, "--only", "1"], tmp_path)
    signum = 15 if signame == "SIGTERM" else 2
    assert (done.returncode, done.stderr) == (128 + signum,
                                              "fptfc-mj: interrupted; nothing written\n")
    assert sorted(p.name for p in run.iterdir()) == before


def test_a_full_disk_while_drawing_says_the_earlier_figures_are_kept(tmp_path, monkeypatch,
                                                                     capsys):
    """exit 4; the line speaks of figures (it said "a previous run in the folder is kept",
    of a command that never replaces a run)."""
    import errno

    run = tmp_path / "run"
    assert cli.main(["run", str(PAPER), "--out", str(run), "--horizon", "0.05", "--no-video",
                     "--no-figures", "--no-report", "--quiet"]) == 0

    def full(arrays, sc, folder, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(folder / "fig01.png"))

    monkeypatch.setattr(figures, "draw_all", full)
    capsys.readouterr()
    assert cli.main(["figures", str(run), "--only", "1"]) == 4
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.endswith(
        "nothing was published (the figures drawn before, if any, are kept)\n"), err
    assert not (run / "figures").exists()
