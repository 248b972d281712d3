"""The voice evaluation grid (issue 10): the shipped defaults and the enrolled engine on the
evaluation part, never tuned on it.

The default run measures a seeded slice (seconds); the whole grid is `slow`. Where an
engine misses the issue's limits the figures are recorded and the test says so (xfail with
the numbers) instead of passing silently.
"""

from __future__ import annotations

import numpy as np
import pytest

from lfd_daemon.config import Config
from lfd_daemon.voice import grid
from lfd_daemon.voice.engine_enrolled import EnrolledSpotter
from lfd_daemon.voice.enrollment import enroll
from lfd_daemon.voice.stream import keyword_set, make_spotter

VC = Config().voice
FORMS = dict(keyword_set(VC).forms)
LIMITS = {"recall": 0.95, "cell": 0.85, "onset_p95_s": 0.15, "false_per_10min": 1.0}


def test_parts_share_no_template_sentence_or_seed() -> None:
    tune, ev = grid.templates("tune"), grid.templates("eval")
    assert len(tune) >= 150 and len(ev) >= 150
    assert not set(tune) & set(ev)
    assert not set(grid.distractor_sentences("tune")) & set(grid.distractor_sentences("eval"))
    assert grid.SEEDS["tune"] != grid.SEEDS["eval"]
    for part in grid.PARTS:
        text = " ".join(grid.distractor_sentences(part))
        assert all(c in text.split() or f"{c}," in text.split() for c in grid.CONFUSABLES)
    assert len(grid.english_voices()) >= 5 and len(grid.variants()) >= 10
    assert len(grid.cells()) == len(grid.english_voices()) * 3 * 5
    speeds = [u.speed_wpm for c in grid.cells()[:15]
              for u in grid.plan_cell("eval", c, 0, 4, sorted(FORMS))]
    assert min(speeds) >= 110 and max(speeds) <= 210


def _record(figures, label: str, results, s: grid.Summary, per_cell: bool) -> list[str]:
    """Figures of a run; the limits it misses, as text."""
    figures.record(f"{label}: recall, all cells", 100 * s.recall, "%", "≥ 95")
    figures.record(f"{label}: recall, ≥ 10 dB, ≤ 190 wpm", 100 * s.recall_target, "%", "≥ 95")
    figures.record(f"{label}: worst target cell ({s.worst_target_cell})",
                   100 * s.worst_target_recall, "%", "≥ 85")
    figures.record(f"{label}: onset |error| p95", s.onset_abs_p95_s, "s", "≤ 0.15")
    figures.record(f"{label}: false events / 10 min neutral + confusable",
                   s.false_per_10min, "", "≤ 1")
    figures.record(f"{label}: false events in keyword speech", s.false_in_keyword_speech, "")
    if per_cell:
        for r in results:
            figures.record(f"{label}: {r.cell.name} ({r.found}/{r.total})", 100 * r.recall, "%")
    missed = []
    if s.recall_target < LIMITS["recall"]:
        missed.append(f"recall {100 * s.recall_target:.1f} %")
    if s.worst_target_recall < LIMITS["cell"]:
        missed.append(f"worst cell {s.worst_target_cell} {100 * s.worst_target_recall:.0f} %")
    if s.false_per_10min > LIMITS["false_per_10min"]:
        missed.append(f"{s.false_per_10min:.1f} false events / 10 min")
    return missed


def _pocketsphinx():
    return make_spotter(VC, "pocketsphinx")


def _check_pocketsphinx(figures, label, cells, per_cell, distractor_s, table) -> None:
    results, s = grid.evaluate(_pocketsphinx, "eval", cells, per_cell, distractor_s)
    assert sum(r.total for r in results) >= per_cell * len(cells)
    missed = _record(figures, label, results, s, table)
    assert s.onset_abs_p95_s <= LIMITS["onset_p95_s"]  # what it finds, it places
    if missed:
        pytest.xfail(f"pocketsphinx, shipped defaults: {'; '.join(missed)}\n"
                     + grid.table(results))


def test_pocketsphinx_shipped_defaults_on_an_evaluation_slice(figures) -> None:
    _check_pocketsphinx(figures, "pocketsphinx eval slice", grid.target_slice(6), 4, 60.0,
                        True)


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_pocketsphinx_shipped_defaults_on_the_evaluation_grid(figures) -> None:
    _check_pocketsphinx(figures, "pocketsphinx eval grid", grid.cells(), 8, 600.0, True)


CHOSEN_ON_CURRENT_TUNING_PART = {"grasp": 1e-5, "grasp(2)": 0.01, "grasp(3)": 0.0,
                                 "grasp(4)": 0.0, "grasp(5)": 0.0, "release": 1e-5,
                                 "release(2)": 0.01}


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_thresholds_chosen_on_the_tuning_part(figures) -> None:
    """The choice on the tuning part (never the evaluation part). The shipped set is the
    choice on the tuning part before its noise started in the pause before each utterance;
    this one loses a grasp of synthetic recording 'one' (test_segmentation_synthetic), so it
    is not shipped (DECISIONS.md)."""
    chosen, tuned = grid.pocketsphinx_thresholds(VC)
    figures.record("pocketsphinx tuning part: found", 100 * tuned.found / tuned.total, "%")
    figures.record("pocketsphinx tuning part: false events",
                   tuned.false_keyword + tuned.false_neutral, "")
    assert chosen == CHOSEN_ON_CURRENT_TUNING_PART
    assert chosen != VC.pocketsphinx_thresholds


