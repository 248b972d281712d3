"""The online MTM segmenter: hand states + keyword events → reach, grasp, move, position, release.

Voice events arrive late (Vosk's final results come about a second after the word), so the
segmenter keeps the recent hand states and cuts at each keyword's onset, not at its arrival.
An event is acted on once the state stream has passed its onset, so every window holds the
same samples however late the event came; events are handled in onset order.

Choices for words out of order or without a track (each one also produces a `Notice`):
- a keyword whose onset is not after the last handled event's is dropped (`out_of_order`);
- a second grasp before release is dropped, the first one stands (`duplicate_grasp`);
- a release without a grasp restarts the cycle there, emitting nothing (`release_without_grasp`);
- grasp and release are always emitted; a continuous motion is emitted only when its window
  has `min_samples` tracked samples (`no_track`, `too_few_samples`);
- reach starts at the last release, or at the latest track start after it: a track lost
  before grasp restarts the reach (`track_lost`);
- a track lost between grasp and release is bridged by the smoother when the gap is at most
  `max_gap_s`, otherwise move and position of that cycle are dropped (`track_gap`);
- at the end of the stream a grasp without release is reported (`unfinished_cycle`).

With `fusion` (`[voice] fusion = "motion"`, see `fusion.py`) an event is acted on once the
states have passed its onset by `NEAR_S`, and checked against the hand's slow-downs since the
last event: one far from all of them is flagged (`far_from_motion`). During the move a far
grasp is ignored, and a far release is held back: a later release in the same move replaces it
(it was a false word; the cycle is not split), and when the move ends without one (a grasp
while holding, or the stream's end) it is acted on, flagged, unless the motion shows where the
release was. So is a release in the rest of its own grasp (no move between). During the reach a
far grasp is held back the same way until a later grasp replaces it or a release ends the
reach; a grasp in the rest where the reach begins (no reach yet), or one while the hand's
aperture shows it open (against how closed it was when it last held), is not acted on, and
one heard after the hand closed and set off is placed back where it came to rest. A
release without a grasp, or a grasp while holding, has the missing word completed from the
motion (`motion_completed`, `source="motion"`); a release while holding whose move shows two
slow-downs or more has the release and the next grasp between completed, unless the aperture
shows the hand stayed closed between them (it paused while carrying). A reach (or the stream's
end after a release, or a stream without a word heard) holds a cycle neither word of which was
heard where the hand's aperture shows it closed across two slow-downs (placed there from the
motion), or where it shows three slow-downs or more without that (reported, `unheard_cycle`,
and not learned as a reach).
"""

from __future__ import annotations

import bisect
from collections import deque

import numpy as np

from lfd_daemon.config import SegmentationConfig
from lfd_daemon.messages import HandState, MtmLabel, Notice, NoticeKind, Segment, VoiceEvent
from lfd_daemon.perception.landmarks import apertures_m
from lfd_daemon.segmentation import fusion as fu
from lfd_daemon.segmentation.smooth import rts_smooth
from lfd_daemon.segmentation.split import split_index

Output = list[Segment | Notice]
EVENTS = ("grasp", "release")


