"""`open_voice`: a voice spec (or a bundle's own audio/transcript) → a stream of VoiceEvents.

Specs (DESIGN.md): `mic[:DEVICE]`, a `.wav` path, a transcript (`.csv`/`.jsonl`), `none`.
Without a spec a bundle's audio is spotted with the configured engine (its transcript when
the engine is `transcript` or there is no audio). Everything is checked before a device or
model opens; errors are ConfigError/InputError/DeviceError (exit 2).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from lfd_daemon.config import Config, VoiceConfig, expand
from lfd_daemon.errors import ConfigError, InputError
from lfd_daemon.messages import VoiceEvent
from lfd_daemon.voice.audio import Chunk, MicSource, wav_chunks
from lfd_daemon.voice.dsp import FS_HZ
from lfd_daemon.voice.engine_transcript import TRANSCRIPT_SUFFIXES, transcript_events
from lfd_daemon.voice.keywords import KeywordSet
from lfd_daemon.voice.spotter import KeywordSpotter

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class VoiceSpec:
    """What to listen to: kind is mic, wav, transcript or none."""

    kind: str
    path: Path | None = None
    device: str | None = None


def parse_spec(spec: str) -> VoiceSpec:
    s = spec.strip()
    if s == "none":
        return VoiceSpec("none")
    if s == "mic" or s.startswith("mic:"):
        return VoiceSpec("mic", device=s[4:] or None)
    p = Path(s).expanduser()
    if p.suffix.lower() == ".wav":
        return VoiceSpec("wav", p)
    if p.suffix.lower() in TRANSCRIPT_SUFFIXES:
        return VoiceSpec("transcript", p)
    raise InputError(f"voice spec {spec!r}: expected mic[:DEVICE], a .wav file, a transcript "
                     "(.csv t,word or .jsonl) or none")


def keyword_set(vc: VoiceConfig) -> KeywordSet:
    try:
        return KeywordSet.from_map(vc.keywords, vc.language)
    except ValueError as e:
        raise ConfigError(f"voice.keywords: {e}") from None


def engine_name(vc: VoiceConfig) -> str:
    """The audio engine: `auto` (and `transcript`, given audio) is vosk when a model is
    configured, else pocketsphinx."""
    if vc.engine in ("vosk", "pocketsphinx", "enrolled"):
        return vc.engine
    name = "vosk" if vc.vosk_model else "pocketsphinx"
    log.info("voice: engine %s → %s for audio (%s)", vc.engine, name,
             f"voice.vosk_model = {vc.vosk_model}" if vc.vosk_model else "no Vosk model set")
    return name


ENGINES = ("vosk", "pocketsphinx", "enrolled")


def make_spotter(vc: VoiceConfig, engine: str | None = None, vosk_model: object | None = None
                 ) -> KeywordSpotter:
    """The configured audio engine, loaded and checked (model, vocabulary, dictionary);
    `vosk_model` reuses an already loaded `vosk.Model`. With `voice.enrollment` set, a Vosk
    or pocketsphinx engine's keywords are kept only where the enrollment hears them too."""
    engine = engine or engine_name(vc)
    spotter = _engine(vc, engine, vosk_model)
    if engine == "enrolled" or not vc.enrollment:
        return spotter
    from lfd_daemon.voice.confirm import ConfirmedSpotter

    log.info("voice: %s keywords are confirmed by the enrollment %s", engine, vc.enrollment)
    return ConfirmedSpotter(spotter, _engine(vc, "enrolled"), vc.debounce_s, vc.min_conf)


def _engine(vc: VoiceConfig, engine: str, vosk_model: object | None = None) -> KeywordSpotter:
    kws = keyword_set(vc)
    if engine == "vosk":
        from lfd_daemon.voice.engine_vosk import VoskSpotter

        return VoskSpotter(kws, expand(vc.vosk_model) if vc.vosk_model else "",
                           vc.vosk_fillers.get(vc.language, ()), vc.vosk_partial_hold_s,
                           vc.debounce_s, vc.min_conf, model=vosk_model)
    if engine == "pocketsphinx":
        from lfd_daemon.voice.engine_pocketsphinx import PocketsphinxSpotter

        return PocketsphinxSpotter(kws, vc.pocketsphinx_thresholds, vc.debounce_s, vc.min_conf,
                                   vc.pocketsphinx_pronunciations,
                                   vc.pocketsphinx_min_duration_s, vc.pocketsphinx_min_prob)
    if engine == "enrolled":
        from lfd_daemon.voice.engine_enrolled import EnrolledSpotter
        from lfd_daemon.voice.enrollment import load

        if not vc.enrollment:
            raise ConfigError("voice engine 'enrolled' needs voice.enrollment, a file made by "
                              "`lfd-daemon voice enroll`")
        return EnrolledSpotter(load(expand(vc.enrollment)), vc.debounce_s, vc.min_conf)
    raise ConfigError(f"voice engine {engine!r}: valid are {', '.join(ENGINES)}")


def spot(spotter: KeywordSpotter, chunks: Iterable[Chunk],
         on_chunk: Callable[[float], None] | None = None,
         stop: threading.Event | None = None) -> Iterator[VoiceEvent]:
    """Feed chunks as a microphone would and yield each event as soon as it is found.

    `on_chunk(t_after)` is told the run time after each chunk (latency measurements); a set
    `stop` ends the stream before the next chunk (no flush: the run is over).
    """
    for pcm, t0 in chunks:
        if stop is not None and stop.is_set():
            return
        events = spotter.feed(pcm, t0)
        if on_chunk is not None:
            on_chunk(t0 + len(pcm) / FS_HZ)
        yield from events
    yield from spotter.flush()


