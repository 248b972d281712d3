"""The task library on seeded synthetic recordings processed by `process`: sessions added one
by one equal one batch fit, more sessions reproduce a held-out one better, the gate holds a
demonstration cut short, and every `tasks` verb (with its bad input) through the CLI."""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import itertools
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from unit.library.fits import held_out_rmse, worst_relative_error

from lfd_daemon.cli import main
from lfd_daemon.library import Cycle, Frames, TaskLibrary
from lfd_daemon.library.runs import read_run
from lfd_daemon.messages import MTM_LABELS
from lfd_daemon.skills import DMP_SKILLS, Demo, Skill, load_task
from lfd_daemon.skills._resample import resample_hermite

TAUGHT, HELD_OUT = (21, 22, 23), 25


def tasks(root: Path, *argv: str) -> int:
    return main(["tasks", "--root", str(root), *argv])


def snapshot(root: Path) -> dict[str, str]:
    """Every file under root with its content hash (and every directory)."""
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            if p.is_file() else "dir" for p in sorted(root.rglob("*"))}


def run_segments(run: Path) -> dict[str, Demo]:
    return load_task(run / "skills.json").demos[0].segments


def test_three_sessions_equal_one_batch_fit_and_help_a_fourth(library_runs, tmp_path,
                                                                figures, capsys):
    root = tmp_path / "tasks"
    for seed in TAUGHT:  # one session after another, each a separate command
        assert tasks(root, "add", "pick", str(library_runs[seed])) == 0
    assert capsys.readouterr().out.count(": absorbed") == 3
    lib = TaskLibrary.read(root, "pick")
    assert [e.status for e in lib.entries] == ["absorbed"] * 3
    assert [Path(e.cycle.session) for e in lib.entries] == [library_runs[s] for s in TAUGHT]
    rel = worst_relative_error(lib.task(), [run_segments(library_runs[s]) for s in TAUGHT])
    figures.record("library of 3 sessions vs batch fit, weights rel", rel, "", "<= 1e-9")
    assert rel <= 1e-9

    # The held-out fourth, reproduced from its own start, goal, duration and end velocities by
    # skills of 1, 2, 3 sessions: averaged over which sessions (a single one's error depends
    # on which one it is), RMS over reach, move and position.
    held = run_segments(library_runs[HELD_OUT])
    taught = [run_segments(library_runs[s]) for s in TAUGHT]
    params = lib.params
    means = []
    for k in (1, 2, 3):
        errs = []
        for subset in itertools.combinations(taught, k):
            sq = []
            for label, variant in DMP_SKILLS.items():
                skill = Skill(label, variant, params)
                for i, segs in enumerate(subset):
                    skill.absorb(segs[label], i)
                sq.append(held_out_rmse(skill, held[label]) ** 2)
            errs.append(float(np.sqrt(np.mean(sq))))
        means.append(float(np.mean(errs)))
        figures.record(f"held-out demo error, {k} session(s)", means[-1] * 1e3, "mm")
    # the library itself, as the three sessions grew it, is the 3-session figure
    sq = [held_out_rmse(sk, held[label]) ** 2 for label, sk in lib.task().skills.items()]
    assert float(np.sqrt(np.mean(sq))) == pytest.approx(means[2], rel=1e-6)
    assert means[0] > means[1] > means[2]


def cut_at_half(d: Demo) -> Demo:
    """The demonstration as if the segment had ended at half its length (resampled again)."""
    grid = np.linspace(0.0, d.duration_s / 2, len(d.t_s))
    pos, vel = resample_hermite(d.t_s, d.pos, d.vel, grid)
    return Demo(d.label, grid, pos, vel, np.gradient(vel, grid, axis=0))


def test_gate_holds_a_move_cut_at_half_its_length(library_runs, tmp_path, figures):
    model, _ = read_run(library_runs[TAUGHT[0]])
    with TaskLibrary.open(tmp_path, "pick", create=model) as lib:
        for seed in TAUGHT[:2]:
            assert lib.add_cycle(read_run(library_runs[seed])[1][0]).status == "absorbed"
        normal = read_run(library_runs[TAUGHT[2]])[1][0]
        segments = dict(normal.segments, move=cut_at_half(normal.segments["move"]))
        bad = lib.add_cycle(dataclasses.replace(normal, session=f"{normal.session} (cut)",
                                                segments=segments))
        ok = lib.add_cycle(normal)
        q = bad.quality["move"]
        figures.record("cut move: shape distance", q.shape, "spans", "<= 0.25 to pass")
        figures.record("cut move: duration ratio", q.duration_ratio, "", "0.67-1.5 to pass")
        figures.record("normal move: shape distance", ok.quality["move"].shape, "spans")
        figures.record("normal move: duration ratio", ok.quality["move"].duration_ratio, "")
        assert bad.status == "held" and bad.reason.startswith("move:"), bad.reason
        assert "reach" not in bad.reason and "position" not in bad.reason
        assert ok.status == "absorbed", ok.reason
        assert lib.task().skills["move"].count == 3  # the held one is kept, not learned
        assert len(lib.entries) == 4


