"""What a run shows on the terminal while it works: one status line as each phase starts
and a bar for the phases that count (steps simulated, frames rendered).

Only on a terminal (stderr a TTY) and only when asked (``progress``): off a terminal (a
pipe, a CI log, a file) nothing is printed, so logs hold the command's own lines alone.
"""

from __future__ import annotations

import sys
import time


class Feedback:
    """Status lines and bars on stderr, when ``enabled`` and stderr is a terminal.

    Args:
        enabled: the caller's wish (``progress``; False for ``--quiet``).
        stream: where to write (default ``sys.stderr``); None: nothing is shown.
    """

    def __init__(self, enabled: bool, stream=None):
        self.stream = sys.stderr if stream is None else stream
        self.on = bool(enabled) and _is_terminal(self.stream)
        self._since = time.perf_counter()

    def status(self, text: str) -> None:
        """One line saying what starts now, with the seconds since the previous one."""
        if not self.on:
            return
        now = time.perf_counter()
        print(f"fptfc-mj: {text} (+{now - self._since:.1f} s)", file=self.stream, flush=True)
        self._since = now

    def bar(self, total: int, desc: str, unit: str):
        """A progress bar (tqdm) of ``total`` ``unit``s, or None off a terminal."""
        if not self.on:
            return None
        from tqdm import tqdm

        return tqdm(total=total, desc=desc, unit=unit, file=self.stream, dynamic_ncols=True,
                    leave=False)


def _is_terminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False
