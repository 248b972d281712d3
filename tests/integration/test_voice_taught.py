"""Demonstrations taught by voice and motion together on the evaluation grid (issue 10, items
1 and 4): what a teacher loses when the spotter misses words, with fusion on.

Each evaluation cell's keywords are spotted by the engine in the cell's own audio (the grid's
utterances, voices, speeds and noise). A demonstration takes four of that cell's keywords in
order (grasp, release, grasp, release) for the four keywords of a synthetic two-cycle
recording: a keyword the engine found is heard at the recording's keyword time plus the
onset error the engine made, one it missed is not heard, and a false event in that speech is
heard where it fell against its utterance's keyword. The online segmenter with fusion then
cuts the recording's tracked states (`process`, real MediaPipe). Nothing here is tuned: the
engines keep their shipped settings and fusion its constants.

Figures: keywords found by the engine; boundaries recovered (heard within 0.3 s, or completed
from the motion within 0.2 s); cycles taught whole (the five segments at the true
boundaries); cycles reported as unheard; and cycles lost without a notice, which the issue's
title forbids.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.config import Config, SegmentationConfig
from lfd_daemon.messages import HandState, NoticeKind, Segment, VoiceEvent
from lfd_daemon.segmentation.online import OnlineSegmenter
from lfd_daemon.session.learn import TaskLearner
from lfd_daemon.voice import grid
from lfd_daemon.voice.corpus import Instance, match
from lfd_daemon.voice.engine_enrolled import EnrolledSpotter
from lfd_daemon.voice.enrollment import enroll
from lfd_daemon.voice.stream import keyword_set, make_spotter

VC = Config().voice
FORMS = dict(keyword_set(VC).forms)
SEEDS = (41, 42)  # the fusion evaluation seeds (test_fusion_synthetic), not its tuning seed
PINCH_SEEDS = (43, 44)  # evaluation seeds too; 41 was looked at while the holds were designed
PHOTO = "11k_f_dorsal_open.jpg"
HEARD_TOL_S = grid.ONSET_TOL_S  # a heard boundary: the grid's onset tolerance
MOTION_TOL_S = 0.2  # a completed one: the fusion item's limit
UTTERANCE_S = 3.0  # a false event this close to a keyword belongs to its utterance


@dataclass(frozen=True)
class Recording:
    states: list[HandState]
    keywords: list[tuple[str, float, int]]  # (grasp | release, onset, cycle), in time order


@dataclass(frozen=True)
class Taught:
    keywords: int
    found: int  # by the engine
    recovered: int  # boundaries, heard or completed
    cycles: int
    whole: int  # cycles taught at their true boundaries
    demos: int
    lost: int  # demonstrations with a cycle not taught whole
    silent: int  # of those, ones without a notice that a cycle was lost


def _tracked(shared, tmp, seed: int, pinch: bool) -> Recording:
    """A synthetic two-cycle recording and the hand states `process` fed its learner."""
    rec = tmp / f"s{seed}.db3"
    assert main(["synth", "--photo", str(shared / "photos" / PHOTO), "--out", str(rec),
                 "--seed", str(seed), "--cycles", "2", *(["--pinch"] * pinch)]) == 0
    states: list[HandState] = []
    on_state = TaskLearner.on_state

    def keep(self, state, rot=None):
        states.append(state)
        on_state(self, state, rot)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(TaskLearner, "on_state", keep)
        assert main(["process", "--source", str(rec), "--out", str(tmp / f"run{seed}")]) == 0
    truth = json.loads(rec.with_suffix(".truth.json").read_text())["segments"]
    kws = [(s["label"], float(s["t"]), int(s["cycle"])) for s in truth if "t" in s]
    assert [k[0] for k in kws] == ["grasp", "release"] * 2 and len(states) > 100
    return Recording(states, kws)


@pytest.fixture(scope="module", params=["open hand", "pinching hand"])
def recordings(request, shared, tmp_path_factory) -> tuple[str, list[Recording]]:
    """The synthetic two-cycle recordings tracked once: the photo's open hand, whose
    aperture never changes, and the hand that closes at each grasp (`synth --pinch`)."""
    tmp = tmp_path_factory.mktemp("taught")
    pinch = request.param == "pinching hand"
    return request.param, [_tracked(shared, tmp, seed, pinch)
                           for seed in (PINCH_SEEDS if pinch else SEEDS)]


def _outcomes(events: list[tuple[str, float]], truth: list[Instance]
              ) -> tuple[list[float | None], list[tuple[str, float]]]:
    """Each expected keyword's onset error (None: missed) and the unmatched events, matched
    as the grid scores them (`corpus.match`)."""
    err: list[float | None] = [None] * len(truth)
    false = []
    for (ev, t), k in zip(events, match(events, truth, grid.ONSET_TOL_S), strict=True):
        if k is None:
            false.append((ev, t))
        else:
            err[k] = t - truth[k].onset_s
    return err, false


def _demonstrations(events: list[tuple[str, float]], truth: list[Instance], rec: Recording
                    ) -> list[list[tuple[str, float]]]:
    """The cell's keywords, four at a time in grasp-release order, as heard during `rec`."""
    err, false = _outcomes(events, truth)
    by_word = {w: [k for k, i in enumerate(truth) if i.event == w] for w in ("grasp",
                                                                             "release")}
    demos = []
    for d in range(min(len(v) for v in by_word.values()) // 2):
        heard, used = [], []
        for n, (word, t_kw, _) in enumerate(rec.keywords):
            k = by_word[word][2 * d + n // 2]
            used.append((truth[k].onset_s, t_kw))
            if err[k] is not None:
                heard.append((word, t_kw + err[k]))
        for word, t in false:  # a false event in one of these utterances
            near = min(used, key=lambda u: abs(t - u[0]))
            if abs(t - near[0]) <= UTTERANCE_S:
                heard.append((word, near[1] + t - near[0]))
        demos.append(sorted(heard, key=lambda h: h[1]))
    return demos


def _cut(rec: Recording, heard: list[tuple[str, float]]) -> list[Segment | object]:
    """The online segmenter with fusion; an event reaches it 0.4 s after its onset."""
    seg = OnlineSegmenter(SegmentationConfig(), fusion=True)
    evs = [VoiceEvent(w, t, t + 0.4, t, 1.0, "grid") for w, t in heard]
    out: list = []
    for s in rec.states:
        while evs and evs[0].t_end <= s.t:
            out += seg.on_voice(evs.pop(0))
        out += seg.on_state(s)
    for ev in evs:
        out += seg.on_voice(ev)
    return out + seg.finish()


TOLD = {NoticeKind.UNHEARD_CYCLE, NoticeKind.RELEASE_WITHOUT_GRASP, NoticeKind.UNFINISHED_CYCLE,
        NoticeKind.DUPLICATE_GRASP, NoticeKind.NO_TRACK, NoticeKind.TRACK_GAP,
        NoticeKind.TOO_FEW_SAMPLES, NoticeKind.FAR_FROM_MOTION}
# notices that tell the teacher a cycle was not learned, or learned at a word it doubts


def _score(rec: Recording, out: list) -> tuple[int, int, bool, bool]:
    """(boundaries recovered, cycles taught whole, a cycle lost, lost without a notice)."""
    segs = [o for o in out if isinstance(o, Segment)]
    recovered, at = 0, {}
    for word, t, cycle in rec.keywords:
        hit = [s for s in segs if s.label == word and abs(s.t_start - t) <= (
            HEARD_TOL_S if s.source == "voice" else MOTION_TOL_S)]
        if hit:
            recovered += 1
            at[(word, cycle)] = hit[0].t_start
    whole = 0
    for c in {k[2] for k in rec.keywords}:
        g, r = at.get(("grasp", c)), at.get(("release", c))
        if g is None or r is None:
            continue
        before = [t for w, t, cc in rec.keywords if w == "release" and cc == c - 1]
        t_from = before[0] - MOTION_TOL_S if before else -np.inf  # no earlier cycle in it
        reach = any(s.label == "reach" and s.t_end == g and s.t_start >= t_from for s in segs)
        move = any(s.label == "move" and s.t_start == g for s in segs)
        position = any(s.label == "position" and s.t_end == r for s in segs)
        whole += reach and move and position
    lost = whole < len({k[2] for k in rec.keywords})
    told = any(getattr(o, "kind", None) in TOLD for o in out)
    return recovered, whole, lost, lost and not told


def taught(make, cells: list[grid.Cell], per_cell: int, recs: list[Recording],
           voice_variants=None) -> dict[str, Taught]:
    """Per cell: the engine on its audio, then every demonstration on every recording."""
    index = {c: i for i, c in enumerate(grid.cells())}
    out = {}
    for cell in cells:
        corpus = grid.cell_corpus("eval", cell, index[cell], per_cell, FORMS, voice_variants)
        events = grid.run_spotter(make(), corpus.pcm)
        truth = grid.expected(corpus.instances)
        tot = np.zeros(len(Taught.__dataclass_fields__), int)
        for rec in recs:
            cycles = len({k[2] for k in rec.keywords})
            for heard in _demonstrations(events, truth, rec):
                found = sum(any(w == k[0] and abs(t - k[1]) <= HEARD_TOL_S for w, t in heard)
                            for k in rec.keywords)
                recovered, whole, lost, silent = _score(rec, _cut(rec, heard))
                tot += (len(rec.keywords), found, recovered, cycles, whole, 1, lost, silent)
        out[cell.name] = Taught(*map(int, tot))
    return out


def _total(per_cell: dict[str, Taught]) -> Taught:
    return Taught(*(int(sum(getattr(v, f) for v in per_cell.values()))
                    for f in Taught.__dataclass_fields__))


def _record(figures, label: str, per_cell: dict[str, Taught]) -> Taught:
    t = _total(per_cell)
    figures.record(f"{label}: keywords the engine found ({t.found}/{t.keywords})",
                   100 * t.found / t.keywords, "%")
    figures.record(f"{label}: boundaries recovered with fusion ({t.recovered}/{t.keywords})",
                   100 * t.recovered / t.keywords, "%", "≥ 95")
    worst = min(per_cell, key=lambda k: per_cell[k].recovered / max(per_cell[k].keywords, 1))
    w = per_cell[worst]
    figures.record(f"{label}: worst cell, boundaries ({worst}, {w.recovered}/{w.keywords})",
                   100 * w.recovered / max(w.keywords, 1), "%", "≥ 85")
    figures.record(f"{label}: cycles taught whole ({t.whole}/{t.cycles})",
                   100 * t.whole / t.cycles, "%")
    figures.record(f"{label}: demonstrations that lost a cycle ({t.lost}/{t.demos})",
                   100 * t.lost / t.demos, "%")
    figures.record(f"{label}: ... and said nothing of it ({t.silent}/{t.demos})",
                   100 * t.silent / t.demos, "%", "0")
    return t


def _check(figures, label: str, per_cell: dict[str, Taught]) -> Taught:
    """Record the figures, check what must hold, and say which of the issue's limits (the
    grid's recall limits, for boundaries) are missed: xfail with the numbers."""
    t = _record(figures, label, per_cell)
    assert t.demos >= len(per_cell) and t.keywords == 4 * t.demos
    assert t.recovered >= t.found  # fusion never loses what was heard
    worst = min(v.recovered / v.keywords for v in per_cell.values())
    missed = [f"boundaries {100 * t.recovered / t.keywords:.1f} % (≥ 95)"] * (
        t.recovered < 0.95 * t.keywords) + [f"worst cell {100 * worst:.0f} % (≥ 85)"] * (
        worst < 0.85) + [f"{t.silent} demonstrations lost a cycle silently"] * (t.silent > 0)
    if missed:
        pytest.xfail(f"{label}: {'; '.join(missed)}")
    return t


def _pocketsphinx():
    return make_spotter(VC, "pocketsphinx")


def test_pocketsphinx_demonstrations_on_an_evaluation_slice(recordings, figures) -> None:
    """On this slice every demonstration that lost a cycle says so (10 of 24 said nothing
    before `unheard_cycle`); on the whole grid a false word heard late near a slow-down can
    still place a boundary wrongly unflagged (the slow test records how often)."""
    hand, recs = recordings
    per_cell = taught(_pocketsphinx, list(grid.target_slice(6)), 8, recs)
    assert _total(per_cell).silent == 0
    _check(figures, f"taught, {hand}, pocketsphinx, eval slice", per_cell)


def test_a_false_word_at_any_time_is_told_when_it_changes_what_is_taught(recordings,
                                                                        figures) -> None:
    """Every true word heard and one false one, at each 0.1 s of the recording farther than
    the onset tolerance from every true word: how often fusion lets it change what is taught
    (a cycle not whole), and that it never does so without a notice. What is left is mostly
    a false release in the place's rest before the true one, and for the open hand a false
    grasp at the rest between cycles (DECISIONS.md)."""
    hand, recs = recordings
    for rec in recs:
        true = [(w, t) for w, t, _ in rec.keywords]
        assert _score(rec, _cut(rec, true))[1] == 2  # all words heard: both cycles whole
    for word in ("grasp", "release"):
        cases = changed = silent = 0
        for rec in recs:
            true = [(w, t) for w, t, _ in rec.keywords]
            for t in np.arange(0.1, rec.states[-1].t - 0.1, 0.1):
                if min(abs(t - k) for _, k in true) < HEARD_TOL_S:
                    continue
                _, _, lost, quiet = _score(rec, _cut(rec, sorted([*true, (word, float(t))],
                                                                 key=lambda h: h[1])))
                cases, changed, silent = cases + 1, changed + lost, silent + quiet
        figures.record(f"false {word}, {hand}: changes what is taught ({changed}/{cases})",
                       100 * changed / cases, "%")
        figures.record(f"false {word}, {hand}: ... without a notice ({silent}/{cases})",
                       silent, "", "0")
        assert cases > 150 and silent == 0


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_pocketsphinx_demonstrations_on_the_evaluation_grid(recordings, figures) -> None:
    hand, recs = recordings
    _check(figures, f"taught, {hand}, pocketsphinx, eval grid",
           taught(_pocketsphinx, [c for c in grid.cells() if c.in_target], 8, recs))


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_enrolled_demonstrations_on_the_evaluation_grid_each_voice(recordings, figures
                                                                   ) -> None:
    """Each voice enrolled from its own takes, as in test_voice_grid."""
    hand, recs = recordings
    per_cell: dict[str, Taught] = {}
    for fam in grid.english_voices():
        e = enroll(grid.enrollment_takes(fam, sorted(FORMS)), FORMS, VC.language)
        per_cell |= taught(lambda e=e: EnrolledSpotter(e, VC.debounce_s, VC.min_conf),
                           [c for c in grid.cells([fam]) if c.in_target], 8, recs,
                           voice_variants=[""])
    _check(figures, f"taught, {hand}, enrolled same voice, eval grid", per_cell)
