"""Headless Chromium: find it, load a page, report console errors and figure display.

No third-party client: Chromium is driven through the Chrome DevTools Protocol
over ``--remote-debugging-pipe`` (file descriptors 3 and 4 of the child,
NUL-separated JSON messages), using only the standard library.

``find_chromium()`` → path or None. ``check_page(html_path)`` → ``PageCheck``
with the console/log errors, uncaught exceptions, every request's URL, and
for every ``<img>`` whether it is loaded and laid out with a non-zero size.
"""

from __future__ import annotations

import json
import os
import select
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

_STDERR = subprocess.DEVNULL
CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome", "headless_shell")


def find_chromium() -> str | None:
    """Path of a Chromium/Chrome executable: ``$CHROMIUM`` if set, else the first on PATH, else None."""
    env = os.environ.get("CHROMIUM")
    if env:
        p = shutil.which(env) or (env if os.access(env, os.X_OK) else None)
        if p:
            return p
    for name in CANDIDATES:
        p = shutil.which(name)
        if p:
            return p
    return None


@dataclass
class PageCheck:
    """What a headless load of a page showed."""

    url: str
    loaded: bool = False
    console_errors: list[str] = field(default_factory=list)
    exceptions: list[str] = field(default_factory=list)
    log_errors: list[str] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)
    images: list[dict] = field(default_factory=list)
    screenshot_png: bytes | None = None

    @property
    def errors(self) -> list[str]:
        return self.console_errors + self.exceptions + self.log_errors


_IMG_JS = """
JSON.stringify(Array.from(document.images).map(function (img) {
  var r = img.getBoundingClientRect();
  var cs = window.getComputedStyle(img);
  return {id: img.id || null, alt: img.alt, complete: img.complete,
          naturalWidth: img.naturalWidth, naturalHeight: img.naturalHeight,
          width: r.width, height: r.height,
          visible: cs.display !== 'none' && cs.visibility !== 'hidden' && parseFloat(cs.opacity) > 0,
          src_scheme: img.src.split(':')[0]};
}))
"""


class _Pipe:
    def __init__(self, proc, wfd, rfd):
        self.proc, self.wfd, self.rfd = proc, wfd, rfd
        self.buf = b""
        self.next_id = 0
        self.events: list[dict] = []

    def send(self, method, params=None, session=None):
        self.next_id += 1
        msg = {"id": self.next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self.wfd, json.dumps(msg).encode() + b"\0")
        return self.next_id

    def _read_one(self, deadline):
        while b"\0" not in self.buf:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError("Chromium did not answer in time")
            r, _, _ = select.select([self.rfd], [], [], left)
            if r:
                chunk = os.read(self.rfd, 1 << 20)
                if not chunk:
                    raise RuntimeError("Chromium closed the DevTools pipe")
                self.buf += chunk
        raw, self.buf = self.buf.split(b"\0", 1)
        return json.loads(raw)

    def call(self, method, params=None, session=None, timeout=30.0):
        i = self.send(method, params, session)
        deadline = time.monotonic() + timeout
        while True:
            m = self._read_one(deadline)
            if m.get("id") == i:
                if "error" in m:
                    raise RuntimeError(f"{method}: {m['error']}")
                return m.get("result", {})
            self.events.append(m)

    def wait_event(self, method, timeout=30.0):
        for k, m in enumerate(self.events):
            if m.get("method") == method:
                return self.events.pop(k)
        deadline = time.monotonic() + timeout
        while True:
            m = self._read_one(deadline)
            if m.get("method") == method:
                return m
            self.events.append(m)

    def drain(self, seconds):
        deadline = time.monotonic() + seconds
        try:
            while True:
                self.events.append(self._read_one(deadline))
        except TimeoutError:
            pass


def _high_fd(fd: int) -> int:
    """Duplicate ``fd`` onto a descriptor ≥ 10 and close the original."""
    import fcntl

    new = fcntl.fcntl(fd, fcntl.F_DUPFD, 10)
    os.close(fd)
    return new


