"""`tasks export`: the library's demonstrations as a LeRobot v2.1 dataset that Rerun 0.23.1's
own LeRobot loader reads, and as one .rrd per episode, from seeded recordings."""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq
import pytest

from lfd_daemon.cli import main
from lfd_daemon.config import load_config
from lfd_daemon.library import TaskLibrary
from lfd_daemon.messages import HandState
from lfd_daemon.skills import load_task
from lfd_daemon.teleop import TeleopMapper

SEEDS = (21, 22)
VIDEO = "observation.images.camera"


def tasks(root: Path, *argv: str) -> int:
    return main(["tasks", "--root", str(root), *argv])


@pytest.fixture(scope="module")
def exported(library_runs, tmp_path_factory):
    root = tmp_path_factory.mktemp("export") / "tasks"
    assert tasks(root, "add", "pick", *(str(library_runs[s]) for s in SEEDS)) == 0
    out = root.parent / "dataset"
    assert tasks(root, "export", "pick", "--format", "lerobot", "--out", str(out)) == 0
    return root, out


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_lerobot_layout_parquet_and_video(exported, library_runs):
    root, out = exported
    lib = TaskLibrary.read(root, "pick")
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v2.1" and info["fps"] == 15
    episodes = [json.loads(x) for x in (out / "meta" / "episodes.jsonl").read_text().splitlines()]
    lengths = [len(e.cycle.frames.t) for e in lib.entries]
    assert [e["length"] for e in episodes] == lengths and info["total_frames"] == sum(lengths)
    assert info["total_episodes"] == 2 and [e["tasks"] for e in episodes] == [["pick"]] * 2
    assert (out / "meta" / "tasks.jsonl").read_text() == '{"task_index": 0, "task": "pick"}\n'
    stats = [json.loads(x) for x in
             (out / "meta" / "episodes_stats.jsonl").read_text().splitlines()]
    assert set(stats[0]["stats"]) == set(info["features"])
    assert stats[1]["stats"]["action"]["count"] == [lengths[1]]
    assert np.array(stats[0]["stats"][VIDEO]["mean"]).shape == (3, 1, 1)

    T = load_task(library_runs[SEEDS[0]] / "skills.json").T_base_cam
    mapper = TeleopMapper(T, np.array(load_config().robot.gripper_down_quat_wxyz))
    traj = np.loadtxt(library_runs[SEEDS[0]] / "trajectory.csv", delimiter=",", skiprows=1)
    for i, n in enumerate(lengths):
        table = pq.read_table(out / "data" / "chunk-000" / f"episode_{i:06d}.parquet")
        assert table.num_rows == n
        assert table.schema.field("action").type.list_size == 4  # a fixed-size list
        frame = table.column("frame_index").to_numpy()
        assert np.array_equal(frame, np.arange(n))
        ts = table.column("timestamp").to_numpy()
        video = out / "videos" / "chunk-000" / VIDEO / f"episode_{i:06d}.mp4"
        cap = cv2.VideoCapture(str(video))
        decoded = 0
        while cap.read()[0]:
            decoded += 1
        cap.release()
        assert decoded == n
        import rerun as rr

        nanos = rr.AssetVideo(path=str(video)).read_frame_timestamps_nanos()
        assert len(nanos) == n
        assert np.max(np.abs(nanos / 1e9 - ts)) < 1e-4  # lerobot's default tolerance_s
        if i == 0:  # the actions are the teleoperation targets of the run's own states
            entry = lib.entries[0]
            rows = traj[entry.cycle.source.first_frame: entry.cycle.source.last_frame + 1]
            action = np.stack(table.column("action").to_numpy(zero_copy_only=False))
            targets = [mapper.target(HandState(k, r[0], bool(r[7]), r[1:4], r[4:7],
                                               np.zeros((21, 3)), False), k, r[0])
                       for k, r in enumerate(rows)]
            valid = [k for k, tg in enumerate(targets) if tg is not None]
            assert len(valid) > 0.9 * n
            want = np.array([targets[k].position for k in valid])
            assert np.max(np.abs(action[valid, :3] - want)) < 1e-6
            kw = table.column("keyword_index").to_numpy()
            (k_grasp,), (k_release,) = np.flatnonzero(kw == 0), np.flatnonzero(kw == 1)
            t = rows[:, 0]
            for k, word in ((k_grasp, "grasp"), (k_release, "release")):
                assert abs(t[k] - entry.cycle.spans[word][0]) <= 0.5 / 15 + 1e-9
            closed = (np.arange(n) >= k_grasp) & (np.arange(n) < k_release)
            assert np.all(action[closed, 3] == 0.0) and np.all(action[~closed, 3] > 0.0)
            seg = table.column("segment_index").to_numpy()
            assert {0, 1, 2} <= set(seg.tolist()) <= {-1, 0, 1, 2}
            for label, code in (("reach", 0), ("move", 1), ("position", 2)):
                lo, hi = entry.cycle.spans[label]
                assert np.all(seg[(t >= lo) & (t < hi)] == code)


