"""StopSignals in the process itself: real signals, delivered to this interpreter."""

from __future__ import annotations

import os
import signal
import time

import pytest

from lfd_daemon.signals import StopSignals


@pytest.fixture
def sigint_ignored():
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _deliver(sig: int) -> None:
    os.kill(os.getpid(), sig)
    time.sleep(0.05)  # Python runs handlers between bytecodes of the main thread


def test_an_inherited_sigint_ignore_is_kept_and_sigterm_still_stops(sigint_ignored) -> None:
    """A background job of a script (`lfd-daemon sim &`) starts with SIGINT ignored, so that
    the Ctrl-C meant for the foreground leaves it running; StopSignals took SIGINT over and
    stopped it."""
    with StopSignals() as stop:
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
        _deliver(signal.SIGINT)
        assert not stop.is_set()
        _deliver(signal.SIGTERM)
        assert stop.is_set()
    assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN


def test_ctrl_c_stops_when_sigint_is_not_ignored() -> None:
    old = signal.signal(signal.SIGINT, signal.default_int_handler)  # as from a terminal
    try:
        with StopSignals() as stop:
            _deliver(signal.SIGINT)
            assert stop.is_set()
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, old)
