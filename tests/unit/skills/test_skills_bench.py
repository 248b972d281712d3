"""The skills benchmarks: fit and rollout side by side with movement_primitives. Goals to
report (issue 5), not gates: fit at most half of mp's imitate, a 1.5 s rollout within 5 ms."""

from __future__ import annotations

import json

import pytest

from lfd_daemon.bench.dmp import run_benchmarks

NAMES = ("fit_300x50", "rollout_move_1p5s_1khz")


def test_benchmark_figures_are_complete():
    pytest.importorskip("movement_primitives")
    result = {f.name: f for f in run_benchmarks(runs=3)}
    for name in NAMES:
        for key in (f"skills_{name}_ms", f"skills_{name}_ms_per_s", f"mp_{name}_ms",
                    f"mp_{name}_ms_per_s"):
            f = result[key]
            assert 0.0 < f.min <= f.median <= f.max, key
        for suffix in ("ms", "ms_per_s"):  # ours beside mp's
            ours = result[f"skills_{name}_{suffix}"]
            assert ours.reference_name == f"mp_{name}_{suffix}"
            assert ours.ratio == pytest.approx(ours.median / result[ours.reference_name].median)
        assert result[f"skills_{name}_ms_per_s"].median == pytest.approx(
            result[f"skills_{name}_ms"].median / 1.5)


@pytest.mark.bench
def test_skills_benchmarks_through_the_cli(tmp_path, capsys, figures):
    from lfd_daemon.cli import main

    out = tmp_path / "bench.json"
    assert main(["bench", "--only", "skills", "--json", str(out)]) == 0
    result = {e["name"]: e for e in json.loads(out.read_text())["skills"]}
    assert "skills_fit_300x50_ms" in capsys.readouterr().out
    goals = {"skills_fit_300x50_ms": "ratio <= 0.5 (half of mp)",
             "skills_rollout_move_1p5s_1khz_ms": "<= 5"}
    for key, e in result.items():
        figures.record(key, e["median"], e["unit"], goals.get(key, ""))
