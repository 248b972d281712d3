"""The task library on synthetic cycles: exact learning across sessions and removals, files
versioned and strict, one writer at a time, the quality gate."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from fits import worst_relative_error

from lfd_daemon.errors import InputError
from lfd_daemon.library import Cycle, Frames, TaskLibrary
from lfd_daemon.library.quality import (
    GateBounds,
    Quality,
    failures,
    largest_jump_m,
    movement,
    score,
)
from lfd_daemon.messages import Segment
from lfd_daemon.skills import DMP_SKILLS, DmpParams, TaskModel, demo_from_segment, load_task

PARAMS = DmpParams()
LEGS = {"reach": ([0.3, 0.0, 0.35], [0.45, -0.15, 0.05], 1.2),
        "move": ([0.45, -0.15, 0.05], [0.5, 0.2, 0.12], 1.5),
        "position": ([0.5, 0.2, 0.12], [0.5, 0.2, 0.08], 0.6)}


def leg(label, rng, scale_t=1.0, cut=1.0, jump_m=0.0):
    """A min-jerk leg with a sideways bump, noisy, optionally cut short or with a jumped track."""
    start, goal, tau = (np.array(LEGS[label][0]), np.array(LEGS[label][1]),
                        LEGS[label][2] * scale_t)
    start = start + rng.normal(0.0, 0.003, 3)
    goal = goal + rng.normal(0.0, 0.003, 3)
    t = np.linspace(0.0, tau, 60)
    s = t / tau
    mj, mjd = 10 * s**3 - 15 * s**4 + 6 * s**5, (30 * s**2 - 60 * s**3 + 30 * s**4) / tau
    bump = 64 * s**3 * (1 - s) ** 3 * (0.04 + rng.normal(0.0, 0.004))
    bumpd = np.gradient(bump, t)
    pos = start + np.outer(mj, goal - start) + np.outer(bump, [0.0, 0.0, 1.0])
    vel = np.outer(mjd, goal - start) + np.outer(bumpd, [0.0, 0.0, 1.0])
    if label == "move":  # ends moving, as a move does
        vel[-1] += 0.05
    pos = pos + rng.normal(0.0, 0.0005, pos.shape)
    if jump_m:
        pos[len(t) // 3: 2 * len(t) // 3] += [jump_m, 0.0, 0.0]  # sideways, for a third
    keep = t <= cut * tau + 1e-12
    return demo_from_segment(Segment(label, 0.0, tau, 0, t[keep], pos[keep], vel[keep]),
                             np.eye(4), PARAMS.n_samples)


def cycle(seed, session="s", valid=1.0, **bad):
    rng = np.random.default_rng(seed)
    segments, spans, t0 = {}, {}, 0.0
    for label in DMP_SKILLS:
        d = leg(label, rng, **(bad if label == "move" else {}), scale_t=1 + 0.05 * rng.normal())
        segments[label] = d
        spans[label] = (t0, t0 + d.duration_s)
        t0 += d.duration_s
    spans["grasp"] = (spans["reach"][1],) * 2
    spans["release"] = (spans["position"][1],) * 2
    ft = np.arange(0.0, t0, 1 / 15)
    ok = rng.random(len(ft)) < valid
    frames = Frames(ft, np.zeros((len(ft), 3)), np.zeros((len(ft), 3)), ok)
    return Cycle(session, seed, segments, spans, frames)


def rel_err(task, cycles):
    return worst_relative_error(task, [c.segments for c in cycles])


def new(tmp_path, bounds=None):
    return TaskLibrary.open(tmp_path, "pick", create=TaskModel(PARAMS), bounds=bounds)


def test_sessions_one_after_another_equal_one_batch_fit(tmp_path, figures):
    cycles = [cycle(i) for i in range(4)]
    with new(tmp_path) as lib:  # session A
        for c in cycles[:2]:
            assert lib.add_cycle(c).status == "absorbed"
        lib.save()
    with TaskLibrary.open(tmp_path, "pick") as lib:  # session B, after a reopen from disk
        for c in cycles[2:]:
            assert lib.add_cycle(c).status == "absorbed"
        lib.save()
    task = TaskLibrary.read(tmp_path, "pick").task()
    assert {k: s.count for k, s in task.skills.items()} == dict.fromkeys(DMP_SKILLS, 4)
    assert task.gripper_counts == {"grasp": 4, "release": 4}
    rel = rel_err(task, cycles)
    figures.record("library A+B vs batch, weights rel", rel, "", "<= 1e-9")
    assert rel <= 1e-9
    # its skills.json is an ordinary skills file too
    again = load_task(tmp_path / "pick" / "skills.json")
    assert np.array_equal(again.skills["move"].weights, task.skills["move"].weights)


def test_remove_and_undo_equal_a_refit_without_them(tmp_path, figures):
    cycles = [cycle(i) for i in range(4)]
    with new(tmp_path) as lib:
        for c in cycles:
            lib.add_cycle(c)
        lib.save()
    with TaskLibrary.open(tmp_path, "pick") as lib:
        assert lib.remove(1).cycle.cycle == 1
        assert lib.undo().id == 3
        lib.save()
    lib = TaskLibrary.read(tmp_path, "pick")
    assert [e.id for e in lib.entries] == [0, 2]
    assert sorted(p.name for p in (tmp_path / "pick" / "demos").iterdir()) == ["000.npz",
                                                                              "002.npz"]
    rel = rel_err(lib.task(), [cycles[0], cycles[2]])
    figures.record("library after remove+undo vs refit, weights rel", rel, "", "<= 1e-9")
    assert rel <= 1e-9
    with TaskLibrary.open(tmp_path / "fresh", "pick", create=TaskModel(PARAMS)) as ref:
        ref.add_cycle(cycles[0])
        ref.add_cycle(cycles[2])
        for label, sk in ref.task().skills.items():
            assert np.array_equal(sk.stats.A, lib.task().skills[label].stats.A)
    with TaskLibrary.open(tmp_path, "pick") as lib:  # ids are never reused
        assert lib.add_cycle(cycles[3]).id == 4
        assert lib.reset() == 3
        lib.save()
    assert TaskLibrary.read(tmp_path, "pick").task().skills["reach"].count == 0


def test_gate_holds_a_cut_move_and_a_jumped_track_absorbs_a_normal_one(tmp_path):
    bounds = GateBounds()
    with new(tmp_path, bounds) as lib:
        first = lib.add_cycle(cycle(0, valid=0.3))  # a skill's first is always absorbed
        assert first.status == "absorbed" and first.quality["move"].shape is None
        normal = lib.add_cycle(cycle(1))
        assert normal.status == "absorbed", normal.reason
        cut = lib.add_cycle(cycle(2, cut=0.5))
        assert cut.status == "held" and cut.reason.startswith("move:")
        assert "duration" in cut.reason and "reach" not in cut.reason
        jumped = lib.add_cycle(cycle(3, jump_m=0.2))
        assert jumped.status == "held" and "move: shape" in jumped.reason
        lost = lib.add_cycle(cycle(4, valid=0.5))
        assert lost.status == "held" and "track valid" in lost.reason
        task = lib.task()
        assert task.skills["move"].count == 2  # held ones are kept, not learned
        assert len(task.demos) == 5
        assert lib.accept(cut.id).status == "accepted"
        assert lib.task().skills["move"].count == 3
        with pytest.raises(InputError, match="not held back"):
            lib.accept(normal.id)
        with pytest.raises(InputError, match="is already demonstration 1"):
            lib.add_cycle(cycle(1))
        lib.save()
    doc = json.loads((tmp_path / "pick" / "skills.json").read_text())
    held = [e for e in doc["library"]["entries"] if e["status"] == "held"]
    assert [e["id"] for e in held] == [3, 4] and all(e["reason"] for e in held)


def test_quality_figures():
    rng = np.random.default_rng(5)
    a, b = leg("reach", rng), leg("reach", rng)
    q = score(b, [a], 0.9, 0.0)
    assert 0.0 < q.shape < 0.1 and 0.9 < q.duration_ratio < 1.1
    assert failures("reach", q, GateBounds()) == []
    assert score(a, [a], 1.0, 0.0).shape == 0.0
    slow = Quality(1.0, 0.0, 1.6)
    assert "1.60 times" in failures("reach", slow, GateBounds())[0]


def test_files_are_versioned_and_read_strictly(tmp_path):
    with new(tmp_path) as lib:
        lib.add_cycle(cycle(0))
        lib.save()
    path = tmp_path / "pick" / "skills.json"
    good = path.read_text()

    def write(change):
        doc = json.loads(good)
        change(doc)
        path.write_text(json.dumps(doc))

    write(lambda d: d["library"].update(version=2))
    with pytest.raises(InputError, match="newer lfd-daemon"):
        TaskLibrary.read(tmp_path, "pick")
    write(lambda d: d["library"].update(version=0))
    with pytest.raises(InputError, match="older"):
        TaskLibrary.read(tmp_path, "pick")
    write(lambda d: d.pop("library"))
    with pytest.raises(InputError, match="not a task library"):
        TaskLibrary.read(tmp_path, "pick")
    write(lambda d: d["library"]["entries"][0].update(status="maybe"))
    with pytest.raises(InputError, match="malformed"):
        TaskLibrary.read(tmp_path, "pick")
    path.write_text(good[:100])
    with pytest.raises(InputError, match="cannot read"):
        TaskLibrary.read(tmp_path, "pick")
    path.write_text(good)
    npz = tmp_path / "pick" / "demos" / "000.npz"
    npz.write_bytes(npz.read_bytes()[:200])
    with pytest.raises(InputError, match="cannot read demonstration"):
        TaskLibrary.read(tmp_path, "pick")
    with pytest.raises(InputError, match="no task library"):
        TaskLibrary.read(tmp_path, "other")
    with pytest.raises(InputError, match="task name"):
        TaskLibrary.read(tmp_path, "../pick")


def test_one_writer_at_a_time_and_stale_locks(tmp_path):
    with new(tmp_path) as lib:
        lib.add_cycle(cycle(0))
        lib.save()
        lock = tmp_path / "pick" / "lock"
        assert lock.read_text().strip() == str(os.getpid())
        with pytest.raises(InputError, match=f"locked by process {os.getpid()}"):
            TaskLibrary.open(tmp_path, "pick")
        assert TaskLibrary.read(tmp_path, "pick").entries  # readers are not refused
    assert not lock.exists()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout
    lock.write_text(dead)  # a writer that died without unlocking
    with TaskLibrary.open(tmp_path, "pick") as lib:
        assert lock.read_text().strip() == str(os.getpid())
    lock.write_text("garbage")
    with TaskLibrary.open(tmp_path, "pick"):
        pass
    assert not lock.exists()


def test_a_failed_first_open_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError), new(tmp_path):
        raise RuntimeError("the command failed before its first save")
    assert list(tmp_path.iterdir()) == []


def test_the_session_core_hands_over_segments_and_states(tmp_path):
    """What `process --task` / `run --task` will call: the segmenter's segments (C frame) and
    the session's hand states → a cycle; the library then learns exactly what TaskModel.absorb
    learns from the same segments."""
    from lfd_daemon.library import cycle_of_segments, frames_of_states
    from lfd_daemon.messages import HandState

    T = np.array([[0.0, 0.0, 1.0, -0.3], [-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.6],
                  [0.0, 0.0, 0.0, 1.0]])
    R, p = T[:3, :3], T[:3, 3]
    reference = TaskModel(PARAMS, T)
    with TaskLibrary.open(tmp_path, "pick", create=TaskModel(PARAMS, T)) as lib:
        for k in range(2):
            w = cycle(k)
            segs, t0 = [], 0.0
            for label in ("reach", "grasp", "move", "position", "release"):
                if label in ("grasp", "release"):
                    segs.append(Segment(label, t0, t0, k))
                    continue
                d = w.segments[label]
                segs.append(Segment(label, t0, t0 + d.duration_s, k, t0 + d.t_s,
                                    (d.pos - p) @ R, d.vel @ R))  # into C
                t0 += d.duration_s
            segs.append(Segment("reach", 0.0, 0.1, k, np.linspace(0, 0.1, 5),
                                np.zeros((5, 3)), np.zeros((5, 3))))  # too short
            states = [HandState(i, ti, i != 3, np.array([0.1, 0.2, 0.5]), np.zeros(3),
                               np.zeros((21, 3)), False) for i, ti in enumerate(w.frames.t)]
            c, notices = cycle_of_segments("live", segs[:5], frames_of_states(states, T), T,
                                           lib.task())
            assert not notices and sorted(c.spans) == ["grasp", "move", "position", "reach",
                                                       "release"]
            assert np.allclose(c.frames.pos[0], T[:3, :3] @ [0.1, 0.2, 0.5] + p)
            assert np.isnan(c.frames.pos[3]).all() and not c.frames.valid[3]
            _, rejected = cycle_of_segments("live", segs[5:], c.frames, T, lib.task())
            assert [n.kind for n in rejected] == ["skill_rejected"]
            assert lib.add_cycle(c).status == "absorbed"
            reference.absorb(segs[:5], T)
        for label, sk in lib.task().skills.items():
            assert np.array_equal(sk.weights, reference.skills[label].weights)


def test_a_stream_of_states_and_segments_feeds_the_library(tmp_path):
    """LibraryFeed as `process --task` / `run --task` will drive it: states and segments in
    stream order, a cycle per release, saved at once; the spoken undo drops the last one."""
    from lfd_daemon.library.feed import LibraryFeed
    from lfd_daemon.messages import HandState

    T = np.eye(4)
    lib = TaskLibrary.open(tmp_path, "pick", create=TaskModel(PARAMS, T))
    feed = LibraryFeed(lib, "session-1", T, "rec.db3")
    dt, t, index = 1 / 15, 0.0, 0
    kinds = []
    for k in range(3):
        w = cycle(k, cut=0.5) if k == 2 else cycle(k)
        t0 = t
        segs = []
        for label in ("reach", "grasp", "move", "position", "release"):
            if label in ("grasp", "release"):
                segs.append(Segment(label, t, t, k))
                continue
            d = w.segments[label]
            segs.append(Segment(label, t, t + d.duration_s, k, t + d.t_s, d.pos, d.vel))
            t += d.duration_s
        while index * dt <= t + 2 * dt:  # the states run a little past the release
            feed.on_state(HandState(index, index * dt, True, np.array([0.4, 0.0, 0.2]),
                                    np.zeros(3), np.zeros((21, 3)), False))
            index += 1
        for s in segs:
            kinds += [n.kind for n in feed.on_segment(s)]
        entry = lib.entries[-1]
        src = entry.cycle.source
        assert src.spec == "rec.db3" and entry.cycle.frames.t[0] >= t0 - 1e-9
        assert entry.cycle.frames.t[-1] >= t - 1e-9 > entry.cycle.frames.t[-2]
        assert src.last_frame - src.first_frame + 1 == len(entry.cycle.frames.t)
    assert kinds == ["library_absorbed", "library_absorbed", "library_held"]
    assert "move:" in lib.entries[2].reason
    assert [e.id for e in TaskLibrary.read(tmp_path, "pick").entries] == [0, 1, 2]  # saved
    assert feed.undo(t).kind == "library_undone"
    assert [e.id for e in TaskLibrary.read(tmp_path, "pick").entries] == [0, 1]
    lib.close()


def test_tasks_cli_defaults_to_the_data_dir(tmp_path, monkeypatch, capsys):
    from lfd_daemon.cli import main

    monkeypatch.setenv("LFD_DATA_DIR", str(tmp_path))
    with new(tmp_path / "tasks") as lib:
        lib.add_cycle(cycle(0))
        lib.save()
    assert main(["tasks", "list"]) == 0
    assert capsys.readouterr().out.startswith("pick: 1 demonstrations (0 held back); reach 1")
    assert main(["tasks"]) == 2 and "required: VERB" in capsys.readouterr().err


def test_the_feed_with_dropped_frames_and_nothing_to_undo(tmp_path):
    """A live run that dropped frames: the cycle is kept without its source (its rows are not
    one per source frame) and reads back; an undo with nothing to undo is a notice."""
    from lfd_daemon.library.feed import LibraryFeed
    from lfd_daemon.messages import HandState

    T = np.eye(4)
    with TaskLibrary.open(tmp_path, "pick", create=TaskModel(PARAMS, T)) as lib:
        feed = LibraryFeed(lib, "live", T, "rec.db3")
        assert feed.undo(0.0).kind == "library_skipped"
        w, t, segs = cycle(0), 0.0, []
        for label in ("reach", "grasp", "move", "position", "release"):
            if label in ("grasp", "release"):
                segs.append(Segment(label, t, t, 0))
                continue
            d = w.segments[label]
            segs.append(Segment(label, t, t + d.duration_s, 0, t + d.t_s, d.pos, d.vel))
            t += d.duration_s
        dt = 1 / 15
        for i in range(int(t / dt) + 3):
            if i % 4 != 1:  # every fourth frame dropped
                feed.on_state(HandState(i, i * dt, True, np.array([0.4, 0.0, 0.2]),
                                        np.zeros(3), np.zeros((21, 3)), False))
        kinds = [n.kind for s in segs for n in feed.on_segment(s)]
        assert kinds == ["library_absorbed"]
        assert lib.entries[0].cycle.source is None
    assert TaskLibrary.read(tmp_path, "pick").entries[0].cycle.source is None


def test_a_reach_that_starts_with_a_retreat_and_a_pause_is_scored_from_its_last_onset():
    rng = np.random.default_rng(7)
    a, b = leg("reach", rng), leg("reach", rng)
    # b as a second cycle's reach: from the last place, out and back up, a pause, then b
    t_ret = np.linspace(0.0, 1.0, 40)
    s = t_ret**3 * (10 - 15 * t_ret + 6 * t_ret**2)
    place = b.pos[0] + [0.15, 0.2, -0.1]
    ret = place + np.outer(s, b.pos[0] - place)
    ret_v = np.gradient(ret, t_ret, axis=0)
    t = np.r_[t_ret, 1.0 + np.linspace(0.02, 0.4, 20), 1.4 + b.t_s[1:]]
    pos = np.vstack([ret, np.tile(b.pos[0], (20, 1)), b.pos[1:]])
    vel = np.vstack([ret_v, np.zeros((20, 3)), b.vel[1:]])
    long = demo_from_segment(Segment("reach", 0.0, t[-1], 0, t, pos, vel), np.eye(4),
                             PARAMS.n_samples)
    m = movement(long)
    assert abs(m.duration_s - movement(b).duration_s) < 0.03 and np.allclose(m.pos[-1], b.pos[-1])
    q = score(long, [a], 1.0, 0.0)
    assert q.shape < 0.1 and 0.9 < q.duration_ratio < 1.1, q
    assert failures("reach", q, GateBounds()) == []
    assert movement(a).duration_s > 0.85 * a.duration_s  # from rest: all but its slow start


def test_a_jump_away_and_back_is_measured_a_single_catch_up_is_not():
    t = np.arange(60) / 30.0
    pos = np.column_stack([0.3 * t, np.zeros(60), np.zeros(60)])
    vel = np.tile([0.3, 0.0, 0.0], (60, 1))
    assert largest_jump_m(t, pos, vel) < 1e-9
    caught_up = pos.copy()
    caught_up[30:] += [0.0, 0.05, 0.0]  # one step (coasting drifted, the track snapped back)
    assert largest_jump_m(t, caught_up, vel) < 1e-9
    jumped = pos.copy()
    jumped[20:40] += [0.0, 0.1, 0.0]  # followed something 10 cm away for a third, then back
    assert abs(largest_jump_m(t, jumped, vel) - 0.1) < 1e-9
    gap = jumped.copy()
    gap[19:21] = np.nan  # a step across invalid frames is not one
    assert largest_jump_m(t, gap, vel) < 1e-9  # the way out fell in a gap: one step left
    q = Quality(1.0, 0.05, 1.0, 0.1)
    assert "jumped 10.0 cm away and back" in failures("move", q, GateBounds())[0]


def _turned(c: Cycle, seed: int) -> Cycle:
    """The cycle with the hand turning about the vertical on each leg (in W, on its grid)."""
    import dataclasses

    from lfd_daemon.skills.orientation import angular_velocity, with_yaw

    rng = np.random.default_rng(100 + seed)
    segments = {}
    for label, d in c.segments.items():
        s = d.t_s / d.duration_s
        q = with_yaw(rng.normal(0.0, 0.5) + rng.normal(0.0, 0.4) * (10 * s**3 - 15 * s**4
                                                                     + 6 * s**5))
        segments[label] = dataclasses.replace(d, quat=q, angvel=angular_velocity(d.t_s, q))
    return dataclasses.replace(c, segments=segments)


def test_the_library_learns_the_orientation_as_the_task_model_does(tmp_path, figures):
    """Orientation statistics per entry, summed: the same weights as absorbing the same
    demonstrations one by one, also after a save and a reopen."""
    cycles = [_turned(cycle(i), i) for i in range(3)]
    with new(tmp_path) as lib:
        for c in cycles:
            assert lib.add_cycle(c).status == "absorbed"
        lib.save()
    task = TaskLibrary.read(tmp_path, "pick").task()
    direct = TaskModel(PARAMS)
    for i, c in enumerate(cycles):
        for label, d in c.segments.items():
            direct.skills[label].absorb(d, i)
    worst = 0.0
    for label in DMP_SKILLS:
        w, ref = task.skills[label].orientation.weights, direct.skills[label].orientation.weights
        assert np.abs(ref).max() > 0.1  # it learned a turn
        worst = max(worst, float(np.abs(w - ref).max() / np.abs(ref).max()))
        assert task.skills[label].yaw_change() == pytest.approx(
            direct.skills[label].yaw_change(), abs=1e-12)
    figures.record("library orientation vs task model, weights rel", worst, "", "<= 1e-9")
    assert worst <= 1e-9