def paced(chunks: Iterable[Chunk], ahead_s: float, hurry: threading.Event) -> Iterator[Chunk]:
    """A recording's chunks released on the wall clock from the first one, each `ahead_s`
    before its run time: a replay's spotter then works as it would on a microphone, spread
    over the run instead of taking a core while the first frames are tracked, and still
    hears each word before the frames reach it (as `process` does). Once `hurry` is set
    (the frames ended, or the run is closing) the rest comes at once."""
    t_wall0 = time.monotonic()
    for pcm, t0 in chunks:
        hurry.wait(max(t_wall0 + t0 - ahead_s - time.monotonic(), 0.0))
        yield pcm, t0


class VoiceStream:
    """Iterable of VoiceEvents in the order they are found; `close()` stops the spotting (a
    file's within a chunk, a microphone's at once), also from another thread."""

    def __init__(self, description: str, events: Iterator[VoiceEvent],
                 mic: MicSource | None = None, stop: threading.Event | None = None,
                 hurry: threading.Event | None = None) -> None:
        self.description = description
        self._events = events
        self._mic = mic
        self._stop = stop
        self._hurry = hurry

    def __iter__(self) -> Iterator[VoiceEvent]:
        return self._events

    def hurry(self) -> None:
        """A paced recording's remaining audio at once (its frames have ended)."""
        if self._hurry is not None:
            self._hurry.set()

    def close(self) -> None:
        self.hurry()
        if self._stop is not None:
            self._stop.set()
        if self._mic is not None:
            self._mic.close()

    def start_thread(self, on_event: Callable[[VoiceEvent], None],
                     on_error: Callable[[BaseException], None] | None = None,
                     on_end: Callable[[], None] | None = None) -> threading.Thread:
        """Spot in a worker thread of its own (the live daemon's way), calling `on_event`
        for each event and `on_end` once the stream ends; an exception ends the thread and
        goes to `on_error` (logged if None), so the thread never dies silently."""

        def work() -> None:
            try:
                for ev in self:
                    on_event(ev)
                if on_end is not None:
                    on_end()
            except BaseException as e:  # handed over, not swallowed
                if on_error is None:
                    log.exception("voice: %s stopped", self.description)
                else:
                    on_error(e)

        t = threading.Thread(target=work, name="voice", daemon=True)
        t.start()
        return t

    def __enter__(self) -> VoiceStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _same_file(a: Path | None, b: Path | None) -> bool:
    return a is not None and b is not None and a.expanduser().resolve() == Path(b).resolve()


def open_voice(spec: str | None, cfg: Config, bundle_audio_path: Path | None = None,
               bundle_transcript_path: Path | None = None, audio_offset_s: float = 0.0,
               paced_ahead_s: float | None = None) -> VoiceStream:
    """The voice events of a run, on the run clock.

    `spec` is `--voice` (None: the bundle's own audio or transcript). The bundle's audio
    starts at run time `audio_offset_s` (its `meta.json`), also when given as `--voice`;
    any other WAV at 0; a transcript's times are used as they are; a microphone is on
    `time.monotonic()`. Iterating yields events as the audio is consumed (a file streams as
    fast as the engine runs, or paced `paced_ahead_s` ahead of the run clock (a replay);
    events come within about a second of their onset, in order of emission); a
    microphone's stream ends at `close()`.
    """
    vc = cfg.voice
    if spec is None:
        if vc.engine == "transcript" or bundle_audio_path is None:
            if bundle_transcript_path is not None:
                vs = VoiceSpec("transcript", Path(bundle_transcript_path))
            elif bundle_audio_path is not None:
                raise ConfigError("voice.engine = 'transcript' but the bundle has no transcript")
            else:
                vs = VoiceSpec("none")
        else:
            vs = VoiceSpec("wav", Path(bundle_audio_path))
    else:
        vs = parse_spec(spec)
        if vs.kind == "wav" and not _same_file(vs.path, bundle_audio_path):
            audio_offset_s = 0.0  # the offset belongs to the bundle's own audio only
    kws = keyword_set(vc)
    if vs.kind == "none":
        log.info("voice: none")
        return VoiceStream("none", iter(()))
    if vs.kind == "transcript":
        assert vs.path is not None
        events = list(transcript_events(vs.path, kws, vc.debounce_s, vc.min_conf))
        log.info("voice: transcript %s, %d keyword events", vs.path, len(events))
        return VoiceStream(f"transcript {vs.path}", iter(events))
    if vs.kind == "wav":
        assert vs.path is not None
        if not vs.path.is_file():
            raise InputError(f"audio file not found: {vs.path}")
        spotter = make_spotter(vc)
        chunks: Iterable[Chunk] = wav_chunks(vs.path, audio_offset_s, vc.chunk_s)
        log.info("voice: %s on %s (t0 = %.3f s)", spotter.engine, vs.path, audio_offset_s)
        stop, hurry = threading.Event(), threading.Event()
        if paced_ahead_s is not None:
            chunks = paced(chunks, paced_ahead_s, hurry)
        return VoiceStream(f"{spotter.engine} {vs.path}", spot(spotter, chunks, stop=stop),
                           stop=stop, hurry=hurry)
    spotter = make_spotter(vc)
    mic = MicSource(vs.device, vc.chunk_s, vc.mic_latency_s, vc.mic_queue).start()
    return VoiceStream(f"{spotter.engine} mic:{vs.device or 'default'}", spot(spotter, mic), mic)
