"""The ``fptfc-mj`` command line. Thin: sub-command discovery, exit codes, one-line errors.

Each sub-command is a module of :mod:`fptfc_mj.commands`.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import pkgutil
import signal
import sys

import fptfc_mj  # noqa: F401  (MUJOCO_GL before anything imports mujoco)
from fptfc_mj import commands
from fptfc_mj.commands.common import EXIT_CLUSTER, EXIT_INSTALL, EXIT_OUTPUT, EXIT_USAGE
from fptfc_mj.errors import ClusterError, InstallationError, OutputError, ScenarioError

DISK_FULL = (errno.ENOSPC, errno.EDQUOT)


def _commands() -> dict:
    found = {}
    for info in pkgutil.iter_modules(commands.__path__):
        module = importlib.import_module(f"fptfc_mj.commands.{info.name}")
        if hasattr(module, "main") and hasattr(module, "add_arguments"):
            found[info.name.replace("_", "-")] = module
    return dict(sorted(found.items()))


class _Parser(argparse.ArgumentParser):
    """Command-line errors as one line, like every other bad input (exit 2); the usage is
    one ``--help`` away."""

    def error(self, message: str):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _parser(found: dict) -> argparse.ArgumentParser:
    p = _Parser(prog="fptfc-mj", description="MuJoCo testbed for finite-time "
                                "prescribed-performance formation control under FDI attacks")
    p.add_argument("--version", action=_Version, nargs=0,
                   help="show the program's version number and exit")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module in found.items():
        module.add_arguments(sub.add_parser(name, help=module.HELP, description=module.HELP))
    return p


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("fptfc-mj")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


class _Version(argparse.Action):
    """``--version``: the installed version, looked up only when asked (importlib.metadata
    and the look-up are ~45 ms of every command's start-up otherwise)."""

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"fptfc-mj {_version()}")
        parser.exit()


def _gl_problem() -> str | None:
    """Why MuJoCo would refuse ``MUJOCO_GL`` at import (its own check, as one line), or
    None."""
    from fptfc_mj.studies.render import GL_VALUES  # imports no mujoco

    value = os.environ.get("MUJOCO_GL", "")
    if sys.platform != "linux" or value.lower().strip() in GL_VALUES:
        return None
    return (f"MUJOCO_GL: {value[:40]!r} is not a rendering backend MuJoCo knows (egl, "
            "osmesa, glfw, glx, or disable); unset it to render with EGL")


def _cwd_problem() -> str | None:
    """Why the working folder cannot be used (removed while the shell stood in it: relative
    paths, and libraries that ask for it at import, fail as an output that "could not be
    written"), or None."""
    try:
        os.getcwd()
    except OSError as exc:
        return (f"the working folder: {exc.strerror} (removed?); run the command from an "
                "existing folder")
    return None


def _reader_gone(exc: OSError) -> bool:
    """Whether ``exc`` is standard output's reader closing the pipe (``| head``): a broken
    pipe that names no file (the command's files are named; ffmpeg's pipe is the
    encoder's own error)."""
    return isinstance(exc, BrokenPipeError) and exc.filename is None


def _quiet_after_pipe() -> int:
    """A command whose reader went away ends quietly, with 128 + SIGPIPE, as a shell
    reports a program SIGPIPE ended: what it wrote to files is there. Standard output goes
    to /dev/null, so that the interpreter's last flush does not fail again ("Exception
    ignored", exit 120)."""
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, sys.stdout.fileno())
    os.close(null)
    return 128 + signal.SIGPIPE


STDOUT = "standard output"
"""The ``filename`` a failure to write standard output carries (:class:`_Stdout`)."""


