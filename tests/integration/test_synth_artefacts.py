"""The synthetic artefacts are real: read back through the `.db3` path (librealsense's player),
the depth noise follows σ(z), flying pixels and holes are there, and the fingertip dropout,
misregistration and no-hand episodes sit in the frames `truth.json` names; the audio holds
the keywords at the stated onsets (by energy onset)."""

from __future__ import annotations

import csv
import wave

import numpy as np
import pytest

from lfd_daemon.cli import main
from lfd_daemon.config import load_config
from lfd_daemon.sources import open_source
from lfd_daemon.synth.depth import sigma_m
from lfd_daemon.synth.scene import Scene, scene_depth
from lfd_daemon.synth.truth import load_truth
from lfd_daemon.voice.dsp import FS_HZ, frame_rms

CAM = load_config(None).camera
PHOTO = "11k_m_dorsal_open.jpg"


@pytest.fixture(scope="module")
def rec(shared, tmp_path_factory):
    """One full pick-and-place cycle at 15 fps, every frame read back from the `.db3`."""
    db3 = tmp_path_factory.mktemp("synth") / "artefacts.db3"
    assert main(["synth", "--photo", str(shared / "photos" / PHOTO), "--out", str(db3),
                 "--seed", "11", "--distance", "0.6"]) == 0
    truth = load_truth(db3)
    with open_source(str(db3), CAM, max_depth_m=10.0) as src:  # no clipping: see the wall
        assert src.truth_path == db3.with_suffix(".truth.json")
        frames = [(f.color.copy(), f.depth.copy()) for f in src]
    assert len(frames) == len(truth.t)
    color = np.stack([c for c, _ in frames])
    depth = np.stack([d for _, d in frames])
    return db3, truth, color, depth


def _hand_box(truth, i: int, margin: int, shape) -> tuple[slice, slice]:
    px = truth.landmarks_px[i]
    x0, y0 = np.floor(px.min(0)).astype(int) - margin
    x1, y1 = np.ceil(px.max(0)).astype(int) + margin
    return slice(max(y0, 0), min(y1, shape[0])), slice(max(x0, 0), min(x1, shape[1]))


def _scene(truth):
    s = truth.meta["scene"]
    scene = Scene(np.radians(s["pitch_deg"]), s["table_below_camera_m"], s["wall_ahead_m"])
    return scene_depth(truth.intrinsics, scene)[0]


def test_depth_noise_follows_sigma_of_z(rec, figures):
    _, truth, _, depth = rec
    clean = _scene(truth)
    # The static scene, away from the hand: no-hand frames whole, other frames off the hand.
    keep = np.zeros(depth.shape, bool)
    for i in range(len(depth)):
        keep[i] = True
        if not truth.no_hand[i]:
            keep[i][_hand_box(truth, i, 60, depth.shape[1:])] = False
            top = int(truth.landmarks_px[i, :, 1].min()) - 60
            keep[i][max(top, 0):] = False  # and the arm below it
    keep &= depth > 0
    z = np.broadcast_to(clean, depth.shape)[keep]
    r = (depth - clean)[keep]
    bins = np.arange(0.6, 2.4, 0.2)
    checked = 0
    for lo, hi in zip(bins[:-1], bins[1:], strict=True):
        m = (z >= lo) & (z < hi)
        if m.sum() < 20000:
            continue
        zc = np.median(z[m])
        want = np.sqrt(sigma_m(zc, truth.depth_noise_mm) ** 2 + 0.001**2 / 12)  # + 1 mm steps
        got = np.std(r[m])
        figures.record(f"depth noise at {zc:.2f} m", got * 1e3, "mm", f"{want * 1e3:.2f} ± 10 %")
        assert got == pytest.approx(want, rel=0.1)
        assert abs(np.mean(r[m])) < 0.2 * want, "unbiased"
        checked += 1
    assert checked >= 3, "the scene spans table and wall depths"


def test_flying_pixels_on_the_silhouette_and_random_holes(rec, figures):
    _, truth, _, depth = rec
    clean = _scene(truth)
    flying = []
    for i in np.flatnonzero(truth.hand_visible):
        box = _hand_box(truth, i, 10, depth.shape[1:])
        d, bg = depth[i][box], clean[box]
        z_hand = truth.tip_xyz[i, 2]
        between = (d > z_hand + 0.05) & (d < bg - 0.05)
        flying.append(between.sum())
    holes = (depth == 0).mean()
    figures.record("flying pixels per frame", np.median(flying), "px")
    figures.record("depth holes", holes * 100, "%")
    assert np.median(flying) >= 10
    assert 0.005 < holes < 0.05


def _tip_sample_px(truth, i: int) -> np.ndarray:
    lm = truth.landmarks_px[i]
    return lm[8] + 0.25 * (lm[7] - lm[8])


