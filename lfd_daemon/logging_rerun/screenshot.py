"""Screenshots of a run file in Rerun's own web viewer, for the README and the browser test.

`rerun --serve-web` serves the file on loopback; headless Chromium (software WebGL through
SwiftShader) opens the viewer and is driven over the DevTools protocol: the viewer compiles
its WebAssembly in real time, which `--screenshot --virtual-time-budget` does not wait for, so
this polls screenshots until the loading screen has been gone for a few polls.

    python -m lfd_daemon.logging_rerun.screenshot RUN.rrd OUT.png [--size WxH] [--width W]
        [--wait S]
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import contextlib
import http.server
import json
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")
LOADING_MAX_S = 180.0  # software rendering on 2 shared cores is slow to start
ATTEMPTS = 2  # a viewer still on its loading screen then is started afresh
SETTLE_S = 3.0  # between polled screenshots
READY_SHOTS = 3  # past the loading screen this many polls in a row: the file is in and the
# viewer is playing it from the start (0.23.1's blueprint cannot pause it)


def find_chromium() -> str | None:
    return next((p for n in CHROMIUM_NAMES if (p := shutil.which(n))), None)


def rerun_binary() -> str:
    """The viewer binary itself: the `rerun` console script is a Python wrapper that starts
    it as a child, and terminating the wrapper would leave the server running."""
    import rerun_cli

    return str(Path(rerun_cli.__file__).with_name("rerun"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _FileHandler(http.server.BaseHTTPRequestHandler):
    """Serves the one run file, with the CORS header the viewer's page (another port) needs."""

    rrd: Path

    def do_GET(self) -> None:  # noqa: N802 (the base class's name)
        data = self.rrd.read_bytes()
        self.send_response(200)
        self.send_header("Access-Control-Allow-Origin", "*")
        self.send_header("Content-Type", "application/octet-stream")
        self.send_header("Content-Length", str(len(data)))
        self.end_headers()
        self.wfile.write(data)

    def log_message(self, *_args: object) -> None:
        pass


@contextlib.contextmanager
def _serve(rrd: Path) -> Iterator[str]:
    """The viewer from `rerun --serve-web` on loopback, opening `rrd` fetched whole over HTTP
    (through the gRPC proxy it would stream in at the viewer's frame rate, minutes in
    software); yields the viewer's URL."""
    grpc, web = _free_port(), _free_port()
    handler = type("Handler", (_FileHandler,), {"rrd": rrd})
    files = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=files.serve_forever, daemon=True).start()
    with subprocess.Popen([rerun_binary(), "--serve-web", "--bind", "127.0.0.1",
                           "--port", str(grpc), "--web-viewer-port", str(web)],
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) as p:
        try:
            _wait_http(f"http://127.0.0.1:{web}/", p)
            src = urllib.parse.quote(f"http://127.0.0.1:{files.server_port}/{rrd.name}", safe="")
            yield f"http://127.0.0.1:{web}/?url={src}"
        finally:
            p.terminate()
            p.wait(10)
            files.shutdown()


def _wait_http(url: str, proc: subprocess.Popen, timeout_s: float = 30.0) -> bytes:
    t_end = time.monotonic() + timeout_s
    while True:
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                return r.read()
        except OSError:
            if proc.poll() is not None or time.monotonic() > t_end:
                raise RuntimeError(f"{url} did not come up") from None
            time.sleep(0.3)


def _loading(img: np.ndarray) -> bool:
    """The viewer's loading screen (or a page not drawn yet): almost one flat colour."""
    small = cv2.resize(img, (160, 90), interpolation=cv2.INTER_AREA).astype(np.int16)
    flat = np.abs(small - np.median(small.reshape(-1, 3), axis=0)).max(axis=2) > 12
    return flat.mean() < 0.02


