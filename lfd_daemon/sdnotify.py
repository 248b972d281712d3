"""systemd's notify protocol without a dependency: READY=1, WATCHDOG=1, STOPPING=1, STATUS=.

A unit with `Type=notify` waits for READY=1 (sent once every key is declared and the loop is
about to run), and with `WatchdogSec=` it restarts a service whose main loop stops sending
WATCHDOG=1 within the period: the ping comes from the loop whose progress it vouches for, at
half the period. Messages are datagrams on the AF_UNIX socket named by $NOTIFY_SOCKET (a
leading '@' is the abstract namespace); without it every call is a no-op, so the commands run
the same by hand. See sd_notify(3), sd_watchdog_enabled(3).

For the live daemon's shell: `notify_ready()` once the first stage runs, a `Watchdog` ticked
from its event loop, `notify_stopping()` when shutdown begins.
"""

from __future__ import annotations

import os
import socket
from collections.abc import Mapping


def notify(message: str, env: Mapping[str, str] = os.environ) -> bool:
    """Send one notification; False when not under systemd or the socket is gone."""
    path = env.get("NOTIFY_SOCKET", "")
    if not path or path[0] not in "/@":
        return False
    address = "\0" + path[1:] if path[0] == "@" else path
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC) as s:
            s.sendto(message.encode(), address)
    except OSError:  # systemd went away or the socket is not ours: never fatal
        return False
    return True


def notify_ready(status: str = "", env: Mapping[str, str] = os.environ) -> bool:
    return notify("READY=1" + (f"\nSTATUS={status}" if status else ""), env)


def notify_stopping(env: Mapping[str, str] = os.environ) -> bool:
    return notify("STOPPING=1", env)


def watchdog_period_s(env: Mapping[str, str] = os.environ) -> float | None:
    """The watchdog period systemd asks for (WATCHDOG_USEC, for this process), or None."""
    pid = env.get("WATCHDOG_PID")
    if pid is not None and pid != str(os.getpid()):
        return None
    try:
        usec = int(env.get("WATCHDOG_USEC", ""))
    except ValueError:
        return None
    return usec / 1e6 if usec > 0 else None


class Watchdog:
    """`tick(now)` from the main loop sends WATCHDOG=1 at half the period (no-op without one)."""

    def __init__(self, env: Mapping[str, str] = os.environ) -> None:
        self.env = env
        self.period_s = watchdog_period_s(env)
        self._next_s = -float("inf")

    def tick(self, now_s: float) -> None:
        if self.period_s is None or now_s < self._next_s:
            return
        notify("WATCHDOG=1", self.env)
        self._next_s = now_s + 0.5 * self.period_s
