"""Rerun sinks of a live session: `run.rrd` always, plus an optional live viewer.

rerun-sdk 0.23.1 has no multi-sink call, so a file plus a viewer is two streams sharing one
recording id, and every call goes to both (`Tee`). `serve` listens on all interfaces with
no authentication: opt-in, with a warning.
"""

from __future__ import annotations

import logging
import sys
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rerun as rr

from lfd_daemon.errors import InputError
from lfd_daemon.logging_rerun.blueprint import blueprint_for
from lfd_daemon.logging_rerun.logger import open_recording

log = logging.getLogger(__name__)

SINKS = ("save", "spawn", "connect[:URL]", "serve[:PORT]")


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
        return SinkSpec(kind, arg)
    if kind == "serve":
        if arg and not (arg.isdigit() and 0 < int(arg) < 65536):
            raise InputError(f"--rerun serve:PORT wants a port number, got {arg!r}")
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
        url = live.serve_grpc(grpc_port=int(spec.arg) if spec.arg else None,
                              default_blueprint=bp)
        log.warning("rerun: serving %s on all interfaces, without authentication: anyone who "
                    "can reach this port can watch the camera", url)
    return Tee(rec, live)