def test_verbs(library_runs, tmp_path, capsys):
    root = tmp_path / "tasks"
    assert tasks(root, "list") == 0
    assert "no task libraries" in capsys.readouterr().out
    assert tasks(root, "add", "pick", *(str(library_runs[s]) for s in TAUGHT)) == 0
    assert tasks(root, "add", "other", str(library_runs[HELD_OUT])) == 0
    capsys.readouterr()
    assert tasks(root, "list") == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("other: 1 demonstrations") and out[1].startswith("pick: 3 demo")

    assert tasks(root, "show", "pick") == 0
    out = capsys.readouterr().out
    assert "skills: reach 3, move 3, position 3" in out and "move: reproduction RMSE" in out

    def counts():
        return {k: s.count for k, s in TaskLibrary.read(root, "pick").task().skills.items()}

    assert tasks(root, "remove", "pick", "1") == 0
    assert [e.id for e in TaskLibrary.read(root, "pick").entries] == [0, 2]
    ref = [run_segments(library_runs[s]) for s in (TAUGHT[0], TAUGHT[2])]
    assert worst_relative_error(TaskLibrary.read(root, "pick").task(), ref) <= 1e-9
    assert tasks(root, "undo", "pick") == 0
    assert [e.id for e in TaskLibrary.read(root, "pick").entries] == [0]
    assert worst_relative_error(TaskLibrary.read(root, "pick").task(), ref[:1]) <= 1e-9

    # accept: a demonstration the gate held (its move cut short), absorbed on request
    with TaskLibrary.open(root, "pick") as lib:
        c = read_run(library_runs[TAUGHT[1]])[1][0]
        segs = dict(c.segments, move=cut_at_half(c.segments["move"]))
        held = lib.add_cycle(dataclasses.replace(c, segments=segs))
        assert held.status == "held"
        lib.save()
    assert counts()["move"] == 1
    assert tasks(root, "show", "pick") == 0
    assert f"held back: {held.reason}" in capsys.readouterr().out
    assert tasks(root, "accept", "pick", str(held.id)) == 0
    assert counts() == {"reach": 2, "move": 2, "position": 2}

    assert tasks(root, "reset", "pick") == 0
    assert counts() == {"reach": 0, "move": 0, "position": 0}
    assert not list((root / "pick" / "demos").iterdir())
    assert "forgot 2 demonstrations" in capsys.readouterr().out


