"""Motion fusion on seeded two-cycle synthetic recordings (issue 10, item 4).

Each keyword of the transcript is deleted in turn (the word the audio would have missed);
the run must still give all ten segments in order, the missing boundary within 0.2 s of the
truth and marked `source: motion`. A false "release" said during the move is flagged and
does not split the cycle. The thresholds of `segmentation/fusion.py` were chosen on seed 4
(the shared "two" recording); these are other seeds (evaluation).

One case goes through `process` end to end; the others feed the same run's tracked states
and the edited keyword list through the `TaskLearner` the Session drives (MediaPipe runs once
per recording).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.config import load_config
from lfd_daemon.messages import HandState, NoticeKind, VoiceEvent
from lfd_daemon.session.learn import TaskLearner
from lfd_daemon.session.runfiles import read_trajectory

from .rrd_read import values

ORDER = ["reach", "grasp", "move", "position", "release"] * 2
PHOTO = "11k_f_dorsal_open.jpg"
EVAL_SEEDS = (41, 42, 43, 44, 45, 46, 47, 48)
LIMIT_S = 0.2


class _NoLog:
    def log_segment(self, seg) -> None: ...

    def log_skills(self, *a) -> None: ...

    def log_notice(self, n) -> None: ...


def _record(shared: Path, tmp: Path, seed: int) -> Path:
    rec = tmp / f"s{seed}.db3"
    assert main(["synth", "--photo", str(shared / "photos" / PHOTO), "--out", str(rec),
                 "--seed", str(seed), "--cycles", "2"]) == 0
    return rec


def _transcript(rec: Path) -> list[tuple[float, str]]:
    lines = rec.with_suffix(".transcript.csv").read_text().splitlines()[1:]
    return [(float(t), w) for t, w in (ln.split(",") for ln in lines)]


def _keywords(rec: Path) -> list[dict]:
    return [s for s in json.loads(rec.with_suffix(".truth.json").read_text())["segments"]
            if "t" in s]


def _without(rows: list[tuple[float, str]], *ts: float) -> list[tuple[float, str]]:
    out = [r for r in rows if all(abs(r[0] - t) > 1e-3 for t in ts)]
    assert len(out) == len(rows) - len(ts)
    return out


def _learn(run: Path, events: list[tuple[float, str]], out: Path,
           fusion: str = "motion") -> tuple[list[dict], TaskLearner]:
    """The Session's learner on the run's tracked states and these keyword onsets (a word's
    event reaches it 0.4 s after its onset, as a transcript's do)."""
    out.mkdir()
    cfg = load_config()
    cfg = dataclasses.replace(cfg, voice=dataclasses.replace(cfg.voice, fusion=fusion))
    learner = TaskLearner(cfg, out, _NoLog(), np.asarray(cfg.calibration.T_base_camera))
    evs = [VoiceEvent(w, t, t + 0.4, t, 1.0, "transcript") for t, w in events
           if w in ("grasp", "release")]
    for row in read_trajectory(run / "trajectory.csv"):
        while evs and evs[0].t_end <= row[0]:
            learner.on_voice(evs.pop(0))
        learner.on_state(HandState(0, float(row[0]), bool(row[7]), row[1:4], row[4:7],
                                   np.zeros((21, 3)), False))
    for ev in evs:
        learner.on_voice(ev)
    learner.finish()
    return json.loads((out / "segments.json").read_text()), learner


def _recovered(segs: list[dict], *kws: dict) -> float | None:
    """Largest error (s) of the motion-completed boundaries for the deleted keywords `kws`,
    or None when the run is not the ten segments in order with exactly those completed from
    motion."""
    if [s["label"] for s in segs] != ORDER or [s["cycle"] for s in segs] != [0] * 5 + [1] * 5:
        return None
    motion = [s for s in segs if s.get("source") == "motion"]
    if [(s["label"], s["cycle"]) for s in motion] != [(k["label"], k["cycle"]) for k in kws]:
        return None
    return max(abs(s["t"] - k["t"]) for s, k in zip(motion, kws, strict=True))


def _sweep(shared: Path, tmp: Path, seeds: tuple[int, ...]
           ) -> tuple[list[float | None], list[float | None]]:
    """Errors with each keyword deleted in turn, and with the first release and the second
    grasp deleted together."""
    errors, pairs = [], []
    for seed in seeds:
        rec = _record(shared, tmp, seed)
        run = tmp / f"run{seed}"
        words, kws = _transcript(rec), _keywords(rec)
        assert main(["process", "--source", str(rec), "--voice",
                     str(rec.with_suffix(".transcript.csv")), "--out", str(run)]) == 0
        for i, kw in enumerate(kws):
            segs, _ = _learn(run, _without(words, kw["t"]), tmp / f"l{seed}_{i}")
            errors.append(_recovered(segs, kw))
        segs, _ = _learn(run, _without(words, kws[1]["t"], kws[2]["t"]), tmp / f"p{seed}")
        pairs.append(_recovered(segs, kws[1], kws[2]))
    return errors, pairs


@pytest.fixture(scope="module")
def recording(shared, tmp_path_factory) -> Path:
    return _record(shared, tmp_path_factory.mktemp("fusion"), EVAL_SEEDS[0])


@pytest.fixture(scope="module")
def deleted_grasp_run(recording, tmp_path_factory) -> Path:
    """`process` with the first grasp deleted from the transcript."""
    tmp = tmp_path_factory.mktemp("fusion_run")
    voice = tmp / "voice.csv"
    rows = _without(_transcript(recording), _keywords(recording)[0]["t"])
    voice.write_text("t,word\n" + "".join(f"{t:.4f},{w}\n" for t, w in rows))
    out, cfg = tmp / "run", tmp / "fusion.toml"
    cfg.write_text('[voice]\nfusion = "motion"\n')
    assert main(["process", "--source", str(recording), "--voice", str(voice),
                 "--config", str(cfg), "--out", str(out)]) == 0
    return out


def test_process_completes_a_missing_grasp_from_the_motion(recording, deleted_grasp_run,
                                                           figures):
    segs = json.loads((deleted_grasp_run / "segments.json").read_text())
    err = _recovered(segs, _keywords(recording)[0])
    assert err is not None, segs
    figures.record("fusion: process, grasp deleted, boundary error", err, "s", f"<= {LIMIT_S}")
    assert err <= LIMIT_S
    notices = json.loads((deleted_grasp_run / "summary.json").read_text())["notices"]
    assert notices.get("motion_completed") == 1
    assert "release_without_grasp" not in notices


def test_each_deleted_keyword_is_completed(recording, deleted_grasp_run, tmp_path, figures):
    words = _transcript(recording)
    errors = [_recovered(_learn(deleted_grasp_run, _without(words, kw["t"]),
                                tmp_path / str(i))[0], kw)
              for i, kw in enumerate(_keywords(recording))]
    assert len(errors) == 4
    assert all(e is not None for e in errors), errors
    figures.record("fusion: seed 41, each keyword deleted, worst error", max(errors), "s",
                   f"<= {LIMIT_S}")
    assert max(errors) <= LIMIT_S


def test_a_release_and_the_next_grasp_both_deleted_are_completed(recording, deleted_grasp_run,
                                                                  tmp_path, figures):
    kws = _keywords(recording)
    segs, _ = _learn(deleted_grasp_run, _without(_transcript(recording), kws[1]["t"],
                                                 kws[2]["t"]), tmp_path / "l")
    err = _recovered(segs, kws[1], kws[2])
    assert err is not None, segs
    figures.record("fusion: seed 41, release 0 and grasp 1 deleted, worst error", err, "s",
                   f"<= {LIMIT_S}")
    assert err <= LIMIT_S


def test_process_tells_the_teacher_of_a_cycle_not_heard(recording, tmp_path):
    """Both words of the first cycle deleted: `process` learns only the second cycle, and
    says so in its summary, in the viewer's voice log and in its status panel."""
    kws = _keywords(recording)
    voice = tmp_path / "voice.csv"
    rows = _without(_transcript(recording), kws[0]["t"], kws[1]["t"])
    voice.write_text("t,word\n" + "".join(f"{t:.4f},{w}\n" for t, w in rows))
    out, cfg = tmp_path / "run", tmp_path / "fusion.toml"
    cfg.write_text('[voice]\nfusion = "motion"\n')
    assert main(["process", "--source", str(recording), "--voice", str(voice),
                 "--config", str(cfg), "--out", str(out)]) == 0
    segs = json.loads((out / "segments.json").read_text())
    assert [s["label"] for s in segs] == ORDER[1:5]
    assert json.loads((out / "summary.json").read_text())["notices"]["unheard_cycle"] == 1
    _, words = values(out / "run.rrd", "/voice/words", "Text")
    assert any(w.startswith("unheard_cycle: ") and "say grasp and release again" in w
               for w in words), words
    _, text = values(out / "run.rrd", "/status", "Text")
    assert "**cycles not heard: 1**" in text[-1]


@pytest.fixture(scope="module")
def pinching(shared, tmp_path_factory) -> Path:
    """A recording whose hand closes at each grasp and opens after each release."""
    tmp = tmp_path_factory.mktemp("pinch")
    rec = tmp / "p45.db3"
    assert main(["synth", "--photo", str(shared / "photos" / PHOTO), "--out", str(rec),
                 "--seed", "45", "--cycles", "2", "--pinch"]) == 0
    return rec


def _unheard(rec: Path, cycles: tuple[int, ...], out: Path) -> tuple[float | None, dict]:
    """`process` with both words of these cycles deleted (all of them: `--voice none`): the
    error of the boundaries placed (None unless all ten segments come with exactly those from
    the motion), and the summary's notices."""
    kws = _keywords(rec)
    gone = [k for k in kws if k["cycle"] in cycles]
    out.mkdir()
    voice = out / "voice.csv"
    rows = _without(_transcript(rec), *(k["t"] for k in gone))
    voice.write_text("t,word\n" + "".join(f"{t:.4f},{w}\n" for t, w in rows))
    assert main(["process", "--source", str(rec), "--voice",
                 str(voice) if rows else "none", "--out", str(out / "run")]) == 0
    segs = json.loads((out / "run" / "segments.json").read_text())
    return _recovered(segs, *gone), json.loads((out / "run" / "summary.json").read_text())[
        "notices"]


@pytest.mark.parametrize("cycle", [0, 1])
def test_process_places_a_cycle_not_heard_where_the_hand_closed(pinching, tmp_path, figures,
                                                                cycle):
    """Both words of one cycle deleted from a pinching hand's recording: `process` still
    learns both cycles, the unheard one's boundaries from the motion and the aperture."""
    err, notices = _unheard(pinching, (cycle,), tmp_path / "c")
    assert err is not None
    figures.record(f"fusion: pinching hand, seed 45, cycle {cycle}'s words deleted, worst "
                   f"error", err, "s", f"<= {LIMIT_S}")
    assert err <= LIMIT_S
    assert notices.get("motion_completed") == 2 and "unheard_cycle" not in notices


def test_process_with_no_word_heard_places_both_cycles_where_the_hand_closed(
        pinching, recording, tmp_path, figures):
    """`--voice none` (as a muted microphone): the pinching hand's two cycles are learned
    from the motion, each word placed and told; the open hand's motion is only reported."""
    err, notices = _unheard(pinching, (0, 1), tmp_path / "p")
    assert err is not None
    figures.record("fusion: pinching hand, seed 45, no word heard, worst error", err, "s",
                   f"<= {LIMIT_S}")
    assert err <= LIMIT_S
    assert notices.get("motion_completed") == 4 and "unheard_cycle" not in notices
    skills = json.loads((tmp_path / "p" / "run" / "skills.json").read_text())
    assert {"reach", "move", "position"} <= set(skills["skills"])
    err, notices = _unheard(recording, (0, 1), tmp_path / "o")
    assert err is None and notices.get("unheard_cycle") == 1
    assert json.loads((tmp_path / "o" / "run" / "segments.json").read_text()) == []


def test_process_with_no_word_heard_learns_a_single_cycle_the_hand_shows(shared, tmp_path,
                                                                         figures):
    """One cycle shows only the pick and the place: too few slow-downs for the speed alone,
    but the hand's closing and opening place it."""
    rec = tmp_path / "p45.db3"
    assert main(["synth", "--photo", str(shared / "photos" / PHOTO), "--out", str(rec),
                 "--seed", "45", "--cycles", "1", "--pinch", "--no-audio"]) == 0
    assert main(["process", "--source", str(rec), "--voice", "none", "--out",
                 str(tmp_path / "run")]) == 0
    segs = json.loads((tmp_path / "run" / "segments.json").read_text())
    assert [s["label"] for s in segs] == ORDER[:5]
    placed = [s for s in segs if "t" in s]
    assert {s.get("source") for s in placed} == {"motion"}
    err = max(abs(s["t"] - k["t"]) for s, k in zip(placed, _keywords(rec), strict=True))
    figures.record("fusion: pinching hand, seed 45, one cycle, no word heard, worst error",
                   err, "s", f"<= {LIMIT_S}")
    assert err <= LIMIT_S


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_sweep_of_pinching_seeds_with_a_cycle_not_heard(shared, tmp_path, figures):
    """The same on other seeds and photos: each cycle's two words deleted in turn, and all
    four."""
    errors = []
    for seed, photo in ((46, PHOTO), (47, "11k_m_palmar_open.jpg"),
                        (48, "11k_f_palmar_open.jpg")):
        rec = tmp_path / f"p{seed}.db3"
        assert main(["synth", "--photo", str(shared / "photos" / photo), "--out", str(rec),
                     "--seed", str(seed), "--cycles", "2", "--pinch"]) == 0
        errors += [_unheard(rec, c, tmp_path / f"c{seed}_{len(c)}{c[0]}")[0]
                   for c in ((0,), (1,), (0, 1))]
    ok = sum(e is not None and e <= LIMIT_S for e in errors)
    figures.record("fusion: pinching hand, a cycle's or all words deleted, placed within 0.2 s",
                   ok / len(errors), "", f">= 0.95 of {len(errors)}")
    assert ok >= 0.95 * len(errors), errors


@pytest.mark.parametrize("cycle", [0, 1])
def test_a_cycle_with_both_words_deleted_is_reported_not_learned(recording, deleted_grasp_run,
                                                                 tmp_path, cycle):
    """Neither word of one cycle: the other cycle's five segments (the first's reach would
    hold the whole unheard cycle, so it is not learned), and a notice that says so."""
    kws = _keywords(recording)
    segs, learner = _learn(deleted_grasp_run, _without(_transcript(recording),
                                                       kws[2 * cycle]["t"],
                                                       kws[2 * cycle + 1]["t"]), tmp_path / "l")
    assert [s["label"] for s in segs] == (ORDER[:5] if cycle else ORDER[1:5])
    heard = [k["t"] for k in kws[2 - 2 * cycle: 4 - 2 * cycle]]
    assert [s["t"] for s in segs if "t" in s] == pytest.approx(heard, abs=1e-3)
    unheard = [n for n in learner.notices if n.kind == NoticeKind.UNHEARD_CYCLE]
    assert len(unheard) == 1 and "say grasp and release again" in unheard[0].message


def test_false_release_during_the_move_is_flagged_and_does_not_split(
        recording, deleted_grasp_run, tmp_path):
    kws = _keywords(recording)
    phases = json.loads(recording.with_suffix(".truth.json").read_text())["phases"]
    move = next(p for p in phases if p["label"] == "move" and p["cycle"] == 0)  # as designed
    t_false = 0.5 * (move["t_start"] + move["t_end"])
    words = sorted([*_transcript(recording), (t_false, "release")])
    segs, learner = _learn(deleted_grasp_run, words, tmp_path / "l")
    assert [s["label"] for s in segs] == ORDER
    assert all("source" not in s and "flagged" not in s for s in segs)
    releases = [s["t"] for s in segs if s["label"] == "release"]
    assert releases == pytest.approx([k["t"] for k in kws if k["label"] == "release"], abs=1e-3)
    far = [n for n in learner.notices if n.kind == NoticeKind.FAR_FROM_MOTION]
    assert far and all(n.t == pytest.approx(t_false) for n in far)


def test_fusion_off_keeps_voice_only(recording, deleted_grasp_run, tmp_path):
    """The same deleted grasp without fusion: the first cycle is lost (what fusion prevents)."""
    kws = _keywords(recording)
    segs, learner = _learn(deleted_grasp_run, _without(_transcript(recording), kws[0]["t"]),
                           tmp_path / "off", fusion="off")
    assert [s["label"] for s in segs] == ORDER[5:]
    assert any(n.kind == NoticeKind.RELEASE_WITHOUT_GRASP for n in learner.notices)


@pytest.mark.slow
@pytest.mark.timeout(1800)  # a synth and a process per seed, about 1.5 min each
def test_sweep_of_seeds_and_deleted_keywords(shared, tmp_path, figures):
    errors, pairs = _sweep(shared, tmp_path, EVAL_SEEDS)
    ok = sum(e is not None and e <= LIMIT_S for e in errors)
    figures.record("fusion: cases recovered within 0.2 s", ok / len(errors), "",
                   f">= 0.95 of {len(errors)}")
    both = sum(e is not None and e <= LIMIT_S for e in pairs)
    figures.record("fusion: a release and the next grasp deleted, recovered within 0.2 s",
                   both / len(pairs), "", f">= 0.95 of {len(pairs)}")
    assert ok >= 0.95 * len(errors), errors
    assert both >= 0.95 * len(pairs), pairs
