"""The Rerun logger from two threads at once (the daemon's frame worker and its loop): no
error, a frame index that stays sorted, paired and bounded, and every call in the file."""

from __future__ import annotations

import threading

import numpy as np

from lfd_daemon.config import RerunConfig
from lfd_daemon.logging_rerun import logger as logger_mod
from lfd_daemon.logging_rerun.logger import RunLogger, open_recording
from lfd_daemon.messages import Frame, HandObservation, HandState, Intrinsics, Segment, VoiceEvent

K = Intrinsics.from_fov(16, 12, 60.0)
N_FRAMES, N_EVENTS = 1500, 400


def _frame(i: int) -> tuple[Frame, HandObservation, HandState, np.ndarray]:
    t = i / 30.0
    nan = np.full((21, 3), np.nan)
    frame = Frame(i, t, np.zeros((12, 16, 3), np.uint8), "rgb", None, K)
    obs = HandObservation(i, t, False, nan[:, :2], nan, nan, 0.0, -1, "none", np.ones(21))
    state = HandState(i, t, True, np.array([0.0, 0.0, 0.6]), np.zeros(3), nan, False)
    return frame, obs, state, np.full(3, np.nan)


def test_two_writers_share_the_logger(tmp_path, monkeypatch):
    import rerun as rr

    monkeypatch.setattr(logger_mod, "FRAME_INDEX_MAX", 300)
    rec = open_recording(tmp_path / "run.rrd")
    log = RunLogger(rec, RerunConfig())
    log.log_static(np.eye(4))
    errors: list[BaseException] = []
    start = threading.Barrier(2)
    index_ok: list[bool] = []

    def frames() -> None:
        try:
            start.wait()
            for i in range(N_FRAMES):
                log.log_frame(*_frame(i))
        except BaseException as e:
            errors.append(e)

    def events() -> None:
        try:
            start.wait()
            rng = np.random.default_rng(3)
            for k in range(N_EVENTS):
                t = float(rng.uniform(0, N_FRAMES / 30.0))
                if k % 2:
                    log.log_voice(VoiceEvent("grasp", t, t + 0.2, t, 0.9, "test"))
                else:
                    log.log_segment(Segment("grasp", t, t))
                with log._lock:  # what `at` bisects is always a paired, sorted index
                    index_ok.append(len(log._frame_t) == len(log._frame_i)
                                    and log._frame_t == sorted(log._frame_t))
        except BaseException as e:
            errors.append(e)

    threads = [threading.Thread(target=frames), threading.Thread(target=events)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(60.0)
    rec.flush()
    assert not errors, errors
    assert len(index_ok) == N_EVENTS and all(index_ok)
    assert len(log._frame_t) <= 300 and log._frame_i[-1] == N_FRAMES - 1  # bounded, newest kept
    df = rr.dataframe.load_recording(str(tmp_path / "run.rrd"))
    view = df.view(index="log_time", contents="/voice/**")
    texts = view.select().read_all().column("/voice/words:Text").to_pylist()
    assert sum(v is not None for v in texts) == N_EVENTS // 2
