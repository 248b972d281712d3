"""Rerun sinks of a live session: `run.rrd` always, plus an optional live viewer.

rerun-sdk 0.23.1 has no multi-sink call, so a file plus a viewer is two streams sharing one
recording id, and every call goes to both (`Tee`). `serve[:HOST:PORT]` serves without
authentication: opt-in, on loopback (127.0.0.1:9876) unless a host is named, with a warning
for any other. The SDK's own `serve_grpc` binds all interfaces and takes no address, so the
server is Rerun's own `rerun --serve-grpc --bind HOST` in a child process (it dies with this
one) and the live stream connects to it.
"""

from __future__ import annotations

import ipaddress
import logging
import re
import subprocess
import sys
import uuid
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rerun as rr

from lfd_daemon.errors import InputError
from lfd_daemon.logging_rerun.blueprint import blueprint_for
from lfd_daemon.logging_rerun.logger import open_recording
from lfd_daemon.signals import die_with_parent

log = logging.getLogger(__name__)

SINKS = ("save", "spawn", "connect[:URL]", "serve[:[HOST:]PORT]")
SERVE_HOST, SERVE_PORT = "127.0.0.1", 9876
_GRPC_URL = re.compile(r"rerun(\+https?)?://[^/\s]+/proxy")
SERVER_MEMORY_LIMIT = "25%"  # what the server buffers for viewers that connect late


@dataclass(frozen=True)
class SinkSpec:
    """`--rerun`: kind is save (the session's run.rrd only), spawn, connect or serve."""

    kind: str = "save"
    arg: str = ""


def parse_sink(spec: str | None) -> SinkSpec:
    if spec is None:
        return SinkSpec()
    kind, _, arg = spec.partition(":")
    if kind in ("save", "spawn") and not arg:
        return SinkSpec(kind)
    if kind == "connect":
        if arg and not _GRPC_URL.fullmatch(arg):  # rerun raises a RuntimeError for these
            raise InputError(f"--rerun connect:URL wants rerun+http://HOST:PORT/proxy, "
                             f"got {arg!r}")
        return SinkSpec(kind, arg)
    if kind == "serve":
        host, _, port = arg.rpartition(":")
        if arg and not (port.isdigit() and 0 < int(port) < 65536):
            raise InputError(f"--rerun serve[:HOST:PORT] wants a port number, got {arg!r}")
        try:
            ipaddress.ip_address(host or SERVE_HOST)
        except ValueError:
            raise InputError(f"--rerun serve:HOST:PORT wants an IP address, got {host!r}"
                             ) from None
        return SinkSpec(kind, arg)
    raise InputError(f"--rerun {spec!r}: expected one of {', '.join(SINKS)}")


class Tee:
    """Forwards every RecordingStream call to several streams (the first one's result)."""

    def __init__(self, *streams: rr.RecordingStream) -> None:
        self.streams = streams

    def __getattr__(self, name: str) -> Callable[..., Any]:
        methods = [getattr(s, name) for s in self.streams]

        def call(*args: Any, **kwargs: Any) -> Any:
            out = [m(*args, **kwargs) for m in methods]
            return out[0]

        return call


def open_sinks(save_path: Path, spec: SinkSpec, kind: str = "both") -> Any:
    """The recording to log to: a RecordingStream, or a `Tee` of the file and a viewer; both
    with the layout of the run's `kind` (its mode).

    Also shortens the GIL switch interval to 0.5 ms, as `sim` does: the logging threads
    (frames, robot batches) hold the GIL in Python-side Arrow conversion, and at the default
    5 ms the main loop waited for them up to 2.4 ms per frame p95 (the viewer benchmark).
    """
    sys.setswitchinterval(0.0005)
    rid = str(uuid.uuid4())
    rec = open_recording(save_path, kind=kind, recording_id=rid)
    if spec.kind == "save":
        return rec
    live = rr.RecordingStream("lfd-daemon", recording_id=rid)
    bp = blueprint_for(kind)
    if spec.kind == "spawn":
        live.spawn(default_blueprint=bp)
    elif spec.kind == "connect":
        live.connect_grpc(spec.arg or None, default_blueprint=bp)
    else:
        host, _, port = spec.arg.rpartition(":")
        host, port = host or SERVE_HOST, int(port or SERVE_PORT)
        server = _serve(host, port)
        url = f"rerun+http://{_url_host(host)}:{port}/proxy"
        if ipaddress.ip_address(host).is_loopback:
            log.info("rerun: serving %s on loopback", url)
        else:
            log.warning("rerun: serving %s without authentication: anyone who can reach it "
                        "can watch the camera", url)
        live.connect_grpc(url, default_blueprint=bp)
        tee = Tee(rec, live)
        weakref.finalize(tee, _stop, server, live)
        return tee
    return Tee(rec, live)


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def _serve(host: str, port: int) -> subprocess.Popen[bytes]:
    """`rerun --serve-grpc` bound to host:port, killed by the kernel if this process dies."""
    import rerun_cli  # the viewer binary rerun-sdk ships (its `rerun` script is a wrapper)

    rerun = Path(rerun_cli.__file__).parent / "rerun"
    try:
        return subprocess.Popen(
            [str(rerun), "--serve-grpc", "--bind", host, "--port", str(port),
             "--server-memory-limit", SERVER_MEMORY_LIMIT],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            preexec_fn=die_with_parent)
    except OSError as e:
        raise InputError(f"--rerun serve: cannot start {rerun}: {e.strerror}") from None


def _stop(server: subprocess.Popen[bytes], live: rr.RecordingStream) -> None:
    """The stream first (what it holds reaches the server), then the server."""
    live.flush()
    live.disconnect()
    server.terminate()
    try:
        server.wait(5.0)
    except subprocess.TimeoutExpired:
        server.kill()