def test_bad_input_is_one_line_and_changes_nothing(library_runs, tmp_path, capsys):
    root = tmp_path / "tasks"
    assert tasks(root, "add", "pick", str(library_runs[TAUGHT[0]])) == 0
    skills = root / "pick" / "skills.json"
    good = skills.read_text()
    capsys.readouterr()

    def refused(*argv: str, match: str) -> None:
        before = snapshot(tmp_path)
        assert tasks(root, *argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("lfd-daemon: error: ") and match in err, err
        assert snapshot(tmp_path) == before

    refused("show", "nothing", match="no task library 'nothing'")
    refused("remove", "nothing", "0", match="no task library")
    refused("remove", "pick", "9", match="has no demonstration 9")
    refused("accept", "pick", "x", match="expected a number")
    refused("accept", "pick", "0", match="not held back")
    refused("add", "pick", str(library_runs[TAUGHT[0]]), match="is already demonstration 0")
    refused("add", "fresh", str(tmp_path / "no_run"), match="run directory not found")
    assert not (root / "fresh").exists()
    broken = tmp_path / "broken_run"
    shutil.copytree(library_runs[TAUGHT[1]], broken)
    (broken / "trajectory.csv").write_text("t,x\n1,2\n")
    refused("add", "pick", str(broken), match="trajectory.csv")

    doc = json.loads(good)
    doc["library"]["version"] = 2
    skills.write_text(json.dumps(doc))
    refused("undo", "pick", match="newer lfd-daemon")
    refused("show", "pick", match="newer lfd-daemon")
    skills.write_text(good[: len(good) // 2])
    refused("reset", "pick", match="cannot read task library")
    refused("list", match="cannot read task library")
    skills.write_text(good)
    (root / "pick" / "demos" / "000.npz").write_bytes(b"not a zip")
    refused("show", "pick", match="cannot read demonstration")

    shutil.rmtree(root / "pick")
    assert tasks(root, "add", "pick", str(library_runs[TAUGHT[0]])) == 0
    with TaskLibrary.open(root, "pick"):  # another writer holds it
        refused("undo", "pick", match="is locked by process")
        refused("add", "pick", str(library_runs[TAUGHT[1]]), match="is locked by process")
    assert tasks(root, "undo", "pick") == 0


@pytest.fixture(scope="module")
def two_cycles(shared, tmp_path_factory) -> tuple[Path, Path]:
    """One seeded two-cycle recording `process`ed with `--task pick`: the run and the library
    root. Evaluation set: seed 41 on 11k_m_dorsal_open.jpg (the gate's onset and jump rules
    were looked at on seeds 31-34 with 11k_f_dorsal_open.jpg)."""
    rec = tmp_path_factory.mktemp("two_rec") / "s41.db3"
    assert main(["synth", "--photo", str(shared / "photos" / "11k_m_dorsal_open.jpg"),
                 "--out", str(rec), "--seed", "41", "--cycles", "2"]) == 0
    run, root = tmp_path_factory.mktemp("two_run"), tmp_path_factory.mktemp("two_lib")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(["process", "--source", str(rec), "--voice",
                     str(rec.with_suffix(".transcript.csv")), "--out", str(run), "--task",
                     "pick", "--task-root", str(root)]) == 0
    # after the figures, where the library stands now
    assert printed.getvalue().splitlines()[-1] == (
        f"task pick: 2 demonstrations (0 held back); reach 2, move 2, position 2 → {root / 'pick'}")
    return run, root


def test_a_two_cycle_recording_is_absorbed_whole(two_cycles, capsys, figures):
    run, root = two_cycles
    segs = json.loads((run / "segments.json").read_text())
    assert sorted((s["cycle"], s["label"]) for s in segs) == sorted(
        itertools.product((0, 1), MTM_LABELS))  # all ten segments
    lib = TaskLibrary.read(root, "pick")
    second = lib.entries[1]
    for label, q in second.quality.items():
        figures.record(f"second cycle {label}: shape", q.shape, "spans", "<= 0.25")
        figures.record(f"second cycle {label}: duration ratio", q.duration_ratio, "",
                       "0.67-1.5")
        figures.record(f"second cycle {label}: jump", 100 * q.jump_m, "cm", "<= 3")
    assert [e.status for e in lib.entries] == ["absorbed", "absorbed"], second.reason
    assert {k: sk.count for k, sk in lib.task().skills.items()} == dict.fromkeys(DMP_SKILLS, 2)
    capsys.readouterr()
    assert tasks(root, "show", "pick") == 0
    assert "held back" not in capsys.readouterr().out


def jumped(c: Cycle, label: str, by_m: float) -> Cycle:
    """The cycle as if its track had followed something `by_m` sideways for the middle third
    of `label` (the segment's resampled path and the camera frames alike), then come back."""
    d = c.segments[label]
    chord = d.pos[-1] - d.pos[0]
    side = by_m * np.cross(chord, [0.0, 0.0, 1.0]) / np.linalg.norm(np.cross(chord, [0, 0, 1]))
    T = d.duration_s
    pos = d.pos + np.where(((d.t_s > T / 3) & (d.t_s < 2 * T / 3))[:, None], side, 0.0)
    lo = c.spans[label][0]
    f = c.frames
    fpos = f.pos + np.where(((f.t > lo + T / 3) & (f.t < lo + 2 * T / 3))[:, None], side, 0.0)
    return dataclasses.replace(
        c, session=f"{c.session} (jumped)", segments={**c.segments, label: Demo(
            d.label, d.t_s, pos, d.vel, d.acc)}, frames=Frames(f.t, fpos, f.vel, f.valid))


def test_a_cut_move_and_a_jumped_track_are_held_back_with_a_reason(two_cycles, tmp_path,
                                                                   capsys, figures):
    run, root0 = two_cycles
    root = tmp_path / "lib"
    shutil.copytree(root0, root)
    normal = read_run(run)[1][1]
    with TaskLibrary.open(root, "pick") as lib:
        cut = lib.add_cycle(dataclasses.replace(
            normal, session=f"{normal.session} (cut)",
            segments={**normal.segments, "move": cut_at_half(normal.segments["move"])}))
        jump = lib.add_cycle(jumped(normal, "move", 0.10))
        lib.save()
    q = jump.quality["move"]
    figures.record("jumped move (10 cm, a third): shape", q.shape, "spans", "<= 0.25 passes")
    figures.record("jumped move (10 cm, a third): jump", 100 * q.jump_m, "cm", "<= 3 passes")
    assert cut.status == "held" and cut.reason.startswith("move:"), cut.reason
    assert jump.status == "held" and "move: the track jumped" in jump.reason, jump.reason
    assert "reach" not in jump.reason and "position" not in jump.reason
    capsys.readouterr()
    assert tasks(root, "show", "pick") == 0
    out = capsys.readouterr().out
    assert f"held back: {cut.reason}" in out and f"held back: {jump.reason}" in out
    assert TaskLibrary.read(root, "pick").task().skills["move"].count == 2
