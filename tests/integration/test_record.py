"""`lfd-daemon record`: conversions between bundle and `.db3`, and the live path (the webcam
class on a video file, paced like a camera; the microphone's own callback fed from a WAV)."""

from __future__ import annotations

import json
import threading
import time
import wave

import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.config import REPO_ROOT, load_config
from lfd_daemon.sources import open_source
from lfd_daemon.sources.record import record
from lfd_daemon.sources.video import WebcamSource
from lfd_daemon.voice.audio import MicSource

DEMO = REPO_ROOT / "recordings" / "synth_demo"
CFG = load_config(None)


def _read(path):
    with open_source(str(path), CFG.camera, max_depth_m=np.inf) as src:
        frames = [(f.t, f.color.copy(), None if f.depth is None else f.depth.copy())
                  for f in src]
        return frames, src.audio_path, src.transcript_path, src.audio_offset_s


def _samples(path) -> np.ndarray:
    with wave.open(str(path)) as w:
        return np.frombuffer(w.readframes(w.getnframes()), np.int16)


def test_bundle_to_db3_and_back_keeps_frames_times_depth_and_sidecars(tmp_path, capsys, figures):
    db3, back = tmp_path / "rec.db3", tmp_path / "back"
    assert main(["record", "--source", str(DEMO), "--out", str(db3), "--duration", "2"]) == 0
    # the span of the frames' times (it was frames / fps: 2.1 s, and 194 s for fps = 0.5)
    assert "31 frames (2.0 s at 15 fps, with depth)" in capsys.readouterr().out
    assert main(["record", "--source", str(db3), "--out", str(back)]) == 0
    assert "31 frames" in capsys.readouterr().out
    orig, audio0, tr0, off0 = _read(DEMO)
    for path, label in ((db3, ".db3"), (back, "bundle again")):
        got, audio, tr, off = _read(path)
        assert len(got) == 31  # t = 0 … 2.0 s at 15 fps
        np.testing.assert_allclose([g[0] for g in got], [o[0] for o in orig[:31]], atol=1e-6)
        diff = []
        for (_, c, d), (_, c0, d0) in zip(got, orig, strict=False):
            np.testing.assert_array_equal(d, d0)  # z16 and FFV1 are lossless
            diff.append(np.abs(c.astype(int) - c0.astype(int)).mean())
        figures.record(f"record {label}: colour mean abs change", max(diff), "levels", "< 3")
        assert max(diff) < 3.0  # only the mp4 re-encoding
        assert np.array_equal(_samples(audio), _samples(audio0))
        assert tr.read_text() == tr0.read_text()
        assert off == pytest.approx(off0)


@pytest.mark.parametrize(("argv", "fragment"), [
    (["--voice", "mic"], "needs a live camera"),
    (["--voice", "talk.wav"], "mic[:device] or none"),
    (["--duration", "-1"], "--duration"),
])
def test_bad_record_arguments(tmp_path, capsys, argv, fragment):
    rc = main(["record", "--source", str(DEMO), "--out", str(tmp_path / "o"), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and fragment.lower() in err[0].lower(), err
    assert not (tmp_path / "o").exists()


def test_no_camera_is_one_line(tmp_path, capfd):
    # capfd: OpenCV's own log lines go to file descriptor 2, past sys.stderr
    assert main(["record", "--source", "webcam:9", "--out", str(tmp_path / "o")]) == 69
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "webcam 9" in err[0]


def test_an_existing_recording_is_never_overwritten(tmp_path, capsys):
    out = tmp_path / "rec"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    assert main(["record", "--source", str(DEMO), "--out", str(out)]) == 2
    assert "exists" in capsys.readouterr().err
    assert (out / "keep.txt").read_text() == "mine"


class _CameraPacedCapture:
    """A video file's capture that grabs no faster than a camera at `fps` delivers."""

    def __init__(self, cap, fps: float) -> None:
        self.cap, self.period, self.next = cap, 1.0 / fps, time.monotonic()
        self.first_grab: float | None = None

    def grab(self) -> bool:
        time.sleep(max(0.0, self.next - time.monotonic()))
        self.next += self.period
        ok = self.cap.grab()
        if self.first_grab is None:
            self.first_grab = time.monotonic()
        return ok

    def __getattr__(self, name):
        return getattr(self.cap, name)


def test_live_camera_and_microphone_share_the_recordings_clock(tmp_path, figures):
    cam = WebcamSource(str(DEMO / "color.mp4"), CFG.camera, None)
    paced = cam.cap = _CameraPacedCapture(cam.cap, 15.0)
    fed = _samples(DEMO / "audio.wav")
    mic = MicSource(None, 0.1, latency_s=0.0)
    block = 1600
    t_audio0 = time.monotonic()

    def feed() -> None:  # what PortAudio would do: a block every 0.1 s, after it is captured
        for k in range(len(fed) // block):
            time.sleep(max(0.0, t_audio0 + (k + 1) * 0.1 - time.monotonic()))
            mic.callback(fed[k * block:(k + 1) * block].reshape(-1, 1), block, None, None)

    feeder = threading.Thread(target=feed)
    feeder.start()
    time.sleep(0.3)  # the camera starts after the microphone
    out = tmp_path / "live"
    with cam:
        s = record(CFG, cam, out, mic=mic, duration_s=2.0, stop=threading.Event())
    feeder.join()
    meta = json.loads((out / "meta.json").read_text())
    expected = t_audio0 - paced.first_grab
    figures.record("record live audio offset error", abs(meta["audio_offset_s"] - expected) * 1e3,
                   "ms", "<= 20")
    assert abs(meta["audio_offset_s"] - expected) <= 0.02
    got, audio, _, off = _read(out)
    assert off == meta["audio_offset_s"] and s.frames == len(got) >= 28
    ts = np.array([g[0] for g in got])
    assert ts[0] == 0.0 and np.all(np.diff(ts) > 0) and ts[-1] <= 2.0
    rec = _samples(audio)
    assert len(rec) >= 2.0 * 16000 and np.array_equal(rec, fed[:len(rec)])  # no sample lost


@pytest.mark.parametrize("name", ["rec", "rec.db3"])
def test_a_recording_stopped_before_its_first_frame_leaves_nothing(tmp_path, name):
    from lfd_daemon.errors import InputError

    stopped = threading.Event()
    stopped.set()
    (tmp_path / "rec.wav").write_bytes(b"someone else's")  # not ours to delete (bundle case)
    out = tmp_path / name
    with open_source(str(DEMO), CFG.camera) as src:
        if name.endswith(".db3"):
            (tmp_path / "rec.wav").unlink()
        with pytest.raises(InputError, match="no frame"):
            record(CFG, src, out, mic=None, duration_s=None, stop=stopped)
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == ([] if name.endswith(".db3") else ["rec.wav"]), left


def test_a_db3_never_overwrites_its_sidecars(tmp_path, capsys):
    (tmp_path / "rec.wav").write_bytes(b"keep")
    assert main(["record", "--source", str(DEMO), "--out", str(tmp_path / "rec.db3")]) == 2
    assert "rec.wav exists" in capsys.readouterr().err
    assert (tmp_path / "rec.wav").read_bytes() == b"keep"
