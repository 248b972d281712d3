"""`heap.paused` / `heap.settle`: startup's garbage goes, what is alive is frozen, and the
collector is on again after a failed startup."""

from __future__ import annotations

import gc
import weakref

from lfd_daemon import heap


class _Node:
    pass


def test_a_startup_that_fails_leaves_the_collector_on():
    try:
        with heap.paused():
            raise ValueError("bad config")
    except ValueError:
        pass
    assert gc.isenabled()


def test_settle_collects_startup_garbage_freezes_the_rest_and_enables_the_collector():
    gc.unfreeze()
    try:
        with heap.paused():
            assert not gc.isenabled()
            kept, lost = _Node(), _Node()
            lost.self = lost  # a cycle: only the collector frees it
            gone = weakref.ref(lost)
            del lost
            heap.settle()
            assert gone() is None
            assert gc.isenabled()
            assert gc.get_freeze_count() > 0
            assert not any(o is kept for o in gc.get_objects())  # frozen: never walked again
    finally:
        gc.unfreeze()
        gc.enable()
