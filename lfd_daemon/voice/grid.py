"""The voice evaluation grid (issue 10): seeded espeak-ng speech in a tuning part and an
evaluation part that share no phrase template, no seed and no neutral or confusable sentence.

A cell is speed band × SNR × voice family (an espeak-ng English base voice; inside a family
every variant the machine has is drawn at random, and no variant). Templates are the keyword
alone, short imperatives, the keyword inside narration, disfluencies, repeats, the keyword at
the start and at the end of an utterance. Keyword onsets are known by construction: every
piece of a template is synthesized on its own and spliced (`speech.splice`). Noise kinds:
pink, white, brown, babble (other speech) and mains hum, at a per-utterance SNR measured on
the utterance's active speech. Synthesized pieces are cached on disk
(`speech.cached_synthesize`), so a grid is made once per machine.
"""

from __future__ import annotations

import itertools
import subprocess
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

from lfd_daemon.config import VoiceConfig
from lfd_daemon.voice.calibrate import Outcome
from lfd_daemon.voice.corpus import Corpus, Instance, score
from lfd_daemon.voice.dsp import FS_HZ, active_power, pink_noise
from lfd_daemon.voice.speech import cached_synthesize, splice
from lfd_daemon.voice.spotter import KeywordSpotter

PARTS = ("tune", "eval")
SEEDS = {"tune": 7100, "eval": 9300}  # a cell's seed is (part seed, cell index)
SPEED_BANDS = ((110, 150), (151, 190), (191, 210))  # wpm
SNRS_DB: tuple[float | None, ...] = (None, 30.0, 20.0, 10.0, 5.0)  # None: clean
NOISE_KINDS = ("pink", "white", "brown", "babble", "hum")
ONSET_TOL_S = 0.3  # an event matches a keyword whose onset is this close
REPEAT_S = VoiceConfig().debounce_s  # the shipped debounce: a repeat closer is one command

# {O}: an object; {K}: the keyword. Frames without {O} are one template each.
_FRAMES = {
    "tune": (
        "{K}?", "{K}!", "{K} {O}", "{K} {O} now", "okay {K} {O}", "go ahead and {K} {O}",
        "now I am going to {K} {O}", "watch how I {K} {O} from the side",
        "first you {K} {O} and then you lift it", "this time I {K} {O} a bit faster",
        "the robot should {K} {O} here", "with two fingers I {K} {O}",
        "um {K} {O}", "so uh I {K} {O}", "I I {K} {O}", "{K}, er, {K} {O}",
        "{K}, {K}", "{K} {O}, {K} it", "{K} {O} and hold it there", "and now {K}",
        "that is where I {K}", "let me {K} {O} once more", "{K} {O} over there",
        "you see, I {K} {O}", "then I {K}",
    ),
    "eval": (
        "{K}", "{K}.", "{K} {O}", "{K} {O} slowly", "right, {K} {O}", "just {K} {O}",
        "and here I {K} {O} with my hand", "next we {K} {O} on the left",
        "the trick is to {K} {O} gently", "I will now {K} {O} again",
        "so the arm can {K} {O} later", "after that {K} {O}",
        "er {K} {O}", "well, um, {K} {O}", "and and {K} {O}", "{K}, uh, {K} it",
        "{K} {K}", "{K} it, {K} {O}", "{K} {O} and wait", "okay, {K}",
        "this is how you {K}", "try to {K} {O}", "{K} {O} right here",
        "look, I {K} {O}", "now {K}",
    ),
}
_OBJECTS = {
    "tune": ("the cup", "the red block", "this bottle", "the lid", "the small ball",
             "that spoon", "the green box", "the marker", "the sponge", "this tin"),
    "eval": ("the mug", "the blue cube", "that jar", "the handle", "the yellow bowl",
             "this pen", "the plate", "the brush", "the can", "that tray"),
}
_NEUTRAL = {
    "tune": ("the robot moves its arm slowly across the table",
             "I am looking at the camera and holding my hand still",
             "the cup is red and the box is blue", "we will try that again in a moment",
             "the light in this room is quite bright today",
             "one more time from the beginning", "that was good, thank you very much",
             "put your hand where the camera can see it"),
    "eval": ("this is a demonstration of a simple task for the arm",
             "can you see my hand in the picture", "move a little to the left and then stop",
             "the table is clean and the tools are ready",
             "my fingers are open and my wrist is straight",
             "I think the recording has started", "nothing happens until the next command",
             "the bottle stands next to the small block"),
}
CONFUSABLES = ("grass", "glass", "class", "gasp", "rasp", "crisp", "grab", "graph", "task",
               "mask", "last", "past", "fast", "blast", "lease", "police", "relief",
               "please", "relieve", "recess", "increase", "believe",
               "crash", "clasp")
