"""`open_voice`: specs, bundle defaults, engine choice, and errors before anything opens."""

from __future__ import annotations

import dataclasses
import logging

import pytest

from lfd_daemon.config import Config, VoiceConfig, config_from_dict
from lfd_daemon.errors import ConfigError, DeviceError, InputError
from lfd_daemon.voice.stream import engine_name, open_voice, parse_spec


def _cfg(**kw) -> Config:
    return dataclasses.replace(Config(), voice=dataclasses.replace(VoiceConfig(), **kw))


def test_parse_spec() -> None:
    assert parse_spec("none").kind == "none"
    assert parse_spec("mic").device is None and parse_spec("mic:3").device == "3"
    assert parse_spec("a/b.WAV").kind == "wav"
    assert parse_spec("t.jsonl").kind == parse_spec("t.csv").kind == "transcript"
    with pytest.raises(InputError, match="expected mic"):
        parse_spec("a.mp3")


def test_bundle_defaults(tmp_path) -> None:
    tr = tmp_path / "transcript.csv"
    tr.write_text("t,word\n1.0,grasp\n2.5,release\n")
    cfg = _cfg()
    s = open_voice(None, cfg, None, tr, audio_offset_s=-0.3)
    assert [(e.word, e.t) for e in s] == [("grasp", 1.0), ("release", 2.5)]
    assert s.description.startswith("transcript")
    assert list(open_voice(None, cfg)) == [] and open_voice("none", cfg).description == "none"
    with pytest.raises(InputError, match="audio file not found"):
        open_voice(None, cfg, tmp_path / "audio.wav", tr)  # audio wins over the transcript
    s = open_voice(None, _cfg(engine="transcript"), tmp_path / "audio.wav", tr)
    assert len(list(s)) == 2


def test_auto_engine_is_logged(caplog) -> None:
    caplog.set_level(logging.INFO, logger="lfd_daemon.voice.stream")
    assert engine_name(VoiceConfig()) == "pocketsphinx"
    assert engine_name(VoiceConfig(vosk_model="/m")) == "vosk"
    assert engine_name(VoiceConfig(engine="pocketsphinx", vosk_model="/m")) == "pocketsphinx"
    msgs = [r.getMessage() for r in caplog.records]
    assert "voice: engine auto → pocketsphinx for audio (no Vosk model set)" in msgs
    assert any("auto → vosk" in m and "/m" in m for m in msgs)


@pytest.mark.parametrize("kw, msg", [
    ({"debounce_s": -1.0}, "voice.debounce_s = -1.0: must be in"),
    ({"chunk_s": 0.0}, "voice.chunk_s = 0.0: must be in"),
    ({"mic_queue": 0}, "voice.mic_queue = 0: must be in"),
    ({"language": "fr"}, "voice.language = 'fr': no keywords for it"),
    ({"pocketsphinx_thresholds": {"grasp": 2.0}}, "voice.pocketsphinx_thresholds = .*: must be in"),
])
def test_config_errors_are_found_when_the_config_loads(kw, msg) -> None:
    """Before any device or model opens (they used to be found by open_voice, after the camera)."""
    with pytest.raises(ConfigError, match=msg):
        config_from_dict({"voice": kw})


def test_a_language_without_keywords_is_refused_by_open_voice_too(tmp_path) -> None:
    wav = tmp_path / "a.wav"
    wav.write_bytes(b"")
    with pytest.raises(ConfigError, match="no keywords for language 'fr'"):
        open_voice(str(wav), _cfg(language="fr"))


def test_missing_vosk_model_names_path_and_remedy(tmp_path) -> None:
    wav = tmp_path / "a.wav"
    wav.write_bytes(b"")
    for model, why in ((tmp_path / "nope", "does not exist"), (tmp_path, "is not a Vosk model")):
        with pytest.raises(ConfigError) as e:
            open_voice(str(wav), _cfg(engine="vosk", vosk_model=str(model)))
        assert str(model) in str(e.value) and why in str(e.value)
        assert "lfd-daemon models fetch vosk-en-small" in str(e.value)


def test_unknown_pocketsphinx_threshold_key(tmp_path) -> None:
    wav = tmp_path / "a.wav"
    wav.write_bytes(b"")
    with pytest.raises(ConfigError, match="grasp\\(9\\)"):
        open_voice(str(wav), _cfg(pocketsphinx_thresholds={"grasp(9)": 1e-20}))


def test_microphone_that_cannot_open_is_a_device_error() -> None:
    with pytest.raises(DeviceError, match="microphone"):
        open_voice("mic:lfd-no-such-device", _cfg())


def test_worker_thread_delivers_events_and_errors(tmp_path) -> None:
    tr = tmp_path / "t.csv"
    tr.write_text("t,word\n1.0,grasp\n2.5,release\n")
    got: list = []
    open_voice(str(tr), _cfg()).start_thread(got.append).join(5)
    assert [e.word for e in got] == ["grasp", "release"]
    bad = tmp_path / "bad.csv"
    bad.write_text("t,word\n1.0,grasp\n")
    s = open_voice(str(bad), _cfg())
    errors: list = []
    s.start_thread(lambda ev: 1 / 0, errors.append).join(5)
    assert len(errors) == 1 and isinstance(errors[0], ZeroDivisionError)


def test_audio_offset_applies_to_the_bundles_own_audio_only(tmp_path, monkeypatch) -> None:
    import numpy as np
    from scipy.io import wavfile

    from lfd_daemon.voice import stream

    wav, other = tmp_path / "audio.wav", tmp_path / "other.wav"
    for p in (wav, other):
        wavfile.write(p, 16000, np.zeros(1600, np.int16))
    seen = []
    real = stream.wav_chunks
    monkeypatch.setattr(stream, "wav_chunks",
                        lambda path, t0, chunk_s: seen.append(t0) or real(path, t0, chunk_s))
    for spec in (None, str(wav), str(other)):
        list(open_voice(spec, _cfg(), wav, None, audio_offset_s=-0.3))
    assert seen == [-0.3, -0.3, 0.0]


def test_a_paced_recording_is_released_ahead_of_its_run_time_until_hurried() -> None:
    """A replay's audio comes on the wall clock `ahead_s` before each chunk's run time (not
    all at the start, where it took a core from the first frames); `hurry` ends the wait."""
    import threading
    import time

    import numpy as np

    from lfd_daemon.voice.stream import paced

    chunks = [(np.zeros(160, np.int16), t) for t in (0.0, 0.2, 0.4, 5.0)]
    hurry = threading.Event()
    t0 = time.monotonic()
    got = []
    for _pcm, t in paced(chunks, 0.1, hurry):
        got.append((t, time.monotonic() - t0))
        if t == 0.4:
            hurry.set()  # the frames ended: the chunk at 5 s comes at once
    assert [t for t, _ in got] == [0.0, 0.2, 0.4, 5.0]
    released = dict(got)
    assert released[0.0] < 0.05 and released[0.2] >= 0.1 - 0.005
    assert 0.3 - 0.005 <= released[0.4] < 0.45
    assert released[5.0] < 0.6
