"""The robot link's loss and recovery from state arrival times, and another stream followed
instead of ours from the sequence numbers the states echo (pure)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lfd_daemon.transport.linkwatch import LinkWatch, StreamWatch


def test_a_loss_is_found_once_and_its_gap_measured_at_the_next_state():
    w = LinkWatch(0.5)
    assert not w.poll(0.0) and not w.up  # before any state: not up, nothing lost
    for t in (0.0, 0.004, 0.008):
        assert w.state(t) is None
    assert not w.poll(0.4)
    assert w.poll(0.6) and not w.up and w.lost == 1
    assert not w.poll(0.7)  # once per loss
    assert w.figures(2.0).without_states_s == pytest.approx(1.992)  # still going on
    assert w.state(4.708) == pytest.approx(4.7)
    f = w.figures(5.0)
    assert (f.up, f.lost) == (True, 1)
    assert f.without_states_s == pytest.approx(4.7) and f.last_gap_s == pytest.approx(4.7)


def test_a_gap_that_ended_between_polls_still_counts():
    w = LinkWatch(0.5)
    w.state(0.0)
    assert w.state(0.55) == pytest.approx(0.55)
    assert w.figures(0.6).lost == 1 and w.up
    assert w.state(0.56) is None and w.figures(0.6).without_states_s == pytest.approx(0.55)


def test_another_stream_is_found_after_its_grace_and_its_time_counted():
    """The sim echoes the stream id of the target it follows; another than ours, for
    `after_s` while we send, is another daemon's (ours are dropped)."""
    w = StreamWatch(1.0)
    assert w.state(False, -math.inf, 0.0) is None  # we send nothing: nothing to say
    assert w.state(False, 0.0, 0.01) is None  # a restart: the old stream's echo, for now
    assert w.state(True, 0.0, 0.02) is None  # ours adopted
    for t in np.arange(1.0, 1.95, 0.05):
        assert w.state(False, t, t + 0.004) is None  # another stream: grace
    began = w.state(False, 2.0, 2.004)
    assert began is not None and began.began and began.s == pytest.approx(1.0)
    assert w.on and w.times == 1
    assert w.state(False, 2.03, 2.034) is None  # once per stretch
    f = w.figures(3.004)
    assert f == (1, pytest.approx(2.0))  # still going on
    ended = w.state(True, 3.5, 3.504)  # ours followed again
    assert ended is not None and not ended.began and ended.s == pytest.approx(2.5)
    assert not w.on and w.figures(9.0) == (1, pytest.approx(2.5))


def test_a_stretch_ends_when_we_stop_sending():
    w = StreamWatch(1.0)
    for t in np.arange(0.0, 1.2, 0.1):
        w.state(False, t, t)
    assert w.on
    ended = w.state(False, 1.1, 2.5)  # 1.4 s since our last target
    assert ended is not None and not ended.began and ended.s == pytest.approx(2.5)
    assert w.state(False, 1.1, 2.6) is None and not w.on
