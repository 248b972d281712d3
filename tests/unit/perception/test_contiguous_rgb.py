"""The detector's input copy: a BGR frame's reversed view becomes the same RGB, contiguous."""

import numpy as np

from lfd_daemon.perception.hands import contiguous_rgb


def test_a_reversed_bgr_view_becomes_the_same_contiguous_rgb() -> None:
    bgr = np.random.default_rng(3).integers(0, 256, (24, 40, 3), dtype=np.uint8)
    view = bgr[..., ::-1]
    out = contiguous_rgb(view)
    assert out.flags.c_contiguous
    assert np.array_equal(out, view)
    assert not np.shares_memory(out, bgr)


def test_other_layouts_are_copied_or_passed_as_they_are() -> None:
    rgb = np.random.default_rng(4).integers(0, 256, (24, 40, 3), dtype=np.uint8)
    assert contiguous_rgb(rgb) is rgb
    strided = rgb[:, ::2]
    out = contiguous_rgb(strided)
    assert out.flags.c_contiguous and np.array_equal(out, strided)