_CONFUSABLE_FRAMES = {
    "tune": ("{C} is the word", "she said {C} twice", "it was {C} again"),
    "eval": ("I wrote {C} on the board", "the next one is {C}", "{C}, he said"),
}


def templates(part: str) -> tuple[str, ...]:
    """Every phrase template of a part (frames × objects), `{K}` for the keyword."""
    out = []
    for f in _FRAMES[part]:
        out += [f.replace("{O}", o) for o in _OBJECTS[part]] if "{O}" in f else [f]
    return tuple(out)


def distractor_sentences(part: str) -> tuple[str, ...]:
    """Neutral narration and confusable-word sentences of a part (no keyword)."""
    conf = [f.replace("{C}", c) for f in _CONFUSABLE_FRAMES[part] for c in CONFUSABLES]
    return _NEUTRAL[part] + tuple(conf)


@cache
def english_voices() -> tuple[str, ...]:
    """The espeak-ng English base voices this machine can speak (mbrola ones need mbrola)."""
    out = subprocess.run(["espeak-ng", "--voices=en"], capture_output=True, text=True,
                         check=False).stdout
    names = []
    for line in out.splitlines()[1:]:
        cols = line.split()
        if len(cols) >= 5 and cols[1].startswith("en") and not cols[4].startswith("mb/"):
            names.append(cols[1])
    return tuple(dict.fromkeys(names))


@cache
def variants() -> tuple[str, ...]:
    """espeak-ng's voice variants (`+name`), '' for none."""
    out = subprocess.run(["espeak-ng", "--voices=variant"], capture_output=True, text=True,
                         check=False).stdout
    names = [c.split("/", 1)[1] for line in out.splitlines()[1:]
             for c in line.split()[4:5] if c.startswith("!v/")]
    return ("", *dict.fromkeys(names))


@dataclass(frozen=True)
class Cell:
    family: str
    speed_wpm: tuple[int, int]
    snr_db: float | None

    @property
    def name(self) -> str:
        snr = "clean" if self.snr_db is None else f"{self.snr_db:g} dB"
        return f"{self.family} {self.speed_wpm[0]}-{self.speed_wpm[1]} wpm {snr}"

    @property
    def in_target(self) -> bool:
        """A cell the issue's per-cell recall limit applies to (≥ 10 dB, ≤ 190 wpm)."""
        return (self.snr_db is None or self.snr_db >= 10.0) and self.speed_wpm[1] <= 190


def cells(families: Sequence[str] | None = None) -> tuple[Cell, ...]:
    fams = english_voices() if families is None else tuple(families)
    return tuple(Cell(f, s, n) for f, s, n in itertools.product(fams, SPEED_BANDS, SNRS_DB))


@dataclass(frozen=True)
class Utterance:
    """One planned utterance: its pieces (keywords among them), voice, speed and noise."""

    pieces: tuple[str, ...]
    keys: tuple[int, ...]  # which pieces are keywords
    voice: str
    speed_wpm: int
    pitch: int
    noise: str
    snr_db: float | None


def _pieces(template: str, form: str) -> tuple[tuple[str, ...], tuple[int, ...]]:
    """Split a template at its keywords; punctuation right after {K} stays with it."""
    parts = template.split("{K}")
    pieces: list[str] = []
    keys: list[int] = []
    for i, p in enumerate(parts):
        if i > 0:
            punct = p[:1] if p[:1] in ",.?!" else ""
            keys.append(len(pieces))
            pieces.append(form + punct)
            p = p[len(punct):]
        if p.strip(" ,"):
            pieces.append(p.strip())
    return tuple(pieces), tuple(keys)


def plan_cell(part: str, cell: Cell, index: int, n: int, forms: Sequence[str],
              voice_variants: Sequence[str] | None = None) -> list[Utterance]:
    """`n` utterances of a cell, seeded by (part, cell index); forms cycle; the variants
    drawn from (default: all and none)."""
    rng = np.random.default_rng([SEEDS[part], index])
    tpl = templates(part)
    var = tuple(variants() if voice_variants is None else voice_variants)
    out = []
    for i in range(n):
        t = tpl[int(rng.integers(len(tpl)))]
        pieces, keys = _pieces(t, forms[(i + index) % len(forms)])
        v = var[int(rng.integers(len(var)))]
        out.append(Utterance(pieces, keys, f"{cell.family}+{v}" if v else cell.family,
                             int(rng.integers(cell.speed_wpm[0], cell.speed_wpm[1] + 1)),
                             int(rng.integers(35, 66)),
                             NOISE_KINDS[int(rng.integers(len(NOISE_KINDS)))], cell.snr_db))
    return out


