"""A small Chrome DevTools Protocol client over headless Chromium, for the browser tests.

It opens a page, waits until a script expression holds, gathers the page's script errors
(uncaught exceptions, console.error, JavaScript log entries) and takes screenshots. Only
the standard library and ``websockets`` (a dependency of viser) are needed.

``python tests/cdp.py URL OUT.png [WIDTH HEIGHT [WAIT_EXPRESSION [SCRIPT]]]`` saves one screenshot
(after SCRIPT, when given, has run in the page).
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request

from websockets.sync.client import connect

BINARIES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def free_port() -> int:
    """A TCP port nothing listens on now (for a view server under test)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def find_chromium() -> str | None:
    for name in BINARIES:
        path = shutil.which(name)
        if path:
            return path
    return None


class Page:
    """One tab: ``call`` a method, ``evaluate`` an expression, ``wait_for`` one to hold, collect ``errors``."""

    def __init__(self, ws):
        self.ws = ws
        self.next_id = 0
        self.errors: list[str] = []
        self.events: list[dict] = []

    def call(self, method: str, timeout: float = 30.0, **params) -> dict:
        self.next_id += 1
        ident = self.next_id
        self.ws.send(json.dumps({"id": ident, "method": method, "params": params}))
        deadline = time.monotonic() + timeout
        while True:
            message = json.loads(self.ws.recv(timeout=max(0.1, deadline - time.monotonic())))
            if message.get("id") == ident:
                if "error" in message:
                    raise RuntimeError(f"{method}: {message['error']}")
                return message.get("result", {})
            self._event(message)

    def _event(self, message: dict) -> None:
        method, params = message.get("method"), message.get("params", {})
        self.events.append(message)
        if method == "Runtime.exceptionThrown":
            details = params.get("exceptionDetails", {})
            self.errors.append(details.get("exception", {}).get("description") or details.get("text", "exception"))
        elif method == "Runtime.consoleAPICalled" and params.get("type") == "error":
            self.errors.append(" ".join(str(a.get("value", a.get("description", ""))) for a in params.get("args", [])))
        elif (
            method == "Log.entryAdded"
            and params.get("entry", {}).get("level") == "error"
            and params["entry"].get("source") == "javascript"
        ):
            self.errors.append(params["entry"].get("text", ""))

    def evaluate(self, expression: str):
        result = self.call("Runtime.evaluate", expression=expression, returnByValue=True)
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression}: {result['exceptionDetails'].get('text')}")
        return result.get("result", {}).get("value")

    def wait_for(self, expression: str, timeout: float = 30.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.evaluate(expression):
                return True
            time.sleep(0.25)
        return False

    def screenshot(self, path: str, timeout: float = 120.0) -> None:
        """A PNG of the viewport (software WebGL on a busy machine can take a while to paint it)."""
        data = self.call("Page.captureScreenshot", timeout=timeout, format="png")["data"]
        with open(path, "wb") as fh:
            fh.write(base64.b64decode(data))


class Chromium:
    """Headless Chromium with a DevTools port; ``open(url)`` gives a :class:`Page`."""

    def __init__(self, width: int = 1280, height: int = 800, binary: str | None = None):
        self.binary = binary or find_chromium()
        if self.binary is None:
            raise FileNotFoundError("no chromium binary on PATH")
        self.width, self.height = width, height
        self.profile = tempfile.mkdtemp(prefix="chembt-chromium-")
        self.process = None
        self.port = None
        self._sockets = []

    def __enter__(self) -> Chromium:
        args = [
            self.binary,
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--no-first-run",
            "--no-default-browser-check",
            "--disable-extensions",
            f"--user-data-dir={self.profile}",
            "--remote-debugging-port=0",
            f"--window-size={self.width},{self.height}",
            "about:blank",
        ]
        self.process = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 30.0
        while self.port is None:
            line = self.process.stderr.readline()
            if not line and (self.process.poll() is not None or time.monotonic() > deadline):
                raise RuntimeError(f"chromium did not start (exit {self.process.poll()})")
            match = re.search(r"DevTools listening on ws://[^:]+:(\d+)/", line)
            if match:
                self.port = int(match.group(1))
        return self

    def open(self, url: str) -> Page:
        targets = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{self.port}/json/list", timeout=10).read())
        target = next(t for t in targets if t.get("type") == "page")
        ws = connect(target["webSocketDebuggerUrl"], max_size=None, open_timeout=10)
        self._sockets.append(ws)
        page = Page(ws)
        for domain in ("Page", "Runtime", "Log"):
            page.call(f"{domain}.enable")
        page.call(
            "Emulation.setDeviceMetricsOverride",
            width=self.width,
            height=self.height,
            deviceScaleFactor=1,
            mobile=False,
        )
        page.call("Page.navigate", url=url)
        return page

    def __exit__(self, *exc) -> None:
        for ws in self._sockets:
            ws.close()
        if self.process is not None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
        shutil.rmtree(self.profile, ignore_errors=True)


def main(argv: list[str]) -> int:
    url, out = argv[0], argv[1]
    width, height = (int(argv[2]), int(argv[3])) if len(argv) >= 4 else (1280, 800)
    wait = argv[4] if len(argv) >= 5 else "document.readyState === 'complete'"
    with Chromium(width, height) as browser:
        page = browser.open(url)
        if not page.wait_for(wait, timeout=60):
            print(f"timed out waiting for {wait}", file=sys.stderr)
        time.sleep(float(os.environ.get("CDP_SETTLE_S", "2")))
        if len(argv) >= 6:  # a script to run first (close a notification, open a branch)
            page.evaluate(argv[5])
            time.sleep(1.0)
        page.screenshot(out)
        for error in page.errors:
            print(f"script error: {error}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