class _Stdout:
    """Standard output while a command runs: a failure to write it names it (its
    ``filename``), so that its one line says where, not that a run folder was not
    published (a run's folder is published before its summary line is printed). A reader
    gone (a broken pipe) is left unnamed: :func:`_reader_gone`. A character its encoding
    lacks (PYTHONIOENCODING=ascii, a latin-1 terminal, a Windows code page) is written as
    its ``\\u`` escape, as Python writes standard error, not a UnicodeEncodeError."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text):
        try:
            try:
                return self._stream.write(text)
            except UnicodeEncodeError:     # raised before anything is written
                encoding = getattr(self._stream, "encoding", None) or "ascii"
                return self._stream.write(
                    text.encode(encoding, "backslashreplace").decode(encoding))
        except OSError as exc:
            _name(exc)
            raise

    def flush(self):
        try:
            return self._stream.flush()
        except OSError as exc:
            _name(exc)
            raise

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _name(exc: OSError) -> None:
    if not isinstance(exc, BrokenPipeError) and exc.filename is None:
        exc.filename = STDOUT


def _closed_stdout_to_null() -> None:
    """Standard output closed before the start (``>&-``): what is printed is discarded, as
    into /dev/null (the final flush of a stream that did not exist was a traceback), and
    descriptor 1 is taken by /dev/null, not by the first file the command opens."""
    if sys.stdout is not None:
        return
    try:
        os.fstat(1)
    except OSError:
        null = os.open(os.devnull, os.O_WRONLY)
        if null != 1:
            os.dup2(null, 1)
            os.close(null)
    sys.stdout = open(1, "w", closefd=False)


def main(argv: list[str] | None = None) -> int:
    try:
        return _main(argv)
    except KeyboardInterrupt as exc:       # from the first moments on, imports included
        return _interrupted(exc)
    except ImportError as exc:
        # Ctrl-C while an extension initialises: pybind11 raises "initialization failed"
        # from the KeyboardInterrupt
        cause = _interrupt_behind(exc)
        if cause is None:
            raise
        return _interrupted(cause)


def _interrupt_behind(exc: BaseException) -> KeyboardInterrupt | None:
    """The KeyboardInterrupt ``exc`` was raised from or during, if any."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def _interrupted(exc: KeyboardInterrupt) -> int:
    print("fptfc-mj: interrupted; nothing written", file=sys.stderr)
    return 128 + getattr(exc, "signum", signal.SIGINT)   # SIGTERM in a build: 143


def _main(argv: list[str] | None) -> int:
    _closed_stdout_to_null()
    found = _commands()
    try:
        args = _parser(found).parse_args(argv)
    except BrokenPipeError as exc:      # --help, --version: printing is all they do
        if not _reader_gone(exc):
            raise
        return _quiet_after_pipe()
    # the environment is input too: checked before mujoco, or anything that reads it, loads
    problem = _gl_problem() or _cwd_problem()
    if problem is not None:
        print(f"fptfc-mj: error: {problem}", file=sys.stderr)
        return EXIT_USAGE
    stdout = sys.stdout
    sys.stdout = _Stdout(stdout)
    try:
        code = found[args.command].main(args)
        sys.stdout.flush()      # a failure to print is this command's, not the exit's
        return code
    except (ScenarioError, OutputError) as exc:
        print(f"fptfc-mj: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except ClusterError as exc:
        print(f"fptfc-mj: error: {exc}", file=sys.stderr)
        return EXIT_CLUSTER
    except InstallationError as exc:
        print(f"fptfc-mj: error: {exc}", file=sys.stderr)
        return EXIT_INSTALL
    except OSError as exc:
        if _reader_gone(exc):
            return _quiet_after_pipe()
        if exc.filename == STDOUT:     # what the command wrote to files is as it left it
            print(f"fptfc-mj: error: {STDOUT} could not be written: {exc.strerror or exc}",
                  file=sys.stderr)
            return EXIT_OUTPUT
        where = f" writing {exc.filename}" if getattr(exc, "filename", None) else ""
        what = "the disk is full" if exc.errno in DISK_FULL else "an output could not be written"
        kept = getattr(found[args.command], "KEPT_ON_OUTPUT_ERROR",
                       "nothing was published (a previous run in the folder is kept)")
        print(f"fptfc-mj: error: {what}{where}: {exc.strerror or exc}; {kept}",
              file=sys.stderr)
        return EXIT_OUTPUT
    finally:
        if isinstance(sys.stdout, _Stdout):
            sys.stdout = stdout


if __name__ == "__main__":
    sys.exit(main())
