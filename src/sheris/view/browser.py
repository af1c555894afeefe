"""A screenshot of the live view in headless Chromium (software WebGL: SwiftShader), for the
tests and the docs' figure.

Chromium runs with its DevTools protocol on a loopback port; the page is loaded, left to draw
in real time until the view has sent a frame to it (``ready()``) and ``settle`` s more, then
captured. (``--screenshot`` with a virtual-time budget renders every animation frame in
software before it, which takes minutes on a loaded machine.)
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
import tempfile
import threading
import time
import urllib.request
from pathlib import Path


def find_chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser")


def screenshot(url: str, path, *, size=(800, 600), settle: float = 2.0, ready=None,
               timeout: float = 60.0) -> Path:
    """Load ``url`` in headless Chromium, wait for ``ready()`` (if given) and ``settle`` s,
    write the PNG to ``path``. ``RuntimeError`` if Chromium is missing or does not answer
    within ``timeout`` s."""
    from websockets.sync.client import connect

    chromium = find_chromium()
    if chromium is None:
        raise RuntimeError("chromium: not installed (Debian: apt-get install chromium)")
    profile = tempfile.mkdtemp(prefix="sheris-chromium-")
    cmd = [chromium, "--headless=new", "--no-sandbox", "--use-gl=angle",
           "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--hide-scrollbars",
           "--no-first-run", "--disable-extensions", "--remote-debugging-address=127.0.0.1",
           "--remote-debugging-port=0", f"--user-data-dir={profile}",
           f"--window-size={size[0]},{size[1]}", "about:blank"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    t_end = time.monotonic() + timeout
    try:
        port = _devtools_port(proc, t_end)
        # keep reading its log so that Chromium never blocks on a full pipe
        threading.Thread(target=proc.stderr.read, daemon=True).start()
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as r:
            pages = [p for p in json.load(r) if p.get("type") == "page"]
        with connect(pages[0]["webSocketDebuggerUrl"], max_size=None, open_timeout=10) as ws:
            call = _caller(ws, t_end)
            call("Emulation.setDeviceMetricsOverride", width=size[0], height=size[1],
                 deviceScaleFactor=1, mobile=False)
            call("Page.navigate", url=url)
            while ready is not None and not ready():
                if time.monotonic() > t_end:
                    raise RuntimeError(f"chromium: the page did not connect within {timeout} s")
                time.sleep(0.05)
            time.sleep(settle)
            data = call("Page.captureScreenshot", format="png")["data"]
        path = Path(path)
        path.write_bytes(base64.b64decode(data))
        return path
    finally:
        proc.kill()
        proc.wait(timeout=10)
        shutil.rmtree(profile, ignore_errors=True)


def _devtools_port(proc, t_end: float) -> int:
    """The port Chromium prints as "DevTools listening on ws://127.0.0.1:PORT/..."."""
    while time.monotonic() < t_end:
        line = proc.stderr.readline()
        if not line and proc.poll() is not None:
            break
        m = re.search(r"DevTools listening on ws://[^:]+:(\d+)/", line)
        if m:
            return int(m.group(1))
    raise RuntimeError("chromium: no DevTools port (it exited or did not start)")


def _caller(ws, t_end: float):
    ids = iter(range(1, 1_000_000))

    def call(method: str, **params):
        i = next(ids)
        ws.send(json.dumps({"id": i, "method": method, "params": params}))
        while True:
            reply = json.loads(ws.recv(timeout=max(1.0, t_end - time.monotonic())))
            if reply.get("id") == i:
                if "error" in reply:
                    raise RuntimeError(f"chromium: {method}: {reply['error']}")
                return reply.get("result", {})
    return call
