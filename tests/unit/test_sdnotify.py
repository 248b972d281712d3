"""sd_notify over a real AF_UNIX datagram socket, as systemd listens on it."""

from __future__ import annotations

import os
import socket

import pytest

from lfd_daemon import sdnotify


@pytest.fixture(params=["path", "abstract"])
def listener(request, tmp_path):
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    if request.param == "path":
        s.bind(str(tmp_path / "notify"))
        name = str(tmp_path / "notify")
    else:
        s.bind(f"\0lfd-test-{os.getpid()}")
        name = f"@lfd-test-{os.getpid()}"
    s.settimeout(1.0)
    yield s, name
    s.close()


def test_ready_stopping_and_status_reach_the_socket(listener) -> None:
    s, name = listener
    env = {"NOTIFY_SOCKET": name}
    assert sdnotify.notify_ready("listening on tcp/127.0.0.1:7447", env)
    assert s.recv(4096) == b"READY=1\nSTATUS=listening on tcp/127.0.0.1:7447"
    assert sdnotify.notify_stopping(env)
    assert s.recv(4096) == b"STOPPING=1"


def test_the_watchdog_pings_at_half_its_period_from_ticks(listener) -> None:
    s, name = listener
    env = {"NOTIFY_SOCKET": name, "WATCHDOG_USEC": "2000000", "WATCHDOG_PID": str(os.getpid())}
    wd = sdnotify.Watchdog(env)
    assert wd.period_s == 2.0
    for t in (0.0, 0.5, 0.99, 1.0, 1.5, 2.1):  # pings at 0, 1.0 and 2.1
        wd.tick(t)
    s.settimeout(0.2)
    got = []
    with pytest.raises(TimeoutError):
        while True:
            got.append(s.recv(4096))
    assert got == [b"WATCHDOG=1"] * 3


def test_without_systemd_everything_is_a_no_op(tmp_path) -> None:
    assert not sdnotify.notify_ready("x", {})
    assert not sdnotify.notify("READY=1", {"NOTIFY_SOCKET": str(tmp_path / "gone")})
    assert sdnotify.watchdog_period_s({"WATCHDOG_USEC": "1000000", "WATCHDOG_PID": "1"}) is None
    assert sdnotify.watchdog_period_s({"WATCHDOG_USEC": "junk"}) is None
    sdnotify.Watchdog({}).tick(0.0)  # nothing to ping, nothing raised