class OnlineSegmenter:
    """Feed states and voice events as they come; each call returns what became known."""

    def __init__(self, cfg: SegmentationConfig, fusion: bool = False) -> None:
        self.cfg = cfg
        self.fusion = fusion
        self._wait_s = fu.NEAR_S if fusion else 0.0  # states needed past an onset
        self._states: deque[HandState] = deque()
        self._pending: list[tuple[float, int, VoiceEvent]] = []  # sorted by onset
        self._arrivals = 0
        self._t_now = -np.inf  # latest state time
        self._t_event = -np.inf  # onset of the last handled event
        self._held = False  # between grasp and release
        self._t_phase = -np.inf  # onset that started the current phase (release or grasp)
        self._cycle = 0
        self._far_release: float | None = None  # a far release held back during the move
        self._far_grasp: float | None = None  # a far grasp held back during the reach
        self._open_m: float | None = None  # the hand's open aperture in the last reach
        self._closed_m: float | None = None  # ... and its closed one in the last move
        self._tracking = False
        self._truncated = False

    def on_state(self, s: HandState) -> Output:
        if not s.t > self._t_now:
            return [Notice(NoticeKind.STALE_STATE, s.t, f"state at t={s.t:.3f} s is not after "
                           f"t={self._t_now:.3f} s; dropped")]
        out: Output = []
        tracked = _tracked(s)
        if self._tracking and not tracked:
            where = "between grasp and release" if self._held else "before grasp"
            out.append(Notice(NoticeKind.TRACK_LOST, s.t, f"hand track lost {where}"))
        self._tracking = tracked
        self._states.append(s)
        self._t_now = s.t
        out += self._run(final=False)
        self._prune(out)
        return out

    def on_voice(self, ev: VoiceEvent) -> Output:
        if ev.word not in EVENTS:
            return [Notice(NoticeKind.UNKNOWN_WORD, ev.t_start,
                           f"event {ev.word!r} is not one of {', '.join(EVENTS)}; ignored")]
        if not np.isfinite(ev.t_start):
            return [Notice(NoticeKind.BAD_TIME, ev.t_start,
                           f"{ev.word} without a finite onset; ignored")]
        bisect.insort(self._pending, (ev.t_start, self._arrivals, ev))
        self._arrivals += 1
        return self._run(final=False)

    def finish(self) -> Output:
        """End of stream: handle the remaining events and report an unfinished cycle."""
        out = self._run(final=True)
        if not self._held and self._far_grasp is not None:  # still held back: the cycle
            out += self._checked_grasp(self._slowdowns(), self._far_grasp, flagged=True)
        if self._held and self.fusion:  # the last release missed: the stream's end is next
            out += self._end_move(fu.missing_release(self._slowdowns(), self._t_phase,
                                                     self._t_now))
        if not self._held and self.fusion:
            out += self._unheard_at_end()
        if self._held:
            out.append(Notice(NoticeKind.UNFINISHED_CYCLE, self._t_now,
                              f"grasp at t={self._t_phase:.3f} s without release: move and "
                              f"position of cycle {self._cycle} not emitted"))
        return out

    def _run(self, final: bool) -> Output:
        out: Output = []
        while self._pending and (final or self._pending[0][0] + self._wait_s < self._t_now):
            _, _, ev = self._pending.pop(0)
            out += self._handle(ev)
        return out

    def _handle(self, ev: VoiceEvent) -> Output:
        te = ev.t_start
        if not te > self._t_event:
            return [Notice(NoticeKind.OUT_OF_ORDER, te, f"{ev.word} at t={te:.3f} s is not "
                           f"after the previous event at t={self._t_event:.3f} s; dropped")]
        self._t_event = te
        if self.fusion:
            return self._fused(ev.word, te)
        return self._grasp(te) if ev.word == "grasp" else self._release(te)

    def _fused(self, word: str, te: float) -> Output:
        """The event checked against the slow-downs since the current phase began."""
        spans = self._slowdowns()
        if (word == "release" and not self._held and self._far_grasp is not None
                and self._motion_grasp(spans, te) is None):  # the far grasp ends its reach
            return [*self._checked_grasp(spans, self._far_grasp, flagged=True),
                    *self._fused(word, te)]
        if not fu.near_slowdown(te, spans):
            far = Notice(NoticeKind.FAR_FROM_MOTION, te, f"{word} at t={te:.3f} s is far from "
                         f"any slow-down of the hand")
            if self._held and word == "release":
                self._far_release = te
                return [far, Notice(NoticeKind.FAR_FROM_MOTION, te, f"release during the move "
                                    f"of cycle {self._cycle}: held back until the move ends")]
            if self._held:
                return [far, Notice(NoticeKind.FAR_FROM_MOTION, te, f"{word} during the move "
                                    f"of cycle {self._cycle}: not acted on")]
            if word == "grasp":
                self._far_grasp = te
                return [far, Notice(NoticeKind.FAR_FROM_MOTION, te, f"grasp during the reach "
                                    f"of cycle {self._cycle}: held back until the reach ends")]
            return [far, *self._release(te)]
        if self._held and word == "release" and fu.same_rest(spans, te, self._t_phase):
            self._far_release = te
            return [Notice(NoticeKind.FAR_FROM_MOTION, te, f"release at t={te:.3f} s in the "
                           f"rest of its grasp at t={self._t_phase:.3f} s, before any move: held "
                           f"back until the move ends")]
        if not self._held and word == "grasp" and fu.same_rest(spans, te, self._phase_start()):
            return [Notice(NoticeKind.FAR_FROM_MOTION, te, f"grasp at t={te:.3f} s in the rest "
                           f"where cycle {self._cycle}'s reach begins, before any reach: not "
                           f"acted on")]
        if not self._held and word == "grasp" and not self._closes_at(te):
            return [Notice(NoticeKind.FAR_FROM_MOTION, te, f"grasp at t={te:.3f} s while the "
                           f"hand stays open: not acted on")]
        out: Output = []
        if word == "grasp" and self._held:
            out += self._end_move(fu.missing_release(spans, self._t_phase, te))
        elif word == "release" and self._held:
            both = fu.missing_release_and_grasp(spans, self._t_phase, te)
            if both is not None and self._let_go(te, *both):
                out += [self._completed("release", both[0]),
                        *self._release(both[0], source="motion"),
                        self._completed("grasp", both[1]),
                        *self._checked_grasp(spans, both[1], source="motion")]
        elif word == "release" and (t_g := self._motion_grasp(spans, te)) is not None:
            out.append(self._completed("grasp", t_g))
            out += self._checked_grasp(spans, t_g, source="motion")
        return out + (self._heard_grasp(spans, te) if word == "grasp" else self._release(te))

    def _heard_grasp(self, spans: np.ndarray, te: float) -> Output:
        """A grasp heard near a slow-down, or placed back there when heard late
        (`fusion.late_grasp`)."""
        t_g = None if self._held else fu.late_grasp(spans, te, self._holds())
        if t_g is None:
            return self._checked_grasp(spans, te)
        return [Notice(NoticeKind.FAR_FROM_MOTION, te, f"grasp at t={te:.3f} s after the hand "
                       f"closed and set off: placed at t={t_g:.3f} s, where it came to rest"),
                *self._checked_grasp(spans, t_g, source="motion")]

    def _checked_grasp(self, spans: np.ndarray, te: float, *, source: str = "voice",
                       flagged: bool = False) -> Output:
        """A grasp whose reach is first checked for a whole cycle that was not heard: placed
        from the motion where the hand's aperture shows it, else reported, and that motion
        not learned as the reach."""
        if self._held:
            return self._grasp(te, source=source, flagged=flagged)
        cycle = fu.unheard_pick_and_place(spans, self._phase_start(), te, self._holds())
        if cycle is not None:
            return [*self._completed_cycle(*cycle),
                    *self._checked_grasp(spans, te, source=source, flagged=flagged)]
        if not (n := fu.unheard_cycle(spans, self._phase_start(), te)):
            return self._grasp(te, source=source, flagged=flagged)
        return [self._unheard(n, te, f"the grasp at t={te:.3f} s", "not learned as its reach"),
                *self._grasp(te, source=source, flagged=flagged, reach=False)]

    def _motion_grasp(self, spans: np.ndarray, te: float) -> float | None:
        """For a release heard near a slow-down without a grasp: where the motion places the
        grasp (`fusion.missing_grasp`), if inside the current phase."""
        if not fu.near_slowdown(te, spans):
            return None
        t_g = fu.missing_grasp(spans, te)
        return t_g if t_g is not None and t_g > self._t_phase else None

    def _completed_cycle(self, t_grasp: float, t_release: float) -> Output:
        return [self._completed("grasp", t_grasp), *self._grasp(t_grasp, source="motion"),
                self._completed("release", t_release),
                *self._release(t_release, source="motion")]

    def _unheard_at_end(self) -> Output:
        """The stream's end after a release (or a whole stream without a word heard): the
        cycles the motion shows, completed where the aperture shows them, else reported."""
        out: Output = []
        spans, closed = self._slowdowns(), self._holds()
        while cycle := fu.unheard_pick_and_place(spans, self._phase_start(), self._t_now, closed):
            out += self._completed_cycle(*cycle)
        if n := fu.unheard_cycle(spans, self._phase_start(), self._t_now):
            out.append(self._unheard(n, self._t_now, "the end", "not learned"))
        return out

    def _unheard(self, n: int, t: float, until: str, what: str) -> Notice:
        t0 = self._phase_start()
        return Notice(NoticeKind.UNHEARD_CYCLE, t, f"the hand slowed {n} times between "
                      f"t={t0:.3f} s and {until}: a whole cycle without a word heard, "
                      f"{what}; say grasp and release again")

    def _phase_start(self) -> float:
        """The current phase's start: its event, or the first state kept before any."""
        if np.isfinite(self._t_phase) or not self._states:
            return self._t_phase
        return self._states[0].t

    def _end_move(self, t_motion: float | None) -> Output:
        """The move ended without a release near a slow-down: the motion's release, else the
        far one heard during it (flagged), else nothing."""
        if t_motion is not None:
            return [self._completed("release", t_motion), *self._release(t_motion,
                                                                         source="motion")]
        if self._far_release is not None:
            return self._release(self._far_release, flagged=True)
        return []

    def _completed(self, word: str, t: float) -> Notice:
        return Notice(NoticeKind.MOTION_COMPLETED, t, f"{word} not heard: placed at "
                      f"t={t:.3f} s from the hand's slow-down (cycle {self._cycle})")

    def _slowdowns(self) -> np.ndarray:
        """Slow-downs of the smoothed speed over the tracked states kept."""
        ts, valid, _ = self._arrays()
        run = np.flatnonzero(valid)
        if run.size < self.cfg.min_samples:
            return np.empty((0, 4))
        pos = np.array([self._states[i].pos for i in run])
        return fu.slowdowns(ts[run], fu.smoothed_speed(ts[run], pos))

    def _apertures(self) -> tuple[np.ndarray, np.ndarray]:
        """Times and thumb-index apertures of the tracked states kept."""
        ts, valid, _ = self._arrays()
        run = np.flatnonzero(valid)
        lm = np.array([self._states[i].landmarks for i in run]).reshape(-1, 21, 3)
        return ts[run], apertures_m(lm)

    def _holds(self) -> np.ndarray:
        """Where the hand was closed, from the aperture of the tracked states kept."""
        return fu.holds(*self._apertures())

    def _let_go(self, te: float, t_release: float, t_grasp: float) -> bool:
        """Whether the hand opened between a place and a pick found in the move that ends at
        the release heard at `te` (`fusion.let_go`)."""
        ts, ap = self._apertures()
        return fu.let_go(ap[(ts >= self._t_phase) & (ts <= te)],
                         ap[(ts > t_release) & (ts < t_grasp)], self._open_m)

    def _closes_at(self, te: float) -> bool:
        """Whether the hand closed near a grasp heard at `te` (`fusion.closes_near`), against
        its closed aperture in the last cycle and its open one in this reach."""
        ts, ap = self._apertures()
        return fu.closes_near(ap[np.abs(ts - te) <= fu.NEAR_S], self._closed_m,
                              self._open_in_reach(ts, ap, te))

    def _open_in_reach(self, ts: np.ndarray, ap: np.ndarray, te: float) -> float | None:
        """The hand's open aperture over the reach up to `te` (`fusion.open_aperture`)."""
        return fu.open_aperture(ap[(ts >= self._phase_start()) & (ts <= te)])

    def _grasp(self, te: float, *, source: str = "voice", flagged: bool = False,
               reach: bool = True) -> Output:
        if self._held:
            return [Notice(NoticeKind.DUPLICATE_GRASP, te, f"grasp at t={te:.3f} s while already "
                           f"holding since t={self._t_phase:.3f} s; dropped")]
        out = self._reach(te) if reach else []
        if self.fusion:  # the reach's states go at this grasp; `_let_go` needs its aperture
            self._open_m = self._open_in_reach(*self._apertures(), te)
        out.append(Segment("grasp", te, te, self._cycle, source=source, flagged=flagged))
        self._held, self._t_phase, self._truncated = True, te, False
        self._far_release = self._far_grasp = None
        return out

    def _reach(self, te: float) -> Output:
        """The reach that ends at a grasp at `te`: from the phase's start, or from the hand's
        latest track start after it."""
        ts, valid, measured = self._arrays()
        w = np.flatnonzero((ts >= self._t_phase) & (ts <= te))
        lost = w[~valid[w]]
        run = w[w > lost[-1]] if lost.size else w
        before = np.flatnonzero(ts < self._t_phase)
        continuous = not lost.size and before.size > 0 and bool(valid[before[-1]])
        if not run.size:
            return [Notice(NoticeKind.NO_TRACK, te, f"grasp at t={te:.3f} s with no hand "
                           f"track: no reach in cycle {self._cycle}")]
        t_start = self._t_phase if continuous else float(ts[run[0]])
        return self._continuous(("reach",), ts, measured, run, t_start, te)

    def _release(self, te: float, *, source: str = "voice", flagged: bool = False) -> Output:
        if not self._held:
            self._t_phase, self._truncated = te, False
            return [Notice(NoticeKind.RELEASE_WITHOUT_GRASP, te, f"release at t={te:.3f} s "
                           f"without a grasp; cycle {self._cycle} restarts here")]
        out: Output = []
        ts, valid, measured = self._arrays()
        run = np.flatnonzero((ts >= self._t_phase) & (ts <= te) & valid)
        edges = np.r_[self._t_phase, ts[run], te]
        gap = float(np.max(np.diff(edges)))
        if run.size and gap > self.cfg.max_gap_s:
            out.append(Notice(NoticeKind.TRACK_GAP, te, f"hand track missing for {gap:.2f} s "
                              f"between grasp and release: no move/position in cycle "
                              f"{self._cycle}"))
        elif not run.size:
            out.append(Notice(NoticeKind.NO_TRACK, te, f"no hand track between grasp and release: "
                              f"no move/position in cycle {self._cycle}"))
        else:
            out += self._continuous(("move", "position"), ts, measured, run, self._t_phase, te)
        if self.fusion:  # for the next reach's grasp (`_closes_at`)
            ts_a, ap = self._apertures()
            self._closed_m = fu.closed_aperture(ap[(ts_a >= self._t_phase) & (ts_a <= te)])
        out.append(Segment("release", te, te, self._cycle, source=source, flagged=flagged))
        self._cycle += 1
        self._held, self._t_phase, self._truncated = False, te, False
        self._far_release = self._far_grasp = None
        return out

    def _continuous(
        self, labels: tuple[MtmLabel, ...], ts: np.ndarray, measured: np.ndarray, run: np.ndarray,
        t_start: float, t_end: float,
    ) -> Output:
        """Smooth the samples `run` and emit them as one segment, or split as move/position."""
        if run.size < self.cfg.min_samples:
            return [Notice(NoticeKind.TOO_FEW_SAMPLES, t_end, f"{run.size} tracked samples for "
                           f"{'/'.join(labels)} in cycle {self._cycle}; not emitted")]
        t_s = ts[run]
        pos, vel = rts_smooth(t_s, np.array([self._states[i].pos for i in run]), measured[run],
                              self.cfg.smooth_accel_std, self.cfg.smooth_meas_std_m)
        c = self._cycle
        if len(labels) == 1:
            return [Segment(labels[0], t_start, t_end, c, t_s, pos, vel)]
        n = len(t_s)
        k = split_index(np.linalg.norm(vel, axis=1), self.cfg.prominence_frac)
        k = min(max(k, 1), n - 2)  # both parts keep at least two samples
        t_split = float(t_s[k])
        first, second = slice(0, k + 1), slice(k, n)
        return [
            Segment(labels[0], t_start, t_split, c, t_s[first], pos[first], vel[first]),
            Segment(labels[1], t_split, t_end, c, t_s[second], pos[second], vel[second]),
        ]

    def _arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """History as arrays: times, valid (a finite tracked point), measured (not coasting)."""
        n = len(self._states)
        ts = np.fromiter((s.t for s in self._states), float, n)
        valid = np.fromiter((_tracked(s) for s in self._states), bool, n)
        coasting = np.fromiter((s.coasting for s in self._states), bool, n)
        return ts, valid, valid & ~coasting

    def _prune(self, out: Output) -> None:
        """Keep the current phase (and the state just before it), at most `max_window_s`."""
        limit = self._t_now - self.cfg.max_window_s
        states = self._states
        while len(states) > 1 and states[1].t <= self._t_phase:
            states.popleft()
        if limit > self._t_phase and states and states[0].t < limit:
            if not self._truncated:
                self._truncated = True
                out.append(Notice(NoticeKind.WINDOW_TRUNCATED, self._t_now, f"phase longer than "
                                  f"{self.cfg.max_window_s:.0f} s: only its last part is kept"))
            while states and states[0].t < limit:
                states.popleft()


def _tracked(s: HandState) -> bool:
    return bool(s.valid and np.isfinite(s.pos).all())
