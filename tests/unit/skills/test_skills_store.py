"""skills.json: versioned, full precision, atomic; demonstrations stored beside it, resampled,
so that they can be rejected or replayed later."""

from __future__ import annotations

import json

import numpy as np
import pytest
from dmp_synth import PICK, PLACE, T_BASE_CAM, pick_and_place

from lfd_daemon.errors import InputError
from lfd_daemon.skills import Skill, TaskModel, learn_task, load_task, save_task
from lfd_daemon.skills.store import VERSION


def _task(cycles: int = 2) -> TaskModel:
    segs = []
    for c in range(cycles):
        offset = np.array([0.02 * c, -0.03 * c, 0.01 * c])
        segs += pick_and_place(pick=PICK + offset, place=PLACE - offset, cycle=c, t0=10.0 * c,
                               T_base_cam=T_BASE_CAM)
    task, notices = learn_task(segs, T_BASE_CAM)
    assert [n.kind for n in notices] == ["skill_updated"] * (3 * cycles)
    return task


def test_round_trip_is_exact(tmp_path):
    task = _task()
    task.reset("release")
    path = tmp_path / "skills.json"
    save_task(task, path)
    back = load_task(path)

    data = json.loads(path.read_text())
    assert data["version"] == VERSION and data["frame"] == "base"
    assert data["T_base_camera"] == T_BASE_CAM.tolist()
    assert "canonical_frame" in data and data["order"] == list(task.order)
    assert back.params == task.params
    assert np.array_equal(back.T_base_cam, task.T_base_cam)
    assert back.gripper_counts == {"grasp": 2, "release": 0}
    for name, sk in task.skills.items():
        other = back.skills[name]
        assert other.variant == sk.variant and other.count == sk.count == 2
        assert np.array_equal(other.stats.A, sk.stats.A)
        assert np.array_equal(other.stats.b, sk.stats.b)
        # full precision: the written weights are the model's weights, bit for bit
        assert np.array_equal(np.array(data["skills"][name]["weights"]), sk.weights)
        assert np.array_equal(other.weights, sk.weights)
        for r, q in zip(sk.records, other.records, strict=True):
            assert r.demo == q.demo and r.duration_s == q.duration_s
            for f in ("start", "goal", "start_velocity", "goal_velocity"):
                assert np.array_equal(getattr(r, f), getattr(q, f))
        a = sk.rollout(PICK, PLACE)
        b = other.rollout(PICK, PLACE)
        assert np.array_equal(a.pos, b.pos) and np.array_equal(a.vel, b.vel)
    assert task.reproduction_rmse() == back.reproduction_rmse()


def test_demonstrations_are_stored_resampled_and_replayable(tmp_path):
    task = _task(cycles=3)
    path = tmp_path / "run" / "skills.json"
    path.parent.mkdir()
    save_task(task, path)
    files = sorted(p.name for p in (path.parent / "demos").iterdir())
    assert files == ["000.npz", "001.npz", "002.npz"]
    back = load_task(path)
    assert [d.index for d in back.demos] == [0, 1, 2]
    for d, e in zip(task.demos, back.demos, strict=True):
        assert d.cycle == e.cycle and sorted(e.segments) == ["move", "position", "reach"]
        for label, demo in d.segments.items():
            stored = e.segments[label]
            assert len(stored.t_s) == task.params.n_samples  # resampled onto the fixed grid
            assert stored.t_s[0] == 0.0
            for f in ("t_s", "pos", "vel", "acc"):
                assert np.array_equal(getattr(stored, f), getattr(demo, f))
    # replay without demonstration 1: what a later "reject this demonstration" needs
    for name, sk in back.skills.items():
        replay = Skill(name, sk.variant, back.params)
        for e in back.demos:
            if e.index != 1:
                replay.absorb(e.segments[name], e.index)
        direct = _task(cycles=3).skills[name]
        direct.reset()
        for d in task.demos:
            if d.index != 1:
                direct.absorb(d.segments[name], d.index)
        assert replay.count == 2
        assert np.array_equal(replay.weights, direct.weights)


def test_write_is_atomic(tmp_path, monkeypatch):
    task = _task(cycles=1)
    path = tmp_path / "skills.json"
    save_task(task, path)
    before = path.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demos", "skills.json"]

    def boom(*_a, **_k):
        raise RuntimeError("disk full")

    import lfd_daemon.skills.store as store

    monkeypatch.setattr(store, "task_to_dict", boom)
    with pytest.raises(RuntimeError):
        save_task(_task(cycles=2), path)
    assert path.read_bytes() == before  # the old file, whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demos", "skills.json"]
    assert not [p for p in (tmp_path / "demos").iterdir() if p.name.startswith(".")]
    assert load_task(path).skills["move"].count == 1


def test_nan_never_reaches_the_file(tmp_path):
    task = _task(cycles=1)
    task.skills["move"].records[0].start[0] = np.nan  # a bug elsewhere, not silently saved
    with pytest.raises(ValueError):
        save_task(task, tmp_path / "skills.json")
    assert not (tmp_path / "skills.json").exists()


def _corrupt(tmp_path, edit):
    path = tmp_path / "skills.json"
    save_task(_task(cycles=1), path)
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data))
    return path


def _set(keys, value):
    def edit(d):
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value
    return edit