def test_fingertip_depth_missing_exactly_in_the_dropout_frames(rec, figures):
    _, truth, _, depth = rec
    assert truth.dropout.sum() * (1 / truth.fps) >= 0.3
    readable = np.zeros(len(depth), bool)
    for i in np.flatnonzero(truth.hand_visible & ~truth.misregistered):
        u, v = np.rint(_tip_sample_px(truth, i)).astype(int)
        patch = depth[i, v - 1:v + 2, u - 1:u + 2]
        readable[i] = (np.abs(patch - truth.tip_xyz[i, 2]) < 0.02).any()
    in_ep = truth.dropout
    others = truth.hand_visible & ~truth.misregistered & ~in_ep
    figures.record("tip depth readable in dropout frames", readable[in_ep].mean() * 100, "%")
    figures.record("tip depth readable elsewhere", readable[others].mean() * 100, "%")
    assert not readable[in_ep].any()
    assert readable[others].mean() > 0.95


def _masks(truth, color, depth, i: int, bg_color: np.ndarray):
    colour_mask = (np.abs(color[i].astype(int) - bg_color).max(axis=2) > 40)
    depth_mask = (depth[i] > 0) & (np.abs(depth[i] - truth.tip_xyz[i, 2]) < 0.06)
    box = _hand_box(truth, i, 40, depth.shape[1:])
    return colour_mask[box], depth_mask[box]


def test_misregistration_shifts_the_hand_in_depth_where_truth_says(rec, figures):
    _, truth, color, depth = rec
    bg_color = color[np.flatnonzero(truth.no_hand)[0]].astype(int)
    shifts = []
    for i in np.flatnonzero(truth.hand_visible):
        cm, dm = _masks(truth, color, depth, i, bg_color)
        yc, xc = np.nonzero(cm)
        yd, xd = np.nonzero(dm)
        top = yc.min()  # the fingers: the arm runs out of the window, so compare the top part
        sel_c = yc < top + 25
        top_d = yd.min()
        sel_d = yd < top_d + 25
        shifts.append((xd[sel_d].mean() - xc[sel_c].mean(), top_d - top))
    shifts = np.array(shifts)
    vis = np.flatnonzero(truth.hand_visible)
    mis = truth.misregistered[vis]
    eps = [e for e in truth.episodes if e.kind == "misregistration"]
    assert len(eps) == 1 and 20 <= np.hypot(*eps[0].offset_px) <= 30
    err_in = np.linalg.norm(shifts[mis] - np.array(eps[0].offset_px), axis=1)
    err_out = np.linalg.norm(shifts[~mis], axis=1)
    figures.record("misregistration shift error", np.median(err_in), "px", "<= 3")
    figures.record("registered frames' shift", np.median(err_out), "px", "<= 2")
    assert np.median(err_in) <= 3 and np.percentile(err_in, 90) <= 5
    assert np.median(err_out) <= 2 and (err_out > 10).mean() < 0.02


def test_no_hand_frames_show_the_scene_alone(rec):
    _, truth, color, depth = rec
    idx = np.flatnonzero(truth.no_hand)
    assert len(idx) / truth.fps >= 0.15
    bg = color[idx[0]].astype(int)
    for i in idx:  # colour: sensor noise only (σ = 2 levels); depth: nothing at the hand's
        assert (np.abs(color[i].astype(int) - bg).max(axis=2) > 40).sum() == 0
        assert (np.abs(depth[i] - truth.tip_xyz[i, 2]) < 0.03).mean() < 0.005
    for i in (idx[0] - 1, idx[-1] + 1):  # the hand is there just before and just after
        assert (np.abs(color[i].astype(int) - bg).max(axis=2) > 40).sum() > 500


def test_keywords_are_spoken_at_the_stated_onsets(rec, figures):
    db3, truth, _, _ = rec
    with wave.open(str(db3.with_suffix(".wav"))) as w:
        assert (w.getframerate(), w.getnchannels(), w.getsampwidth()) == (FS_HZ, 1, 2)
        pcm = np.frombuffer(w.readframes(w.getnframes()), "<i2")
    rms = frame_rms(pcm)
    frame_s = 0.01
    t_rms = truth.audio_offset_s + (np.arange(len(rms)) + 0.5) * frame_s
    words = {w.word for w in truth.keywords}
    assert words == {"grasp", "release"}
    errs = []
    for kw in truth.keywords:
        floor = np.median(rms[(t_rms > kw.t_start - 0.14) & (t_rms < kw.t_start - 0.04)])
        peak = rms[(t_rms > kw.t_start) & (t_rms < kw.t_end)].max()
        assert peak > 10 * floor, "the keyword stands out of the room noise"
        after = np.flatnonzero((t_rms > kw.t_start - 0.1) & (rms > 3 * floor))
        onset = t_rms[after[0]] - 0.5 * frame_s
        errs.append(onset - kw.t_start)
    figures.record("keyword energy onset error", np.max(np.abs(errs)) * 1e3, "ms", "<= 30")
    assert np.max(np.abs(errs)) <= 0.03
    with open(db3.with_suffix(".transcript.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    said = {r["word"]: float(r["t"]) for r in rows if r["word"] in words}
    for kw in truth.keywords:
        assert said[kw.word] == pytest.approx(kw.t_start, abs=1e-3)
    assert len(rows) > len(truth.keywords), "the keywords sit inside other speech"
