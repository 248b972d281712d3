"""Fuzzed queries on the daemon's queryable (`<prefix>/skills/*`), over Zenoh from another
process while `lfd-daemon run` tracks a live-paced image sequence: the daemon lives on and
keeps processing frames, every query reaches it, every rejection (a payload, parameters or an
attachment: a skills query is a bare key) is answered with an error and counted in health."""

from __future__ import annotations

import json
import signal
import threading
import time

import cv2
import numpy as np
import pytest
import zenoh

from lfd_daemon.config import load_config
from lfd_daemon.robot.process import free_tcp_endpoint
from lfd_daemon.transport.keys import Keys
from lfd_daemon.transport.link import wait_alive
from lfd_daemon.transport.session import open_session, session_config

from .daemon_run import Daemon, write_config

IN_FLIGHT = 64
CHUNK = "abcdefghijklmnopqrstuvwxyz0123456789_-.~+!"  # no / * $ ? # in a key chunk
PARAM = "abcxyz019=;_-."


def _frames(root, seconds: float, fps: float = 30.0) -> None:
    """`images:` folder of one hand-less 320×240 frame, linked `seconds × fps` times."""
    (root / "rgb").mkdir(parents=True)
    first = root / "rgb" / "000000.png"
    cv2.imwrite(str(first), np.full((240, 320, 3), 90, np.uint8))
    for i in range(1, int(seconds * fps)):
        (root / "rgb" / f"{i:06d}.png").symlink_to(first)


def _word(rng: np.random.Generator, n: int) -> str:
    return "".join(rng.choice(list(CHUNK), n))


def _query(rng: np.random.Generator, i: int, prefix: str) -> tuple[str, dict, bool]:
    """(selector, get() keywords, whether the daemon must reject it); kinds take turns."""
    nums = [1e308, float("nan"), 0.0, -1, 2**63]
    key = (lambda: "move", lambda: "*", lambda: "**", lambda: _word(rng, int(rng.integers(1, 8))),
           lambda: _word(rng, 200), lambda: _word(rng, 3) + "$*",
           lambda: "reach")[i % 7]()
    payloads = (
        lambda: None,
        lambda: b"",
        lambda: rng.bytes(int(rng.integers(1, 300))),
        lambda: json.dumps({"skill": "move", "n": float(rng.choice(nums))}).encode(),
        lambda: b'{"skill": ' + rng.bytes(int(rng.integers(1, 40))),
        lambda: b"\x00" * int(rng.integers(1, 2000)),
    )
    payload = payloads[(i // 7) % len(payloads)]()
    params = "" if i % 3 else "".join(rng.choice(list(PARAM), int(rng.integers(1, 30))))
    attachment = rng.bytes(int(rng.integers(1, 64))) if i % 11 == 5 else None
    kw = {"payload": payload, "attachment": attachment}
    selector = f"{prefix}/skills/{key}" + (f"?{params}" if params else "")
    params_sent = str(zenoh.Selector(selector).parameters)  # "=" alone is no parameter
    return selector, kw, bool(payload) or bool(params_sent) or attachment is not None


def _fuzz(tmp_path, n: int, figures) -> None:
    rng = np.random.default_rng(31)
    _frames(tmp_path / "frames", seconds=30 + n / 250)
    ep = free_tcp_endpoint()
    cfg = write_config(tmp_path, ep)
    keys = Keys()
    with open_session(session_config(load_config(cfg).zenoh, "sim", listen=[ep])) as z:
        health: list[dict] = []
        z.declare_subscriber(keys.health("daemon"),
                             lambda s: health.append(json.loads(s.payload.to_bytes())))
        daemon = Daemon(tmp_path, cfg, "--source", f"images:{tmp_path / 'frames'}",
                        "--mode", "learn", "--voice", "none")
        try:
            daemon.session()
            assert wait_alive(z, keys, "daemon", timeout_s=10.0)
            window = threading.Semaphore(IN_FLIGHT)
            lock = threading.Lock()
            got = {"ok": 0, "err": 0}
            bad_replies: list[str] = []

            def on_reply(reply: zenoh.Reply) -> None:
                with lock:
                    if reply.ok is not None:
                        got["ok"] += 1
                        return
                    got["err"] += 1
                    err = json.loads(reply.err.payload.to_bytes())
                    if not err.get("error", "").startswith("a skills query takes no "):
                        bad_replies.append(str(err))

            want_rejected = 0
            frames0 = health[-1]["frames"] if health else 0
            t0 = time.monotonic()
            for i in range(n):
                selector, kw, reject = _query(rng, i, keys.prefix)
                want_rejected += reject
                window.acquire()
                z.get(selector, zenoh.handlers.Callback(on_reply, window.release), timeout=10.0,
                      **kw)
            for _ in range(IN_FLIGHT):  # every query finished
                assert window.acquire(timeout=20.0)
            elapsed = time.monotonic() - t0
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline and (
                    not health or health[-1]["queries_answered"]
                    + health[-1]["queries_rejected"] < n):
                time.sleep(0.1)
            h = health[-1]
            assert daemon.proc.poll() is None  # alive
            daemon.proc.send_signal(signal.SIGTERM)
            rc, err = daemon.wait(30.0)
        finally:
            if daemon.proc.poll() is None:
                daemon.proc.kill()
    figures.record("daemon queries", n, "", f">= {n}")
    figures.record("daemon query rate", n / elapsed, "1/s")
    figures.record("daemon queries rejected", h["queries_rejected"], "",
                   f"== {want_rejected} sent to be rejected")
    assert rc == 0, err[-2000:]
    assert "Traceback" not in err
    assert not bad_replies, bad_replies[:3]
    assert h["queries_rejected"] == got["err"] == want_rejected > 0  # every rejection counted
    assert h["queries_answered"] == n - want_rejected > 0  # every other query reached it
    assert got["ok"] == 0  # nothing learned from a hand-less stream: no skill to send
    assert h["frames"] > frames0  # and it kept tracking throughout


@pytest.mark.timeout(180)
def test_fuzzed_queries_are_answered_and_counted(tmp_path, figures) -> None:
    _fuzz(tmp_path, 10_000, figures)


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_fuzzed_queries_are_answered_and_counted_100k(tmp_path, figures) -> None:
    _fuzz(tmp_path, 100_000, figures)