@pytest.mark.parametrize(("edit", "fragment"), [
    (_set(["version"], 99), "version 99"),
    (_set(["frame"], "camera"), "frame 'camera'"),
    (_set(["dmp", "n_weights"], "many"), "dmp.n_weights"),
    (_set(["dmp", "n_weights"], 7.5), "not an integer"),
    (_set(["dmp", "final_phase"], 2.0), "final_phase"),
    (_set(["dmp", "bogus"], 1), "bogus"),
    (_set(["T_base_camera"], [[1, 0], [0, 1]]), "T_base_camera"),
    (_set(["skills", "move", "statistics", "A"], [[0.0]]), "move.statistics.A"),
    (_set(["skills", "move", "count"], 5), "does not match"),
    (_set(["skills", "wave"], {}), "unknown skill 'wave'"),
    (_set(["skills", "reach", "demos", 0, "goal"], [1, 2]), "reach.goal"),
    (_set(["demonstrations", 0, "file"], "../../etc/passwd"), "expected 'demos/000.npz'"),
    (lambda d: d.pop("dmp"), "KeyError"),
])
def test_malformed_files_are_input_errors(tmp_path, edit, fragment):
    path = _corrupt(tmp_path, edit)
    with pytest.raises(InputError, match="skills.json") as e:
        load_task(path)
    assert fragment in str(e.value)
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("content", [b"", b"{not json", b"[1, 2]", b"\xff\xfe\x00garbage", b"null"])
def test_unreadable_files_are_input_errors(tmp_path, content):
    path = tmp_path / "skills.json"
    path.write_bytes(content)
    with pytest.raises(InputError, match="skills"):
        load_task(path)


def test_missing_or_corrupt_demonstration_file(tmp_path):
    path = tmp_path / "skills.json"
    save_task(_task(cycles=1), path)
    demo = tmp_path / "demos" / "000.npz"
    demo.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(InputError, match="000.npz"):
        load_task(path)
    demo.unlink()
    with pytest.raises(InputError, match="000.npz"):
        load_task(path)
    with pytest.raises(InputError, match="not found"):
        load_task(tmp_path / "nope.json")


def test_learn_task_takes_the_config_section():
    from lfd_daemon.config import SkillsConfig

    cfg = SkillsConfig(n_weights=20, n_samples=120, min_samples=20)
    segs = pick_and_place(fps=25.0, T_base_cam=T_BASE_CAM)  # position: 0.49 s, 13 samples
    task, notices = learn_task(segs, T_BASE_CAM, cfg)
    assert (task.params.n_weights, task.params.n_samples, task.params.min_samples) == (20, 120, 20)
    assert task.skills["reach"].weights.shape == (20, 3)
    assert len(task.demos[0].segments["reach"].t_s) == 120
    assert [n.kind for n in notices] == ["skill_updated", "skill_updated", "skill_rejected"]
    assert "position segment" in notices[2].message and "need at least 20" in notices[2].message


def _scale(keys, factor):
    def edit(d):
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = (np.asarray(d[keys[-1]]) * factor).tolist()
    return edit


@pytest.mark.parametrize(("edit", "fragment"), [
    # each used to allocate GiB to TiB (or raise LinAlgError) in rollout/execute/process/run
    (_set(["skills", "move", "demos", 0, "duration_s"], 1e9),
     "move.duration_s = 1000000000.0: must be in (0, 120] s"),
    (_set(["dmp", "dt_s"], 1e-12), "dmp.dt_s = 1e-12: must be in [0.0001, 0.1]"),
    (_set(["dmp", "n_weights"], 10_000_000), "dmp.n_weights = 10000000: must be in [2, 1000]"),
    (_set(["dmp", "n_samples"], 100_000_000_000), "dmp.n_samples = 100000000000: must be in"),
    (_scale(["skills", "move", "statistics", "A"], 1e300), "move.statistics.A: not a sum"),
    (_scale(["skills", "move", "statistics", "b"], 1e300), "move.statistics.b: entries must be"),
    (lambda d: (_scale(["skills", "move", "statistics", "A"], 0.0)(d),
                _set(["dmp", "ridge"], 0.0)(d)), "move.statistics: singular"),
    (_set(["skills", "reach", "demos", 0, "goal"], [1e300, 0, 0]), "reach.goal = 1e+300 m"),
    (_set(["skills", "grasp", "count"], 10**12), "grasp.count = 1000000000000: must be an"),
    (_set(["segment_limits", "min_samples"], 10**9), "segment_limits.min_samples = 1000000000"),
    (_set(["T_base_camera"], [[1, 0, 0, 150.0], [0, 1, 0, 0], [0, 0, 1, 300.0], [0, 0, 0, 1]]),
     "looks like millimetres"),
])
def test_numbers_outside_their_physical_range_are_refused(tmp_path, edit, fragment):
    path = _corrupt(tmp_path, edit)
    with pytest.raises(InputError) as e:
        load_task(path)
    assert str(e.value).startswith(f"skills file {path}")
    assert fragment in str(e.value)


def test_a_save_rewrites_only_the_demonstrations_that_changed(tmp_path):
    """Saved at every release: a demonstration file already on disk with the same bytes is
    left as it is (a long session would otherwise sync every earlier one again), and a file
    whose content differs is replaced."""
    task = _task(cycles=2)
    path = tmp_path / "skills.json"
    save_task(task, path)
    demos = path.parent / "demos"
    first = demos / "000.npz"
    stamp = first.stat().st_mtime_ns, first.stat().st_ino
    (demos / "001.npz").write_bytes(b"not this demonstration")
    save_task(task, path)
    assert (first.stat().st_mtime_ns, first.stat().st_ino) == stamp
    back = load_task(path)
    for d, e in zip(task.demos, back.demos, strict=True):
        for label, seg in d.segments.items():
            assert np.array_equal(seg.pos, e.segments[label].pos)
