"""Segmentation config section, `segments.json` rows and the segmentation benchmark."""

from __future__ import annotations

import pytest

from lfd_daemon.config import SegmentationConfig, config_from_dict, load_config
from lfd_daemon.errors import ConfigError
from lfd_daemon.messages import Segment
from lfd_daemon.segmentation.records import segment_record


def test_default_config_has_the_segmentation_section() -> None:
    cfg = load_config()
    assert cfg.segmentation == SegmentationConfig()
    assert cfg.segmentation.prominence_frac == 0.3


@pytest.mark.parametrize("table, key", [
    ({"prominence_frac": 0.0}, "prominence_frac"),
    ({"min_samples": 2}, "min_samples"),
    ({"smooth_accel": 1.0}, "smooth_accel"),
])
def test_bad_segmentation_values_name_the_key(table, key) -> None:
    with pytest.raises(ConfigError, match=key):
        config_from_dict({"segmentation": table})


def test_records_follow_the_run_file_format() -> None:
    assert segment_record(Segment("grasp", 1.5, 1.5, 2)) == {"label": "grasp", "t": 1.5,
                                                             "cycle": 2}
    assert segment_record(Segment("move", 1.5, 2.5)) == {"label": "move", "t_start": 1.5,
                                                         "t_end": 2.5, "cycle": 0}


@pytest.mark.bench
def test_segmentation_benchmarks(figures) -> None:
    from lfd_daemon.bench.segmenter import run_benchmarks

    result = {f.name: f for f in run_benchmarks()}
    for f in result.values():
        figures.record(f.name, f.median, f.unit)
    assert result["segment_state_us"].median < 1000
