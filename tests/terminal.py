"""The CLI on a pseudo-terminal: what a user sees (status lines, bars) and when."""

from __future__ import annotations

import os
import subprocess
import sys
import time

from fptfc_mj.paths import ROOT


class Tty:
    """The CLI with its stderr on a pseudo-terminal, so that it shows its status lines and
    bars; :meth:`wait_for` waits until some text has been printed there."""

    def __init__(self, *args, cwd):
        import fcntl
        import pty
        import struct
        import termios
        import threading

        master, slave = pty.openpty()       # a terminal of 40 x 120 (bars need a width)
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        self.p = subprocess.Popen([sys.executable, "-m", "fptfc_mj.cli", *args], cwd=cwd,
                                  env=env, stdout=subprocess.DEVNULL, stderr=slave)
        os.close(slave)
        self._chunks: list[bytes] = []
        self._pump = threading.Thread(target=self._read, args=(master,), daemon=True)
        self._pump.start()

    def _read(self, fd: int) -> None:
        while True:
            try:
                data = os.read(fd, 4096)
            except OSError:     # EIO once the child has closed the terminal
                break
            if not data:
                break
            self._chunks.append(data)
        os.close(fd)

    @property
    def err(self) -> str:
        return b"".join(self._chunks).decode("utf-8", "replace")

    def wait_for(self, text: str, timeout: float = 300.0) -> None:
        end = time.monotonic() + timeout
        while text not in self.err:
            assert self.p.poll() is None, f"ended before printing {text!r}: {self.err}"
            assert time.monotonic() < end, f"no {text!r} within {timeout} s: {self.err}"
            time.sleep(0.05)

    def wait_for_steps(self, bar: str = "simulate", timeout: float = 300.0) -> None:
        """Wait until the bar ``bar`` shows a count above zero: the loop has stepped (under
        load the bar can stand at 0 for seconds while the kernels load)."""
        import re

        pattern = re.compile(rf"{re.escape(bar)}:[^\r\n]*\| *[1-9][0-9]*/[0-9]+")
        end = time.monotonic() + timeout
        while not pattern.search(self.err):
            assert self.p.poll() is None, f"ended before {bar} stepped: {self.err}"
            assert time.monotonic() < end, f"{bar} did not step within {timeout} s: {self.err}"
            time.sleep(0.05)

    def finish(self, timeout: float = 300.0) -> tuple[int, str]:
        rc = self.p.wait(timeout)
        self._pump.join(10)
        return rc, self.err
