"""`lfd-daemon voice spot|enroll`: the keyword spotter alone, and per-user enrollment.

`spot FILE.wav` prints one JSON line per event (word, spoken, t_start, t_end, conf, engine):
also how a user checks their microphone setup on a recording of themselves.
`enroll --out F` records 3-5 takes of each spoken keyword of `voice.language` from the
microphone (prompts and a level meter), or reads them from `--from DIR` (one subdirectory per
spoken form, `DIR/<form>/*.wav`), and writes the enrollment file for `engine = "enrolled"`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from lfd_daemon.errors import DeviceError, InputError

TAKE_S = 2.0  # microphone recording per take
MIC_ATTEMPTS = 3  # a bad microphone take is asked for again this often


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("voice", help="spot keywords in a WAV file; enroll a user's keywords",
                       description=__doc__)
    vsub = p.add_subparsers(dest="voice_command", metavar="ACTION", parser_class=type(p))
    vsub.required = True
    s = vsub.add_parser("spot", help="events of the spotter on a WAV file, as JSON lines")
    s.add_argument("wav", type=Path, metavar="FILE.wav")
    s.add_argument("--config", help="TOML file merged over configs/default.toml")
    s.add_argument("--engine", help="vosk, pocketsphinx or enrolled instead of the configured")
    s.set_defaults(func=run_spot)
    e = vsub.add_parser("enroll", help="record or read takes of each keyword → enrollment file")
    e.add_argument("--out", type=Path, required=True, metavar="F", help="enrollment file")
    e.add_argument("--from", dest="from_dir", type=Path, metavar="DIR",
                   help="takes as DIR/<spoken form>/*.wav instead of the microphone")
    e.add_argument("--takes", type=int, default=4, help="takes per keyword from the mic (3-5)")
    e.add_argument("--device", help="microphone (name or index; default: the system's)")
    e.add_argument("--config", help="TOML file merged over configs/default.toml")
    e.set_defaults(func=run_enroll)


def run_spot(args: argparse.Namespace) -> int:
    from lfd_daemon.config import load_config
    from lfd_daemon.voice.audio import wav_chunks
    from lfd_daemon.voice.stream import make_spotter, spot

    vc = load_config(args.config).voice
    if not args.wav.is_file():
        raise InputError(f"audio file not found: {args.wav}")
    chunks = wav_chunks(args.wav, 0.0, vc.chunk_s)
    first = next(chunks, None)  # a bad WAV fails here, before any engine loads
    if first is None:
        raise InputError(f"{args.wav}: no audio samples")
    spotter = make_spotter(vc, args.engine)

    def all_chunks():
        yield first
        yield from chunks

    for ev in spot(spotter, all_chunks()):
        print(json.dumps({"word": ev.word, "spoken": ev.spoken, "t_start": round(ev.t_start, 3),
                          "t_end": round(ev.t_end, 3), "conf": round(ev.conf, 3),
                          "engine": ev.engine}), flush=True)
    return 0


def run_enroll(args: argparse.Namespace) -> int:
    from lfd_daemon.config import load_config
    from lfd_daemon.voice import enrollment
    from lfd_daemon.voice.stream import keyword_set

    if not args.out.parent.is_dir():
        raise InputError(f"--out {args.out}: its directory does not exist")
    kws = keyword_set(load_config(args.config).voice)
    if args.from_dir is not None:
        takes = _takes_from_dir(args.from_dir)
    else:
        if not enrollment.MIN_TAKES <= args.takes <= enrollment.MAX_TAKES:
            raise InputError(f"--takes {args.takes}: must be {enrollment.MIN_TAKES}-"
                             f"{enrollment.MAX_TAKES}")
        takes = _takes_from_mic(list(kws.forms), args.takes, args.device)
    e = enrollment.enroll(takes, kws.forms, kws.language)
    enrollment.save(args.out, e)
    for f in e.forms:
        n = sum(1 for g, _ in e.templates if g == f)
        print(f"{f!r} ({e.forms[f]}): {n} takes, threshold {e.thresholds[f]:.2f}", flush=True)
    print(f"wrote {args.out}; set [voice] engine = \"enrolled\", enrollment = \"{args.out}\"")
    return 0


def _read_wav(path: Path) -> np.ndarray:
    from lfd_daemon.voice.audio import wav_chunks

    parts = [pcm for pcm, _ in wav_chunks(path, 0.0, 1.0)]
    return np.concatenate(parts) if parts else np.zeros(0, np.int16)


def _takes_from_dir(d: Path) -> dict[str, list[tuple[str, np.ndarray]]]:
    if not d.is_dir():
        raise InputError(f"--from {d}: not a directory")
    takes = {}
    for sub in sorted(p for p in d.iterdir() if p.is_dir()):
        wavs = sorted(sub.glob("*.wav"))
        takes[sub.name] = [(str(w), _read_wav(w)) for w in wavs]
    if not takes:
        raise InputError(f"--from {d}: no subdirectories; expected DIR/<spoken form>/*.wav")
    return takes


def _takes_from_mic(forms: list[str], n: int, device: str | None
                    ) -> dict[str, list[tuple[str, np.ndarray]]]:
    from lfd_daemon.voice.enrollment import trim_take

    sd = _sounddevice()
    from lfd_daemon.voice.dsp import FS_HZ

    dev: str | int | None = int(device) if device and device.isdigit() else device
    try:  # before the first prompt: a missing microphone is one line
        sd.check_input_settings(device=dev, samplerate=FS_HZ, channels=1, dtype="int16")
    except (sd.PortAudioError, ValueError) as e:
        raise DeviceError(f"cannot open microphone {device or 'default'}: {e}") from None
    takes: dict[str, list[tuple[str, np.ndarray]]] = {}
    for form in forms:
        takes[form] = []
        for i in range(n):
            label = f"{form!r} take {i + 1}/{n}"
            for attempt in range(MIC_ATTEMPTS):
                print(f"say {form!r} now ({label[len(repr(form)) + 1:]})", file=sys.stderr)
                pcm = _record(sd, dev)
                try:
                    trim_take(pcm, label)
                except InputError as e:
                    if attempt == MIC_ATTEMPTS - 1:
                        raise
                    print(f"  {e}; again", file=sys.stderr)
                    continue
                takes[form].append((label, pcm))
                break
    return takes


def _sounddevice():
    try:
        import sounddevice as sd
    except OSError as e:  # the PortAudio library itself is missing
        raise DeviceError(f"no microphone support: {e} (apt install libportaudio2)") from None
    return sd


def _record(sd, device: str | int | None) -> np.ndarray:
    """TAKE_S of the microphone, with a level meter on stderr while it records."""
    from lfd_daemon.voice.dsp import FS_HZ

    block = FS_HZ // 10
    out = []
    try:
        with sd.InputStream(samplerate=FS_HZ, channels=1, dtype="int16", device=device,
                            blocksize=block) as stream:
            for _ in range(int(TAKE_S * 10)):
                data, _ = stream.read(block)
                pcm = np.array(data[:, 0], np.int16)
                out.append(pcm)
                peak = max(int(np.max(np.abs(pcm.astype(np.int32)))), 1)
                db = 20 * np.log10(peak / 32768)
                bar = "#" * int(max(0.0, db + 60) / 2)
                print(f"\r  level {db:6.1f} dBFS |{bar:<30}|", end="", file=sys.stderr)
    except (sd.PortAudioError, ValueError) as e:
        raise DeviceError(f"cannot open microphone {device or 'default'}: {e}") from None
    finally:
        print(file=sys.stderr)
    return np.concatenate(out)
