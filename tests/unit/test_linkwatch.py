"""The robot link's loss and recovery from state arrival times (pure)."""

from __future__ import annotations

import pytest

from lfd_daemon.transport.linkwatch import LinkWatch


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