def test_rerun_lerobot_loader_reads_the_dataset(exported, tmp_path):
    import rerun.dataframe as rdf

    _, out = exported
    rrd = tmp_path / "dataset.rrd"
    exe = Path(sys.executable).with_name("rerun")
    subprocess.run([str(exe), str(out), "--save", str(rrd), "--bind", "127.0.0.1", "--port",
                    str(free_port())], check=True, timeout=120, capture_output=True)
    archive = rdf.load_archive(str(rrd))
    assert archive.num_recordings() == 2
    lengths = [json.loads(x)["length"] for x in
               (out / "meta" / "episodes.jsonl").read_text().splitlines()]
    for rec in archive.all_recordings():
        i = int(rec.recording_id().removeprefix("episode_"))
        paths = {c.entity_path for c in rec.schema().component_columns()}
        assert {"/action", "/observation.state", f"/{VIDEO}"} <= paths
        table = rec.view(index="frame_index", contents="/**").select().read_all()
        assert table.num_rows == lengths[i]
        stamps = table.column(f"/{VIDEO}:VideoTimestamp").to_pylist()
        assert sum(s is not None for s in stamps) == lengths[i]


def test_rerun_format_one_rrd_per_episode_and_bad_input(exported, tmp_path, capsys):
    import rerun.dataframe as rdf

    root, dataset = exported
    out = tmp_path / "rrds"
    assert tasks(root, "export", "pick", "--format", "rerun", "--out", str(out)) == 0
    files = sorted(out.iterdir())
    assert [f.name for f in files] == ["episode_000000.rrd", "episode_000001.rrd"]
    lengths = [len(e.cycle.frames.t) for e in TaskLibrary.read(root, "pick").entries]
    for f, n in zip(files, lengths, strict=True):
        rec = rdf.load_recording(str(f))
        table = rec.view(index="frame_index", contents="/**").select().read_all()
        assert table.num_rows == n
        assert {"/camera", "/action/x", "/state/vz", "/segment"} <= {
            c.entity_path for c in rec.schema().component_columns()}
    capsys.readouterr()
    before = sorted(p.name for p in tmp_path.iterdir())
    assert tasks(root, "export", "pick", "--format", "rerun", "--out", str(out)) == 2
    assert "exists" in capsys.readouterr().err
    assert tasks(root, "export", "nothing", "--format", "lerobot",
                 "--out", str(tmp_path / "x")) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_export_without_the_source_recording_is_one_line_and_writes_nothing(
        library_runs, tmp_path, capsys):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(library_runs[SEEDS[0]], run)
    summary = json.loads((run / "summary.json").read_text())
    summary["source"] = str(tmp_path / "gone.db3")
    (run / "summary.json").write_text(json.dumps(summary))
    root = tmp_path / "tasks"
    assert tasks(root, "add", "pick", str(run)) == 0
    capsys.readouterr()
    before = sorted(p.name for p in tmp_path.iterdir())
    for fmt in ("lerobot", "rerun"):
        assert tasks(root, "export", "pick", "--format", fmt, "--out",
                     str(tmp_path / "out")) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "gone.db3" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.parametrize(("fmt", "fails"), [("lerobot", "video"), ("lerobot", "parquet"),
                                            ("rerun", "video")])
def test_export_on_a_full_disk_is_one_line_naming_the_final_file(exported, tiny_disk, capsys,
                                                                  fmt, fails):
    """ffmpeg's failure was exit 2 ("bad input") naming the hidden staging path, and pyarrow's
    named no file."""
    root, done = exported
    room = 24 * 1024  # the first video (~270 kB) does not fit
    if fails == "parquet":  # the first video fits, its table (~8 kB) does not
        video = done / "videos" / "chunk-000" / VIDEO / "episode_000000.mp4"
        room = -(-video.stat().st_size // 4096) * 4096 + 4096
    (tiny_disk / "ballast").unlink()
    (tiny_disk / "ballast").write_bytes(bytes(shutil.disk_usage(tiny_disk).free - room))
    out = tiny_disk / "dataset"
    capsys.readouterr()
    assert tasks(root, "export", "pick", "--format", fmt, "--out", str(out)) == 1
    (line,) = capsys.readouterr().err.splitlines()
    where = {"video": "/" if fmt == "rerun" else "/videos/", "parquet": "/data/"}[fails]
    assert line.startswith(f"lfd-daemon: error: {out}{where}"), line
    assert ".partial" not in line and "(errno 28 ENOSPC)" in line, line
    assert sorted(p.name for p in tiny_disk.iterdir()) == ["ballast"]
