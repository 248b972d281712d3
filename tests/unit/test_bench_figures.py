"""`bench --json` entries: median and range of the samples, the reference and the ratio."""

from __future__ import annotations

import json
import math

import pytest

from lfd_daemon.bench.figures import Figure, medians, single, unit_of

KEYS = {"name", "unit", "median", "min", "max", "reference_name", "reference_median", "ratio"}


def test_a_figure_is_the_median_and_range_of_its_samples_beside_its_reference() -> None:
    ref = Figure.of("bare_s", "s", [2.0, 1.0, 4.0])
    f = Figure.of("process_s", "s", [3.0, 2.2, 2.4, 9.0], ref)
    assert (ref.median, ref.min, ref.max) == (2.0, 1.0, 4.0)
    assert (f.median, f.min, f.max) == (pytest.approx(2.7), 2.2, 9.0)
    assert f.reference_name == "bare_s" and f.ratio == pytest.approx(2.7 / 2.0)
    d = json.loads(json.dumps(f.to_json()))
    assert set(d) == KEYS and d["ratio"] == pytest.approx(1.35)
    assert ref.to_json()["ratio"] is None and ref.to_json()["reference_name"] is None


def test_no_samples_is_nan_and_a_zero_reference_has_no_ratio() -> None:
    assert math.isnan(Figure.of("x_ms", "ms", []).median)
    assert math.isnan(Figure.of("x_ms", "ms", [1.0], Figure.of("r", "ms", [0.0])).ratio)


def test_single_values_take_their_unit_from_the_name() -> None:
    figs = single({"a_ms": 1.5, "b_ms_per_s": 2.0, "c_us": 3.0, "vosk_rtf": 40.0,
                   "grid pocketsphinx x recall_pct (n=8)": 50.0, "lost": 0.0})
    assert [f.unit for f in figs] == ["ms", "ms/s", "µs", "x", "%", ""]
    assert all(f.median == f.min == f.max for f in figs)
    assert medians(figs)["a_ms"] == 1.5 and unit_of("startup_s") == "s"


def test_the_cli_writes_one_entry_per_figure(tmp_path, capsys) -> None:
    from lfd_daemon.cli import main

    out = tmp_path / "bench.json"
    assert main(["bench", "--only", "segmentation", "--json", str(out)]) == 0
    entries = json.loads(out.read_text())["segmentation"]
    assert [e["name"] for e in entries] == ["segment_state_us", "segment_release_4s_ms"]
    assert all(set(e) == KEYS and e["min"] <= e["median"] <= e["max"] for e in entries)
    assert "segment_state_us" in capsys.readouterr().out


def test_the_cli_refuses_a_json_path_in_no_directory(tmp_path, capsys) -> None:
    from lfd_daemon.cli import main

    assert main(["bench", "--only", "segmentation", "--json",
                 str(tmp_path / "nope" / "b.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("lfd-daemon: error: --json")