async def _capture(ws_url: str, url: str, out: Path, size: tuple[int, int],
                   wait_s: float) -> None:
    import websockets

    async with websockets.connect(ws_url, max_size=64 * 2**20) as ws:
        n = 0

        async def call(method: str, **params: object) -> dict:
            nonlocal n
            n += 1
            await ws.send(json.dumps({"id": n, "method": method, "params": params}))
            while True:
                msg = json.loads(await ws.recv())
                if msg.get("id") == n:
                    if "error" in msg:
                        raise RuntimeError(f"{method}: {msg['error']}")
                    return msg.get("result", {})

        await call("Emulation.setDeviceMetricsOverride", width=size[0], height=size[1],
                   deviceScaleFactor=1, mobile=False)
        await call("Page.navigate", url=url)
        t_end = time.monotonic() + LOADING_MAX_S
        ready = 0
        while True:
            await asyncio.sleep(SETTLE_S)
            png = base64.b64decode((await call("Page.captureScreenshot", format="png"))["data"])
            ready = ready + 1 if not _loading(cv2.imdecode(np.frombuffer(png, np.uint8),
                                                           cv2.IMREAD_COLOR)) else 0
            if ready >= READY_SHOTS:
                if wait_s > 0:  # let the playback run on
                    await asyncio.sleep(wait_s)
                    png = base64.b64decode(
                        (await call("Page.captureScreenshot", format="png"))["data"])
                out.write_bytes(png)
                return
            if time.monotonic() > t_end:
                out.write_bytes(png)
                raise TimeoutError(f"the viewer did not come up in {LOADING_MAX_S:.0f} s "
                                   f"(last screenshot: {out})")


def screenshot(rrd: Path, out: Path, size: tuple[int, int] = (1600, 900),
               wait_s: float = 0.0) -> Path:
    """A PNG of `rrd` opened in Rerun's web viewer with the file's own blueprint, `wait_s`
    into its playback after the viewer is up."""
    chromium = find_chromium()
    if chromium is None:
        raise FileNotFoundError("no Chromium found (scripts/setup.sh installs it)")
    for _ in range(ATTEMPTS - 1):
        with contextlib.suppress(TimeoutError):
            _shoot(chromium, rrd, out, size, wait_s)
            return out
    _shoot(chromium, rrd, out, size, wait_s)
    return out


def _shoot(chromium: str, rrd: Path, out: Path, size: tuple[int, int], wait_s: float) -> None:
    port = _free_port()
    with _serve(rrd) as url, tempfile.TemporaryDirectory() as profile, subprocess.Popen(
            [chromium, "--headless=new", "--no-sandbox", "--use-angle=swiftshader",
             "--enable-unsafe-swiftshader", "--disable-gpu-sandbox", "--no-first-run",
             f"--user-data-dir={profile}", f"--remote-debugging-port={port}",
             "--remote-debugging-address=127.0.0.1", f"--window-size={size[0]},{size[1]}",
             "about:blank"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) as browser:
        try:
            targets = json.loads(_wait_http(f"http://127.0.0.1:{port}/json/list", browser))
            page = next(t for t in targets if t.get("type") == "page")
            asyncio.run(_capture(page["webSocketDebuggerUrl"], url, out, size, wait_s))
        finally:
            browser.terminate()
            browser.wait(10)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("rrd", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--size", default="1600x900", help="viewport WIDTHxHEIGHT (px)")
    p.add_argument("--width", type=int, help="scale the PNG down to this width (px)")
    p.add_argument("--wait", type=float, default=0.0, metavar="S",
                   help="seconds of playback before the shot")
    a = p.parse_args(argv)
    w, h = (int(v) for v in a.size.split("x"))
    out = screenshot(a.rrd, a.out, (w, h), a.wait)
    if a.width:
        img = cv2.imread(str(out))
        small = cv2.resize(img, (a.width, round(img.shape[0] * a.width / img.shape[1])),
                           interpolation=cv2.INTER_AREA)
        cv2.imwrite(str(out), small, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
