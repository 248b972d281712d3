"""`process --task` / `--motion`: sessions teach a task library and motion skills as they run
(issues 14 and 16, wired into the session core): three `process --task` calls equal one batch
fit, a spoken "undo" drops the cycle just taught, three `--motion` calls equal one
`motion learn` of the three runs, bad input is one line."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import cv2
import numpy as np
from unit.library.fits import worst_relative_error

from lfd_daemon.cli import main
from lfd_daemon.library import TaskLibrary
from lfd_daemon.robot.process import free_tcp_endpoint
from lfd_daemon.skills import load_task
from lfd_daemon.skills.motion import from_dict

LIBRARY_TAUGHT = (21, 22, 23)  # conftest.LIBRARY_TAUGHT

UNDO_CONFIG = """
[voice.keywords.en]
grasp = ["grasp"]
release = ["release"]
undo = ["undo"]
"""


def test_three_process_task_calls_equal_one_batch_fit(library_teaching, figures):
    runs, root = library_teaching
    lib = TaskLibrary.read(root, "pick")
    assert [e.status for e in lib.entries] == ["absorbed"] * 3
    assert [Path(e.cycle.session) for e in lib.entries] == [runs[s] for s in LIBRARY_TAUGHT]
    for s in LIBRARY_TAUGHT:
        summary = json.loads((runs[s] / "summary.json").read_text())
        assert summary["notices"].get("library_absorbed") == 1, summary["notices"]
    # the batch fit: every run's own demonstrations (its skills.json, learned as it ran)
    taught = [load_task(runs[s] / "skills.json").demos[0].segments for s in LIBRARY_TAUGHT]
    rel = worst_relative_error(lib.task(), taught)
    figures.record("3 process --task calls vs batch fit, weights rel", rel, "", "<= 1e-9")
    assert rel <= 1e-9
    assert {k: s.count for k, s in lib.task().skills.items()} == \
        {"reach": 3, "move": 3, "position": 3}


def with_undo_after_last_release(src: Path, dst: Path, delay_s: float = 0.8) -> float:
    """The transcript with "undo" spoken `delay_s` after its last "release"; its time."""
    with open(src, newline="") as f:
        rows = list(csv.DictReader(f))
    fields = list(rows[0])
    t_rel = max(float(r["t"]) for r in rows if r["word"] == "release")
    undo = {k: "" for k in fields} | {"t": f"{t_rel + delay_s:.3f}", "word": "undo"}
    if "t_end" in undo:
        undo["t_end"] = f"{t_rel + delay_s + 0.4:.3f}"
    if "conf" in undo:
        undo["conf"] = "1.0"
    with open(dst, "w", newline="") as f:
        w = csv.DictWriter(f, fields)
        w.writeheader()
        w.writerows([*rows, undo])
    return t_rel + delay_s


def test_spoken_undo_drops_the_cycle_just_taught(synthetic, tmp_path, capsys):
    rec = synthetic["two"]  # two cycles
    transcript = tmp_path / "undo.transcript.csv"
    with_undo_after_last_release(rec.with_suffix(".transcript.csv"), transcript)
    config = tmp_path / "undo.toml"
    config.write_text(UNDO_CONFIG)
    root, out = tmp_path / "tasks", tmp_path / "run"
    assert main(["process", "--source", str(rec), "--voice", str(transcript), "--config",
                 str(config), "--out", str(out), "--task", "pick", "--task-root",
                 str(root)]) == 0
    capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    n = summary["notices"]  # the second (its reach from the first's release) like the first
    assert n.get("library_absorbed") == 2 and "library_held" not in n, n
    assert summary["notices"].get("library_undone") == 1, summary["notices"]
    assert "unknown_word" not in summary["notices"]  # "undo" never reached the segmenter
    lib = TaskLibrary.read(root, "pick")
    assert [(e.id, e.cycle.cycle) for e in lib.entries] == [(0, 0)]
    # exactly the first cycle: the run's own first demonstration (the run learned both)
    demos = load_task(out / "skills.json").demos
    assert [d.cycle for d in demos] == [0, 1]
    assert worst_relative_error(lib.task(), [demos[0].segments]) <= 1e-9
    assert {k: s.count for k, s in lib.task().skills.items()} == \
        {"reach": 1, "move": 1, "position": 1}


def test_run_teaches_and_undo_drops_the_cycle_just_taught(synthetic, tmp_path, monkeypatch,
                                                         capsys):
    """The live daemon on the recording (paced in real time): the same hook as `process`."""
    rec = synthetic["two"]
    transcript = tmp_path / "undo.transcript.csv"
    with_undo_after_last_release(rec.with_suffix(".transcript.csv"), transcript)
    ep = free_tcp_endpoint()
    config = tmp_path / "undo.toml"
    config.write_text(UNDO_CONFIG + f'[zenoh]\nlisten = "{ep}"\nconnect = ["{ep}"]\n')
    monkeypatch.setenv("LFD_RUNS_DIR", str(tmp_path / "runs"))
    root = tmp_path / "tasks"
    assert main(["run", "--config", str(config), "--source", str(rec), "--voice",
                 str(transcript), "--mode", "learn", "--task", "pick", "--motion", "wave",
                 "--task-root", str(root)]) == 0
    out = capsys.readouterr().out
    assert "motion 'wave': 1 demonstration(s) absorbed, 1 in all" in out
    session = next((tmp_path / "runs").iterdir())
    lib = TaskLibrary.read(root, "pick")
    assert [(e.id, e.cycle.cycle, Path(e.cycle.session)) for e in lib.entries] == \
        [(0, 0, session.resolve())]
    assert worst_relative_error(lib.task(), [load_task(session / "skills.json")
                                             .demos[0].segments]) <= 1e-9
    assert from_dict(json.loads((root / "motions.json").read_text()), "m")["wave"].count == 1


def test_a_locked_library_refuses_the_run(synthetic, tmp_path, capsys):
    root, out = tmp_path / "tasks", tmp_path / "run"
    rec = synthetic["one"]
    with TaskLibrary.open(root, "pick", create=load_task_model()):
        assert main(["process", "--source", str(rec), "--voice",
                     str(rec.with_suffix(".transcript.csv")), "--out", str(out),
                     "--task", "pick", "--task-root", str(root)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("lfd-daemon: error: ") \
        and "is locked by process" in err, err
    assert not out.exists()  # no run file written, not even the directory
    assert not (root / "pick" / "skills.json").exists()


def load_task_model():
    from lfd_daemon.config import load_config
    from lfd_daemon.skills import TaskModel

    cfg = load_config(None)
    return TaskModel.from_config(cfg.skills, cfg.calibration.T_base_camera)


def test_three_process_motion_calls_equal_one_motion_learn(library_teaching, tmp_path, figures,
                                                          capsys):
    runs, root = library_teaching
    taught = json.loads((root / "motions.json").read_text())
    batch = tmp_path / "batch.json"
    assert main(["motion", "learn", "pickpath", *(str(runs[s]) for s in LIBRARY_TAUGHT),
                 "--out", str(batch)]) == 0
    capsys.readouterr()
    a = from_dict(taught, "taught")["pickpath"]
    b = from_dict(json.loads(batch.read_text()), "batch")["pickpath"]
    assert a.count == b.count == 3
    rel = float(np.max(np.abs(a.weights - b.weights)) / np.max(np.abs(b.weights)))
    figures.record("3 process --motion calls vs motion learn of 3 runs, weights rel", rel, "",
                   "<= 1e-9")
    assert rel <= 1e-9


def test_motion_without_a_track_is_one_line(tmp_path, capsys):
    images = tmp_path / "blank"
    (images / "rgb").mkdir(parents=True)
    for i in range(5):  # no hand in any frame: an empty track
        cv2.imwrite(str(images / "rgb" / f"{i:03d}.png"), np.zeros((120, 160, 3), np.uint8))
    root = tmp_path / "tasks"
    assert main(["process", "--source", f"images:{images}", "--fps", "10", "--voice", "none",
                 "--out", str(tmp_path / "run"), "--motion", "wave", "--task-root",
                 str(root)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("lfd-daemon: error: ") \
        and "0 valid samples" in err, err
    assert not (root / "motions.json").exists()
    assert main(["process", "--source", f"images:{images}", "--fps", "10", "--voice", "none",
                 "--out", str(tmp_path / "run"), "--motion", "no/name"]) == 2
    assert "motion name" in capsys.readouterr().err
