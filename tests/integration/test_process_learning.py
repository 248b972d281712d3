"""`process` beyond tracking: voice events, segments and skills written as the run goes,
on the real RGB-D demonstrations with hand-written transcripts (tests/data/README.md)."""

from __future__ import annotations

import json

import pytest

RGBD = ["hrt1_task_1", "hrt1_task_2", "hrt1_task_3"]  # processed once in conftest.rgbd_runs
ORDER = ["reach", "grasp", "move", "position", "release"]


@pytest.mark.parametrize("task", RGBD)
def test_real_rgbd_segments_in_mtm_order(rgbd_runs, task, figures):
    out = rgbd_runs[task]
    segments = json.loads((out / "segments.json").read_text())
    assert [s["label"] for s in segments] == ORDER
    words = [json.loads(line) for line in (out / "voice.jsonl").read_text().splitlines()]
    assert [w["word"] for w in words] == ["grasp", "release"]
    assert set(words[0]) == {"word", "t_start", "t_end", "t", "conf", "engine"}
    grasp = next(s for s in segments if s["label"] == "grasp")
    assert grasp["t"] == pytest.approx(words[0]["t_start"])
    move = next(s for s in segments if s["label"] == "move")
    position = next(s for s in segments if s["label"] == "position")
    assert grasp["t"] <= move["t_start"] < move["t_end"] == position["t_start"]
    assert position["t_end"] <= words[1]["t_start"] + 1e-9
    figures.record(f"{task} move/position split", move["t_end"], "s")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["segments"] == {label: 1 for label in ORDER}
    skills = json.loads((out / "skills.json").read_text())
    assert skills["frame"] == "base"
    # at 10 fps a short move or position can fall under the 8-sample minimum: then it is
    # rejected with a reason, never learned from
    learned = summary["skills"]
    assert "reach" in learned
    rejected = summary["notices"].get("skill_rejected", 0)
    assert len(learned) + rejected == 3
    for name, s in learned.items():
        figures.record(f"{task} {name} reproduction RMSE", s["reproduction_rmse_m"] * 1e3, "mm")
        assert s["demonstrations"] == 1 and s["reproduction_rmse_m"] < 0.01


def test_rrd_holds_voice_segments_and_rollouts(rgbd_runs):
    import rerun.dataframe as rdf

    rec = rdf.load_recording(str(rgbd_runs["hrt1_task_1"] / "run.rrd"))
    paths = {c.entity_path for c in rec.schema().component_columns()}
    for p in ["/voice/words", "/segments/grasp", "/segments/release", "/segments/move",
              "/hand/speed", "/world/skills/reach/rollouts", "/world/skills/reach/demos"]:
        assert p in paths, (p, sorted(paths))


def test_summary_reports_accuracy_against_truth(synthetic, synthetic_runs, rgbd_runs, capsys):
    from lfd_daemon.commands.process import figures_table
    from lfd_daemon.contracts import Summary, from_json

    s = from_json(Summary, json.loads((synthetic_runs["one", "transcript"] / "summary.json")
                                      .read_text()))
    acc = s.accuracy
    assert acc is not None
    assert 0 < acc.median_mm <= acc.p95_mm and 0.9 <= acc.valid_in_view <= 1.0
    table = figures_table(s)
    assert "tip error vs truth" in table and "skill move" in table
    real = from_json(Summary, json.loads((rgbd_runs["hrt1_task_1"] / "summary.json")
                                         .read_text()))
    assert real.accuracy is None and "tip error" not in figures_table(real)