def check_page(
    html_path,
    chromium: str | None = None,
    timeout: float = 60.0,
    screenshot: bool = False,
    width: int = 1280,
    height: int = 900,
) -> PageCheck:
    """Load ``html_path`` in headless Chromium (network-free profile) and report what happened."""
    exe = chromium or find_chromium()
    if exe is None:
        raise FileNotFoundError("no Chromium executable found (install Debian's `chromium` package)")
    url = Path(html_path).resolve().as_uri()
    out = PageCheck(url=url)
    cmd_r, cmd_w = os.pipe()  # we write commands, Chromium reads fd 3
    res_r, res_w = os.pipe()  # Chromium writes fd 4, we read
    cmd_r, res_w = _high_fd(cmd_r), _high_fd(res_w)  # never 3 or 4 themselves
    with tempfile.TemporaryDirectory(prefix="juggle-chromium-") as profile:
        args = [
            exe,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--disable-default-apps",
            "--disable-extensions",
            "--no-first-run",
            "--no-default-browser-check",
            "--mute-audio",
            f"--user-data-dir={profile}",
            f"--window-size={width},{height}",
            "--remote-debugging-pipe",
            "about:blank",
        ]
        # a tiny Python trampoline puts the pipe ends on fds 3 and 4, then execs Chromium
        # (dash cannot redirect descriptors above 9)
        tramp = (
            "import os, sys; r, w = int(sys.argv[1]), int(sys.argv[2]); os.dup2(r, 3); os.dup2(w, 4); "
            "os.close(r); os.close(w); os.execv(sys.argv[3], sys.argv[3:])"
        )
        proc = subprocess.Popen(
            [sys.executable, "-c", tramp, str(cmd_r), str(res_w), *args],
            pass_fds=(cmd_r, res_w),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=_STDERR,
        )
        os.close(cmd_r)
        os.close(res_w)
        pipe = _Pipe(proc, cmd_w, res_r)
        try:
            targets = pipe.call("Target.getTargets", timeout=timeout)["targetInfos"]
            page = next((t for t in targets if t["type"] == "page"), None)
            if page is None:
                tid = pipe.call("Target.createTarget", {"url": "about:blank"})["targetId"]
            else:
                tid = page["targetId"]
            sid = pipe.call("Target.attachToTarget", {"targetId": tid, "flatten": True})["sessionId"]
            for dom in ("Page", "Runtime", "Log", "Network"):
                pipe.call(f"{dom}.enable", session=sid)
            pipe.call("Page.navigate", {"url": url}, session=sid)
            pipe.wait_event("Page.loadEventFired", timeout=timeout)
            out.loaded = True
            pipe.drain(0.3)
            r = pipe.call("Runtime.evaluate", {"expression": _IMG_JS, "returnByValue": True}, session=sid)
            out.images = json.loads(r["result"]["value"])
            if screenshot:
                import base64

                m = pipe.call("Page.getLayoutMetrics", session=sid)
                h = int(min(m["cssContentSize"]["height"], 16000))
                shot = pipe.call(
                    "Page.captureScreenshot",
                    {
                        "format": "png",
                        "captureBeyondViewport": True,
                        "clip": {"x": 0, "y": 0, "width": width, "height": h, "scale": 1},
                    },
                    session=sid,
                )
                out.screenshot_png = base64.b64decode(shot["data"])
            pipe.drain(0.1)
            for ev in pipe.events:
                meth, p = ev.get("method"), ev.get("params", {})
                if meth == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                    out.console_errors.append(
                        " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", []))
                    )
                elif meth == "Runtime.exceptionThrown":
                    d = p.get("exceptionDetails", {})
                    out.exceptions.append(d.get("exception", {}).get("description") or d.get("text", "exception"))
                elif meth == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
                    e = p["entry"]
                    out.log_errors.append(f"{e.get('source')}: {e.get('text')} {e.get('url', '')}".strip())
                elif meth == "Network.requestWillBeSent":
                    out.requests.append(p.get("request", {}).get("url", ""))
                elif meth == "Network.loadingFailed":
                    out.log_errors.append(f"network: {p.get('errorText')} ({p.get('requestId')})")
            try:
                pipe.send("Browser.close")
            except OSError:
                pass
        finally:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            os.close(cmd_w)
            os.close(res_r)
    return out
