"""Synthetic recordings shared by the integration tests of one session (MediaPipe is the
expensive part: each recording is made and processed once)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.skills import learn_task, save_task

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "unit" / "skills"))
from dmp_synth import pick_and_place  # noqa: E402

# the run helpers' asserts (run files checked) report their values as a test's own do
pytest.register_assert_rewrite(f"{__package__}.daemon_run")

SYNTHETIC = {  # name: photo, seed, cycles
    "one": ("11k_f_dorsal_open.jpg", 3, 1),
    "two": ("11k_m_palmar_open.jpg", 4, 2),
}


@pytest.fixture(scope="session")
def synthetic(shared, tmp_path_factory) -> dict[str, Path]:
    """`.db3` recordings made by `lfd-daemon synth`, with their sidecars."""
    out = {}
    for name, (photo, seed, cycles) in SYNTHETIC.items():
        path = tmp_path_factory.mktemp(f"syn_{name}") / f"{name}.db3"
        rc = main(["synth", "--photo", str(shared / "photos" / photo), "--out", str(path),
                   "--seed", str(seed), "--cycles", str(cycles)])
        assert rc == 0
        out[name] = path
    return out


@pytest.fixture(scope="session")
def synthetic_runs(synthetic, tmp_path_factory) -> dict[tuple[str, str], Path]:
    """Each recording processed with its transcript and with its own audio (pocketsphinx)."""
    runs = {}
    for name, rec in synthetic.items():
        for voice, argv in (("transcript", ["--voice", str(rec.with_suffix(".transcript.csv"))]),
                            ("audio", [])):
            out = tmp_path_factory.mktemp(f"run_{name}_{voice}")
            assert main(["process", "--source", str(rec), *argv, "--out", str(out)]) == 0
            runs[name, voice] = out
    return runs


RGBD = ["hrt1_task_1", "hrt1_task_2", "hrt1_task_3"]
RGBD_INTRINSICS = "554.25,554.25,320.5,240.5"  # nominal, from shared/data/README.md
DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="session")
def rgbd_runs(shared, tmp_path_factory) -> dict[str, Path]:
    """The real RGB-D demonstrations processed once (--max-depth 1.6, as the hand is 1.1-1.2 m
    away), with the transcripts written for them (tests/data/README.md)."""
    runs = {}
    for task in RGBD:
        out = tmp_path_factory.mktemp(task)
        rc = main(["process", "--source", f"images:{shared / 'rgbd' / task}", "--fps", "10",
                   "--intrinsics", RGBD_INTRINSICS, "--max-depth", "1.6",
                   "--voice", str(DATA / f"{task}.transcript.csv"), "--out", str(out)])
        assert rc == 0
        runs[task] = out
    return runs


LIBRARY_SEEDS = (21, 22, 23, 25)  # one cycle each; 25 is the held-out fourth
LIBRARY_TAUGHT = LIBRARY_SEEDS[:3]


@pytest.fixture(scope="session")
def library_teaching(shared, tmp_path_factory) -> tuple[dict[int, Path], Path]:
    """Four seeded recordings of the same pick-and-place task, each `process`ed once with its
    transcript, the three taught ones with `--task pick --motion pickpath` into one library
    root (three sessions teaching it): the runs and that root."""
    runs = {}
    photo = shared / "photos" / "11k_f_dorsal_open.jpg"
    root = tmp_path_factory.mktemp("lib_taught")
    for seed in LIBRARY_SEEDS:
        rec = tmp_path_factory.mktemp(f"lib_rec_{seed}") / f"s{seed}.db3"
        assert main(["synth", "--photo", str(photo), "--out", str(rec), "--seed", str(seed),
                     "--cycles", "1"]) == 0
        out = tmp_path_factory.mktemp(f"lib_run_{seed}")
        teach = ["--task", "pick", "--motion", "pickpath", "--task-root", str(root)] \
            if seed in LIBRARY_TAUGHT else []
        assert main(["process", "--source", str(rec), "--voice",
                     str(rec.with_suffix(".transcript.csv")), "--out", str(out), *teach]) == 0
        runs[seed] = out
    return runs, root


@pytest.fixture(scope="session")
def library_runs(library_teaching) -> dict[int, Path]:
    """The run directories of `library_teaching` (what `tasks add` teaches from)."""
    return library_teaching[0]


@pytest.fixture(scope="session")
def skills(tmp_path_factory) -> Path:
    """A task learned from a synthetic demonstration at another pick and place than the
    tests execute it at (test_rollout_cli has a skills file of its own)."""
    segs = pick_and_place(np.array([0.3, 0.0, 0.35]), np.array([0.45, -0.15, 0.02]),
                          np.array([0.5, 0.2, 0.02]))
    task, _ = learn_task(segs, np.eye(4))
    path = tmp_path_factory.mktemp("skills") / "skills.json"
    save_task(task, path)
    return path


@pytest.fixture
def tiny_disk(tmp_path):
    """A 2 MB tmpfs with 256 kB free (root only; skipped with the reason otherwise)."""
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a 2 MB tmpfs needs root and mount(8)")
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:  # the demo's run takes ~1.8 MB; leave it 256 kB so it surely runs out mid-way
        (mnt / "ballast").write_bytes(bytes(2048 * 1024 - 256 * 1024))
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=True)
