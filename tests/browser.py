"""Headless Chromium (Debian's ``chromium``) driven over the DevTools protocol: load a page,
let it run for real seconds (its WebSockets and WebAssembly need wall time, which
``--screenshot`` with a virtual-time budget does not give), and take screenshots."""

from __future__ import annotations

import asyncio
import base64
import json
import shutil
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync")
"""Chromium's flags for a test: no GPU (WebGL on its software renderer), no network of its
own, a new empty profile."""


def chromium() -> str | None:
    """The Chromium executable, or None."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


class Browser:
    """One headless Chromium with an empty profile, one page.

    Args:
        size: window width and height, px.
    """

    def __init__(self, size: tuple[int, int] = (1200, 800)):
        self.profile = Path(tempfile.mkdtemp(prefix="fptfc-chromium-"))
        self.proc = subprocess.Popen(
            [chromium(), *FLAGS, f"--user-data-dir={self.profile}",
             f"--window-size={size[0]},{size[1]}", "--remote-debugging-port=0",
             "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.console: list[str] = []
        port_file = self.profile / "DevToolsActivePort"
        for _ in range(300):
            if port_file.exists() and port_file.read_text().count("\n") >= 1:
                break
            time.sleep(0.1)
        port = port_file.read_text().split()[0]
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=10) as r:
            tabs = json.load(r)
        self.ws = next(t for t in tabs if t["type"] == "page")["webSocketDebuggerUrl"]

    def shots(self, url: str, *, until, timeout: float = 90.0, every: float = 2.0) -> bytes:
        """Load ``url``, then screenshot every ``every`` s until ``until(png bytes)`` is
        true or ``timeout`` s passed; the last PNG."""
        return asyncio.run(self._shots(url, until, timeout, every))

    async def _shots(self, url, until, timeout, every) -> bytes:
        import websockets

        async with websockets.connect(self.ws, max_size=2**28) as c:
            n = 0

            async def call(method: str, **params):
                nonlocal n
                n += 1
                me = n
                await c.send(json.dumps({"id": me, "method": method, "params": params}))
                while True:
                    m = json.loads(await c.recv())
                    if m.get("method") == "Runtime.consoleAPICalled":
                        self.console.append(" ".join(str(a.get("value"))
                                                     for a in m["params"]["args"]))
                    if m.get("id") == me:
                        return m.get("result")

            await call("Runtime.enable")
            await call("Page.enable")
            await call("Page.navigate", url=url)
            start = time.monotonic()
            while True:
                await asyncio.sleep(every)
                png = base64.b64decode((await call("Page.captureScreenshot",
                                                   format="png"))["data"])
                if until(png) or time.monotonic() - start > timeout:
                    return png

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10)
        shutil.rmtree(self.profile, ignore_errors=True)