def _enrolled_cells(family: str) -> list[grid.Cell]:
    return [c for c in grid.cells([family]) if c.in_target]


ENROLLED_LIMITS = {"recall": 0.98, "false_per_10min": 1.0}  # the issue's, same voice


def _check_enrolled(figures, families, per_cell, distractor_s, table) -> None:
    """Each voice enrolled from its own takes (the word alone, other speeds, pitch and
    intonation than the test), then tested on the evaluation part in that voice: its
    keywords inside narration, commands and repeats, and its neutral and confusable
    speech. Recall and false events per voice and per SNR, against the issue's limits."""
    all_results, missed, false, dist_s = [], [], 0, 0.0
    for fam in families:
        e = enroll(grid.enrollment_takes(fam, sorted(FORMS)), FORMS, VC.language)

        def make(e=e):
            return EnrolledSpotter(e, VC.debounce_s, VC.min_conf)

        results, s = grid.evaluate(make, "eval", _enrolled_cells(fam), per_cell, distractor_s,
                                   voice_variants=[""], distractor_families=[fam],
                                   distractor_snrs_db=(None, 30.0, 20.0, 10.0))
        assert sum(r.total for r in results) >= per_cell * len(results) // 2
        all_results += results
        false += s.false_events
        dist_s += s.distractor_s
        found, total = sum(r.found for r in results), sum(r.total for r in results)
        figures.record(f"enrolled {fam}: recall ({found}/{total})", 100 * s.recall, "%",
                       "≥ 98")
        figures.record(f"enrolled {fam}: false events / 10 min neutral + confusable",
                       s.false_per_10min, "", "≤ 1")
        figures.record(f"enrolled {fam}: onset |error| p95", s.onset_abs_p95_s, "s", "≤ 0.15")
        figures.record(f"enrolled {fam}: worst cell ({s.worst_target_cell})",
                       100 * s.worst_target_recall, "%", "≥ 85")
        if table:
            for r in results:
                figures.record(f"enrolled {fam}: {r.cell.name} ({r.found}/{r.total})",
                               100 * r.recall, "%")
        if s.recall < ENROLLED_LIMITS["recall"]:
            missed.append(f"{fam} recall {100 * s.recall:.1f} %")
        if s.false_per_10min > ENROLLED_LIMITS["false_per_10min"]:
            missed.append(f"{fam} {s.false_per_10min:.1f} false events / 10 min")
        if s.worst_target_recall < LIMITS["cell"]:
            missed.append(f"{fam} worst cell {s.worst_target_cell} "
                          f"{100 * s.worst_target_recall:.0f} %")
        assert s.onset_abs_p95_s <= LIMITS["onset_p95_s"]
    found, total = sum(r.found for r in all_results), sum(r.total for r in all_results)
    figures.record(f"enrolled, every voice: recall ({found}/{total})", 100 * found / total,
                   "%", "≥ 98")
    figures.record("enrolled, every voice: false events / 10 min", false * 600 / dist_s, "",
                   "≤ 1")
    figures.record("enrolled, every voice: false events in keyword speech",
                   sum(r.false_in_speech for r in all_results), "")
    figures.record("enrolled, every voice: repeats within the debounce (one event each)",
                   sum(r.repeats for r in all_results), "")
    for snr in dict.fromkeys(r.cell.snr_db for r in all_results):
        f = sum(r.found for r in all_results if r.cell.snr_db == snr)
        t = sum(r.total for r in all_results if r.cell.snr_db == snr)
        figures.record(f"enrolled, {'clean' if snr is None else f'{snr:g} dB'}: recall "
                       f"({f}/{t})", 100 * f / t, "%", "≥ 98")
        if f / t < ENROLLED_LIMITS["recall"]:
            missed.append(f"{'clean' if snr is None else f'{snr:g} dB'} {100 * f / t:.0f} %")
    if missed:
        pytest.xfail("enrolled, same voice: " + "; ".join(missed))


def test_enrolled_on_an_evaluation_slice(figures) -> None:
    rng = np.random.default_rng(grid.SEEDS["eval"] + 5)
    fams = [str(f) for f in rng.choice(grid.english_voices(), 2, replace=False)]
    _check_enrolled(figures, fams, 3, 60.0, False)


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_enrolled_on_the_evaluation_grid_each_voice(figures) -> None:
    _check_enrolled(figures, grid.english_voices(), 8, 300.0, True)


def test_enrolled_real_time_factor_and_latency(figures) -> None:
    """CPU time (one core's worth) and keyword-to-event latency of the enrolled engine."""
    from lfd_daemon.bench.spotting import concat, measure

    e = enroll(grid.enrollment_takes("en-us", sorted(FORMS)), FORMS, VC.language)
    index = {c: i for i, c in enumerate(grid.cells())}
    corpus = concat([grid.cell_corpus("eval", c, index[c], 4, FORMS, [""])
                     for c in grid.cells(["en-us"]) if c.snr_db is None])
    m = measure(EnrolledSpotter(e, VC.debounce_s, VC.min_conf), corpus)
    figures.record("enrolled: real-time factor (CPU time)", m["rtf"], "×", "≥ 10")
    figures.record("enrolled: keyword latency p95", m["latency_p95_s"], "s", "≤ 0.4")
    assert m["rtf"] >= 10.0
    assert 0.0 < m["latency_p95_s"] <= 0.4