def noise(kind: str, n: int, rng: np.random.Generator, part: str) -> np.ndarray:
    """Unit-variance noise of a kind; babble is other speech of the same part."""
    if kind == "pink":
        x = pink_noise(n, rng)
    elif kind == "white":
        x = rng.standard_normal(n)
    elif kind == "brown":
        x = np.cumsum(rng.standard_normal(n))
        x -= np.convolve(x, np.ones(801) / 801, mode="same")  # no drift below ~20 Hz
    elif kind == "hum":
        t = np.arange(n) / FS_HZ
        f0 = 50.0 if rng.random() < 0.5 else 60.0
        x = sum(np.sin(2 * np.pi * f0 * k * t + rng.uniform(0, 2 * np.pi)) / k
                for k in range(1, 8)) + 0.3 * pink_noise(n, rng)
    elif kind == "babble":
        sents = _NEUTRAL[part]
        fams = english_voices()
        x = np.zeros(n)
        for _ in range(4):
            s = cached_synthesize(sents[int(rng.integers(len(sents)))],
                                  fams[int(rng.integers(len(fams)))],
                                  int(rng.integers(130, 190))).astype(np.float64)
            reps = np.tile(s, n // max(len(s), 1) + 2)
            off = int(rng.integers(len(s)))
            x += reps[off : off + n]
    else:
        raise ValueError(f"unknown noise kind {kind!r}")
    x = np.asarray(x, np.float64)
    return x / max(float(x.std()), 1e-9)


def render(utts: Sequence[Utterance], rng: np.random.Generator, part: str,
           forms: Mapping[str, str]) -> Corpus:
    """Utterances → one stream, known keyword spans. Each utterance comes after a pause of
    0.6-1.4 s that already carries its noise (a room is noisy before anyone speaks); the
    stream ends with 0.5 s of the last noise."""
    segs, n = [], 0
    instances, sentences = [], []
    for i, u in enumerate(utts):
        sp = splice([cached_synthesize(p, u.voice, u.speed_wpm, u.pitch) for p in u.pieces],
                    [float(rng.uniform(0.03, 0.15)) for _ in u.pieces[1:]])
        lead = int(rng.uniform(0.6, 1.4) * FS_HZ)
        tail = int(0.5 * FS_HZ) if i == len(utts) - 1 else 0
        seg = np.concatenate([np.zeros(lead), sp.pcm.astype(np.float64), np.zeros(tail)])
        if u.snr_db is not None:
            sigma = float(np.sqrt(active_power(sp.pcm) / 10 ** (u.snr_db / 10)))
            seg = seg + sigma * noise(u.noise, len(seg), rng, part)
        for k in u.keys:
            spoken = u.pieces[k].rstrip(",.?!")
            t0 = (n + lead) / FS_HZ
            instances.append(Instance(forms[spoken], spoken, t0 + sp.starts_s[k],
                                      t0 + sp.ends_s[k], u.voice, u.speed_wpm))
        sentences.append(" ".join(u.pieces))
        segs.append(seg)
        n += len(seg)
    pcm = np.clip(np.round(np.concatenate(segs)), -32768, 32767).astype(np.int16)
    return Corpus(pcm, tuple(instances), tuple(sentences))


def cell_corpus(part: str, cell: Cell, index: int, n: int, forms: Mapping[str, str],
                voice_variants: Sequence[str] | None = None) -> Corpus:
    rng = np.random.default_rng([SEEDS[part], index, 1])
    return render(plan_cell(part, cell, index, n, sorted(forms), voice_variants), rng, part,
                  forms)


def distractor_corpus(part: str, duration_s: float, seed: int = 0,
                      families: Sequence[str] | None = None,
                      snrs_db: Sequence[float | None] = SNRS_DB,
                      voice_variants: Sequence[str] | None = None) -> Corpus:
    """Neutral plus confusable speech of a part at every speed and the given families and
    SNRs (default all): the false events."""
    rng = np.random.default_rng([SEEDS[part], 10_000 + seed])
    sents = distractor_sentences(part)
    fams = tuple(families or english_voices())
    var = tuple(variants() if voice_variants is None else voice_variants)
    utts: list[Utterance] = []
    total = 0.0
    while total < duration_s:
        v = var[int(rng.integers(len(var)))]
        fam = fams[int(rng.integers(len(fams)))]
        s = sents[int(rng.integers(len(sents)))]
        wpm = int(rng.integers(110, 211))
        utts.append(Utterance((s,), (), f"{fam}+{v}" if v else fam, wpm,
                              int(rng.integers(35, 66)),
                              NOISE_KINDS[int(rng.integers(len(NOISE_KINDS)))],
                              snrs_db[int(rng.integers(len(snrs_db)))]))
        total += 0.4 * len(s.split()) * 150 / wpm + 1.0  # about a word per 0.4 s at 150 wpm
    return render(utts, rng, part, {})


def expected(truth: Sequence[Instance], repeat_s: float = REPEAT_S) -> list[Instance]:
    """The events a person means: a keyword said again less than `repeat_s` after the first
    of a run of the same event ("grasp, grasp") is that one command, as the shipped debounce
    emits it, so only the first is expected (matched at its onset)."""
    out: list[Instance] = []
    first: dict[str, float] = {}
    for inst in sorted(truth, key=lambda i: i.onset_s):
        if inst.event in first and inst.onset_s - first[inst.event] < repeat_s:
            continue
        first[inst.event] = inst.onset_s
        out.append(inst)
    return out


@dataclass(frozen=True)
class CellResult:
    cell: Cell
    found: int
    total: int  # expected events (`expected`)
    false_in_speech: int  # events in the cell's keyword speech matching no expected event
    onset_errors_s: tuple[float, ...]
    repeats: int  # keywords that are a repeat within `REPEAT_S`, not expected

    @property
    def recall(self) -> float:
        return self.found / max(self.total, 1)


def run_spotter(spotter: KeywordSpotter, pcm: np.ndarray, chunk_s: float = 0.1
                ) -> list[tuple[str, float]]:
    """(event, onset) of every event of `spotter` on `pcm`, streamed in chunks."""
    from lfd_daemon.voice.stream import spot

    n = int(round(chunk_s * FS_HZ))
    chunks = ((pcm[i : i + n], i / FS_HZ) for i in range(0, len(pcm), n))
    return [(e.word, e.t_start) for e in spot(spotter, chunks)]


def evaluate_cell(make: Callable[[], KeywordSpotter], cell: Cell, corpus: Corpus
                  ) -> CellResult:
    events = run_spotter(make(), corpus.pcm)
    truth = expected(corpus.instances)
    missed, false, err = score(events, truth, ONSET_TOL_S)
    return CellResult(cell, len(truth) - len(missed), len(truth), len(false), tuple(err),
                      len(corpus.instances) - len(truth))


@dataclass(frozen=True)
class Summary:
    """The figures the issue asks for, over the cells given."""

    recall: float  # all cells
    recall_target: float  # cells ≥ 10 dB SNR, ≤ 190 wpm
    worst_target_cell: str
    worst_target_recall: float
    onset_abs_p95_s: float
    onset_abs_max_s: float
    false_per_10min: float  # on neutral + confusable speech
    false_events: int  # there
    distractor_s: float  # its duration
    false_in_keyword_speech: int
    repeats: int  # keywords within `REPEAT_S` of the same word before them: not expected


def summarize(results: Sequence[CellResult], false_events: int, distractor_s: float
              ) -> Summary:
    tot = sum(r.total for r in results)
    tgt = [r for r in results if r.cell.in_target]
    worst = min(tgt, key=lambda r: r.recall) if tgt else None
    err = np.abs(np.concatenate([r.onset_errors_s for r in results] + [np.zeros(0)]))
    return Summary(
        sum(r.found for r in results) / max(tot, 1),
        sum(r.found for r in tgt) / max(sum(r.total for r in tgt), 1),
        worst.cell.name if worst else "",
        worst.recall if worst else float("nan"),
        float(np.percentile(err, 95)) if err.size else float("nan"),
        float(err.max()) if err.size else float("nan"),
        false_events * 600.0 / max(distractor_s, 1e-9),
        false_events,
        distractor_s,
        sum(r.false_in_speech for r in results),
        sum(r.repeats for r in results),
    )


def table(results: Sequence[CellResult]) -> str:
    """The per-cell table, one line per cell."""
    return "\n".join(f"{r.cell.name:<40} {r.found:>3}/{r.total:<3} {100 * r.recall:5.1f} %"
                     f"{'' if r.cell.in_target else '  (outside the target)'}"
                     for r in results)


TAKE_RENDERINGS = (("", 125, 44), ("!", 150, 56), (".", 175, 50), ("?", 200, 40))  # wpm, pitch


def enrollment_takes(voice: str, forms: Sequence[str]
                     ) -> dict[str, list[tuple[str, np.ndarray]]]:
    """Takes of each form in one voice, as a user would record them: the word alone, at
    four speeds, pitches and intonations (grid utterances draw 110-210 wpm, pitch 35-65),
    half a second of silence around it."""
    pad = np.zeros(FS_HZ // 2, np.int16)
    return {f: [(f"{f}{p} {wpm} wpm", np.concatenate(
                [pad, cached_synthesize(f + p, voice, wpm, pitch), pad]))
                for p, wpm, pitch in TAKE_RENDERINGS] for f in forms}


def evaluate(make: Callable[[], KeywordSpotter], part: str, cell_list: Sequence[Cell],
             per_cell: int, distractor_s: float, voice_variants: Sequence[str] | None = None,
             distractor_families: Sequence[str] | None = None,
             distractor_snrs_db: Sequence[float | None] = SNRS_DB
             ) -> tuple[list[CellResult], Summary]:
    """A spotter (made fresh per stream) on cells of a part, and on `distractor_s` of neutral
    plus confusable speech of the same part."""
    forms = dict(make().keywords.forms)
    index = {c: i for i, c in enumerate(cells())}
    results = [evaluate_cell(make, c, cell_corpus(part, c, index[c], per_cell, forms,
                                                  voice_variants))
               for c in cell_list]
    d = distractor_corpus(part, distractor_s, 0, distractor_families, distractor_snrs_db,
                          voice_variants)
    false = len(run_spotter(make(), d.pcm))
    return results, summarize(results, false, d.duration_s)


def target_slice(n_cells: int, seed: int = 0) -> tuple[Cell, ...]:
    """A seeded handful of evaluation cells inside the target (≥ 10 dB, ≤ 190 wpm)."""
    tgt = [c for c in cells() if c.in_target]
    rng = np.random.default_rng([SEEDS["eval"], 77, seed])
    return tuple(tgt[i] for i in sorted(rng.choice(len(tgt), n_cells, replace=False)))


PS_SWEEP = tuple(10.0 ** -e for e in (2, 5, 10, 15, 20, 25, 30, 40))  # kws thresholds tried


def pocketsphinx_thresholds(vc: VoiceConfig, per_cell: int = 2, distractor_s: float = 60.0
                            ) -> tuple[dict[str, float], Outcome]:
    """pocketsphinx's per-pronunciation thresholds chosen on the tuning part only
    (`calibrate.choose_thresholds`): per family, all its cells in one stream and
    `distractor_s` of its neutral and confusable speech. Also how they do there."""
    from lfd_daemon.voice.calibrate import LabelledSet, choose_thresholds, outcome
    from lfd_daemon.voice.engine_pocketsphinx import gated, keyphrases, sweep
    from lfd_daemon.voice.stream import keyword_set

    forms = dict(keyword_set(vc).forms)
    phrases = keyphrases(list(forms), {}, vc.pocketsphinx_pronunciations)
    allc = cells()
    sets = []
    for k, fam in enumerate(english_voices()):
        corpora = [cell_corpus("tune", c, i, per_cell, forms) for i, c in enumerate(allc)
                   if c.family == fam]
        truth, off = [], 0.0
        for c in corpora:
            truth += [(i.event, i.onset_s + off) for i in c.instances]
            off += c.duration_s
        d = distractor_corpus("tune", distractor_s, k, [fam])
        sets.append(LabelledSet(tuple(truth), *(
            gated(sweep(pcm, phrases, PS_SWEEP), phrases, vc.pocketsphinx_min_duration_s,
                  vc.pocketsphinx_min_prob)
            for pcm in (np.concatenate([c.pcm for c in corpora]), d.pcm))))
    event_of = {p.name: forms[p.form] for p in phrases}
    chosen = choose_thresholds(sets, event_of, PS_SWEEP, tol_s=ONSET_TOL_S,
                               debounce_s=vc.debounce_s)
    return chosen, outcome(sets, chosen, event_of, ONSET_TOL_S, vc.debounce_s)
