"""Synthetic RGB-D + audio recordings with ground truth (`lfd-daemon synth`).

One seed fixes everything: the camera, the scene, the path, the artefact episodes, the
speech. Independent random streams (numpy SeedSequence.spawn) keep them apart, so a shorter
clip of the same seed is a prefix of the longer one.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import wave
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lfd_daemon import quaternion as quat
from lfd_daemon.config import SynthConfig
from lfd_daemon.errors import InputError
from lfd_daemon.messages import Intrinsics
from lfd_daemon.perception.orientation import hand_frames, is_right_hand
from lfd_daemon.synth import path as pth
from lfd_daemon.synth import truth as tr
from lfd_daemon.synth.audio import Soundtrack, make_soundtrack
from lfd_daemon.synth.photo import INDEX_TIP, HandCutout, load_cutout
from lfd_daemon.synth.pinch import (
    ABDUCT_RAD,
    CLOSED_GAP,
    FLEX_RAD,
    MAX_STRETCH,
    PinchSchedule,
    PinchWarp,
    pinch_warp,
    pinched_landmarks,
    sample_schedule,
)
from lfd_daemon.synth.render import (
    HandPose,
    apply_map,
    background,
    homography,
    render,
    similarity,
    surface_depth,
)
from lfd_daemon.synth.scene import Scene, make_scene
from lfd_daemon.voice.dsp import FS_HZ

GENERATOR = "lfd-daemon synth"
HAND_SIZE_DEFINITION = "wrist (landmark 0) to middle-finger MCP (landmark 9), metres"
HAND_FRAME_DEFINITION = ("lfd_daemon.perception.orientation.hand_frames: x wrist → middle MCP, "
                         "z the palm normal, y = z × x; hand frame → camera frame C")
APERTURE_DEFINITION = "|landmarks_xyz[4] - landmarks_xyz[8]|: thumb tip to index tip, metres, C"
_TRIES = 60
DEPTH_SCALE = 0.001  # millimetres, as RealSense z16


@dataclass(frozen=True)
class SynthSpec:
    photo: Path
    cfg: SynthConfig
    hand_size_m: float
    seed: int = 0
    duration_s: float | None = None  # clip the recording to its first seconds
    audio: bool = True
    turn: bool = False  # the hand turns (±60° in the image, ±25° out of it); orientation truth
    pinch: bool = False  # thumb and index close at each grasp, open after release; aperture truth
    path: str = "pick-place"  # or a free-form motion: s | c | line (path.py)


@dataclass(frozen=True, eq=False)
class Synthetic:
    """A planned recording: its truth is known before any frame is drawn."""

    spec: SynthSpec
    intrinsics: Intrinsics
    t: np.ndarray  # (N,) frame times
    truth: dict[str, Any]
    soundtrack: Soundtrack | None
    _cut: HandCutout
    _plan: pth.Plan
    _bg: tuple[np.ndarray, np.ndarray]
    _episodes: tuple[pth.Episode, ...]
    _frame_seed: np.random.SeedSequence
    _pinch: tuple[PinchWarp, np.ndarray] | None = None  # the warp, openness per frame

    def frames(self) -> Iterator[tuple[float, np.ndarray, np.ndarray]]:
        """(t, colour BGR uint8, depth float32 metres) per frame, drawn as they are asked for."""
        rng = np.random.default_rng(self._frame_seed)
        n = len(self.t)
        masks = pth.episode_masks(self._episodes, n)
        offsets = np.zeros((n, 2))
        for e in self._episodes:
            if e.kind == "misregistration":
                offsets[e.first : e.last + 1] = e.offset_px
        tips = pth.position(self._plan, self.t)
        rolls = pth.roll_rad(self._plan, self.t)
        quats = _plane_quats(self._plan, self.t)
        for i, t in enumerate(self.t):
            pose = HandPose(tips[i], float(rolls[i]), self._plan.tilt_rad, quats[i])
            cut = self._cut if self._pinch is None else self._pinch[0].at(self._pinch[1][i])
            r = render(cut, self.intrinsics, *self._bg, pose, rng,
                       hand_size_m=self.spec.hand_size_m, noise_mm=self.spec.cfg.depth_noise_mm,
                       visible=not masks["no_hand"][i], depth_offset_px=tuple(offsets[i]),
                       tip_dropout=bool(masks["dropout"][i]))
            yield float(t), np.ascontiguousarray(r.rgb[..., ::-1]), r.depth_m


def intrinsics_for(cfg: SynthConfig, rng: np.random.Generator) -> Intrinsics:
    """Square pixels from the field of view; the principal point a little off centre, as in a
    real camera's calibration. Float32 values, as librealsense stores them, so the truth,
    the bundle and the `.db3` carry identical intrinsics."""
    f = 0.5 * cfg.width / np.tan(np.radians(cfg.hfov_deg) / 2.0)
    cx = (cfg.width - 1) / 2.0 + float(rng.uniform(-2.0, 2.0))
    cy = (cfg.height - 1) / 2.0 + float(rng.uniform(-2.0, 2.0))
    f32 = [float(np.float32(v)) for v in (f, round(cx, 3), round(cy, 3))]
    return Intrinsics(f32[0], f32[0], f32[1], f32[2], cfg.width, cfg.height)


def plan(spec: SynthSpec) -> Synthetic:
    """Everything but the pixels: camera, scene, path, episodes, soundtrack and the truth."""
    cfg = spec.cfg
    if cfg.cycles < 1:
        raise InputError("--cycles must be at least 1")
    if spec.path not in pth.PATHS:
        raise InputError(f"--path {spec.path!r}: expected one of {', '.join(pth.PATHS)}")
    if cfg.fps <= 0 or cfg.width < 64 or cfg.height < 64:
        raise InputError("fps must be positive and the image at least 64×64")
    if not 0.3 <= cfg.distance_m <= 3.0:
        raise InputError(f"--distance {cfg.distance_m} m: expected 0.3 to 3 m")
    if spec.pinch and spec.path != "pick-place":
        raise InputError("--pinch closes the hand at each grasp: it needs --path pick-place")
    # spawn(7)[:5] equals spawn(5): the turn's and the pinch's streams leave every other one
    s_cam, s_scene, s_path, s_frames, s_audio, s_turn, s_pinch = np.random.SeedSequence(
        spec.seed).spawn(7)
    k = intrinsics_for(cfg, np.random.default_rng(s_cam))
    spread = pth.DEPTH_SPREAD * cfg.distance_m + 0.03  # picks and places, plus the lift
    z_near, z_far = cfg.distance_m - spread, cfg.distance_m + spread
    max_hand_px = k.fx * spec.hand_size_m / z_near
    extend = int(1.2 * np.hypot(cfg.width, cfg.height) * z_far / z_near)
    cut = load_cutout(spec.photo, max_hand_px=max_hand_px, extend_px=extend)

    r_scene = np.random.default_rng(s_scene)
    scene = make_scene(k, float(np.radians(r_scene.uniform(15.0, 25.0))),
                       cfg.distance_m + 0.25 + float(r_scene.uniform(0.0, 0.1)),
                       cfg.distance_m + 0.9 + float(r_scene.uniform(0.0, 0.3)))
    bg = background(k, scene, r_scene)

    offsets_m = (cut.landmarks_px - cut.landmarks_px[INDEX_TIP]) * spec.hand_size_m / cut.hand_px
    r_path = np.random.default_rng(s_path)
    turn = pth.sample_turn(np.random.default_rng(s_turn)) if spec.turn else None
    extent = {"max_roll": pth.MAX_TURN_ROLL} if turn else {}
    motion = None
    for _ in range(_TRIES):
        if spec.path != "pick-place":
            cand = pth.sample_motion(k, spec.path, cfg.distance_m, scene.up, r_path)
        else:
            try:
                kp = pth.sample_keypoints(k, offsets_m, cfg.distance_m, cfg.cycles, scene.up,
                                          r_path, **extent)
            except ValueError:
                continue
            cand = pth.build_plan(kp, scene.up, r_path)
        t = pth.frame_times(cand, cfg.fps)
        if spec.pinch:
            openness = _schedule(cand, np.random.default_rng(s_pinch)).openness(t)
        if turn is not None or spec.pinch:
            cand = dataclasses.replace(cand, turn=turn)
            lm = _pinched(cut, openness) if spec.pinch else None
            fits = _inside(k, _landmarks(cut, k, cand, t, spec.hand_size_m, lm)[0])
        else:
            fits = pth.fits(k, pth.position(cand, t), pth.roll_rad(cand, t), offsets_m)
        if fits:
            motion = cand
            break
    if motion is None:
        raise InputError(f"the hand of {spec.photo.name} does not fit a {cfg.width}×{cfg.height} "
                         f"image at {cfg.distance_m} m: use a larger --distance or --size")
    t_all = pth.frame_times(motion, cfg.fps)
    tips = pth.position(motion, t_all)
    image_vel = np.gradient(pth.project(k, tips), t_all, axis=0)
    if motion.curve is not None:
        episodes = pth.place_motion_episodes(
            motion, cfg.fps, r_path, dropout_s=cfg.dropout_s, misreg_s=cfg.misregistration_s,
            misreg_px=cfg.misregistration_px, image_vel=image_vel)
    else:
        episodes = pth.place_episodes(
            motion, cfg.fps, r_path, dropout_s=cfg.dropout_s, misreg_s=cfg.misregistration_s,
            no_hand_s=cfg.no_hand_s, misreg_px=cfg.misregistration_px, image_vel=image_vel)
    t = pth.frame_times(motion, cfg.fps, spec.duration_s)
    n = len(t)
    episodes = tuple(pth.Episode(e.kind, e.first, min(e.last, n - 1), e.t_start,
                                 min(e.last, n - 1) / cfg.fps, e.offset_px)
                     for e in episodes if e.first < n)

    sound = None
    keywords = [(w, ts) for c in range(len(motion.grasp_t))
                for w, ts in (("grasp", motion.grasp_t[c]), ("release", motion.release_t[c]))]
    keywords = [(w, ts) for w, ts in keywords if ts < t[-1]]
    if spec.audio:
        sound = make_soundtrack(keywords, float(t[-1]) + 0.3, np.random.default_rng(s_audio),
                                snr_db=cfg.snr_db)
        onsets = [w.t_start for w in sound.words if w.keyword]
    else:
        onsets = [ts for _, ts in keywords]
    pinch = None
    if spec.pinch:
        pinch = (pinch_warp(cut), _schedule(motion, np.random.default_rng(s_pinch)).openness(t))
    truth = _truth(spec, k, scene, cut, motion, t, episodes, sound, onsets,
                   None if pinch is None else pinch[1])
    return Synthetic(spec, k, t, truth, sound, cut, motion, bg, episodes, s_frames, pinch)


def _schedule(motion: pth.Plan, rng: np.random.Generator) -> PinchSchedule:
    reach = [(p.t_start, p.t_end) for p in motion.phases if p.label == "reach"]
    return sample_schedule(reach, motion.grasp_t, motion.release_t, rng)


def _pinched(cut: HandCutout, openness: np.ndarray) -> np.ndarray:
    """(N, 21, 2) cut-out landmarks of the pinching hand per frame."""
    return np.stack([pinched_landmarks(cut.landmarks_px, float(s), cut.hand_px)
                     for s in openness])


def _plane_quats(motion: pth.Plan, t: np.ndarray) -> list[np.ndarray | None]:
    """Per frame the turning hand plane's rotation, or None (a flat, upright cut-out)."""
    if motion.turn is None:
        return [None] * len(t)
    return list(pth.turn_quats(motion.turn, t))


def _inside(k: Intrinsics, px: np.ndarray, margin_px: float = 4.0) -> bool:
    return bool(np.all((px >= margin_px) & (px <= np.array([k.width, k.height]) - 1 - margin_px)))


def hand_frame_truth(cut: HandCutout, quats: np.ndarray) -> np.ndarray:
    """(N, 4) hand frames in C of the turning photo plane: the frame that
    `perception.orientation` gives on the photo's own landmarks laid flat (x right, y down),
    turned with the plane; handedness as MediaPipe labels the photo."""
    flat = np.zeros((1, 21, 3))
    flat[0, :, :2] = cut.landmarks_px - cut.landmarks_px[INDEX_TIP]
    own = hand_frames(flat / cut.hand_px, is_right_hand(cut.handedness))[0]
    return quat.mul(quats, own)


def _landmarks(cut: HandCutout, k: Intrinsics, motion: pth.Plan, t: np.ndarray,
               hand_size_m: float, cut_px: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Image pixels and C positions (N, 21, ...) of the landmarks; `cut_px` (N, 21, 2) are
    per-frame cut-out landmarks (a pinching hand), else the photo's."""
    tips = pth.position(motion, t)
    rolls = pth.roll_rad(motion, t)
    quats = _plane_quats(motion, t)
    px = np.empty((len(t), 21, 2))
    xyz = np.empty((len(t), 21, 3))
    for i in range(len(t)):
        c = cut if cut_px is None else dataclasses.replace(cut, landmarks_px=cut_px[i])
        M = (similarity(c, k, tips[i], float(rolls[i]), hand_size_m) if quats[i] is None
             else homography(c, k, tips[i], quats[i], hand_size_m))
        p = apply_map(M, c.landmarks_px)
        pose = HandPose(tips[i], float(rolls[i]), motion.tilt_rad, quats[i])
        z = surface_depth(p, k, pose, p)
        px[i] = p
        xyz[i] = np.column_stack([(p - (k.cx, k.cy)) / (k.fx, k.fy) * z[:, None], z])
    return px, xyz


def _segments(motion: pth.Plan, t: np.ndarray, onsets: list[float]) -> tuple[list, str]:
    """Segments as the segmenter defines them, on the noise-free path (DESIGN.md)."""
    from lfd_daemon.segmentation import move_position_boundary

    out: list[dict[str, Any]] = []
    start = 0.0
    for c in range(len(onsets) // 2 + len(onsets) % 2):
        g = onsets[2 * c]
        out.append({"label": "reach", "t_start": start, "t_end": g, "cycle": c})
        out.append({"label": "grasp", "t": g, "cycle": c})
        if 2 * c + 1 >= len(onsets):
            break
        r = onsets[2 * c + 1]
        ts = t[(t >= g) & (t <= r)]
        b = move_position_boundary(ts, pth.position(motion, ts))
        out.append({"label": "move", "t_start": g, "t_end": b, "cycle": c})
        out.append({"label": "position", "t_start": b, "t_end": r, "cycle": c})
        out.append({"label": "release", "t": r, "cycle": c})
        start = r
    return out, "lfd_daemon.segmentation.move_position_boundary"


def _truth(spec: SynthSpec, k: Intrinsics, scene: Scene, cut: HandCutout, motion: pth.Plan,
           t: np.ndarray, episodes: tuple[pth.Episode, ...], sound: Soundtrack | None,
           onsets: list[float], openness: np.ndarray | None = None) -> dict[str, Any]:
    cfg = spec.cfg
    lm = None if openness is None else _pinched(cut, openness)
    px, xyz = _landmarks(cut, k, motion, t, spec.hand_size_m, lm)
    masks = pth.episode_masks(episodes, len(t))
    segments, rule = _segments(motion, t, onsets)

    def ep(e: pth.Episode) -> dict[str, Any]:
        d = {"first_frame": e.first, "last_frame": e.last, "t_start": round(e.t_start, 6),
             "t_end": round(e.t_end, 6)}
        if e.kind == "misregistration":
            d["offset_px"] = [round(v, 3) for v in e.offset_px]
        return d

    d = {
        "format": tr.FORMAT,
        "version": tr.VERSION,
        "generator": GENERATOR,
        "seed": spec.seed,
        "photo": {"file": cut.name, "landmarks": cut.landmark_source,
                  "index_tip_visible": cut.index_tip_visible},
        "tracked_point": "index_tip",
        "tracked_landmark": INDEX_TIP,
        "hand_size_m": spec.hand_size_m,
        "hand_size_definition": HAND_SIZE_DEFINITION,
        "intrinsics": {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "width": k.width,
                       "height": k.height, "dist": list(k.dist), "model": "pinhole"},
        "fps": cfg.fps,
        "depth_scale": DEPTH_SCALE,
        "depth_noise_mm": cfg.depth_noise_mm,
        "depth_noise_model": "sigma_m = depth_noise_mm * 1e-3 * z_m**2",
        "scene": {"pitch_deg": round(float(np.degrees(scene.pitch_rad)), 6),
                  "table_below_camera_m": round(scene.height_m, 6),
                  "wall_ahead_m": round(scene.wall_m, 6),
                  "up_in_camera": [round(v, 9) for v in scene.up]},
        "audio_offset_s": None if sound is None else round(sound.offset_s, 9),
        "keywords": [] if sound is None else [
            {"word": w.word, "t_start": round(w.t_start, 6), "t_end": round(w.t_end, 6),
             "voice": w.voice} for w in sound.words if w.keyword],
        "segments": [{k2: (round(v, 6) if isinstance(v, float) else v) for k2, v in s.items()}
                     for s in segments],
        "move_position_rule": rule,
        "phases": [{"label": p.label, "t_start": round(p.t_start, 6),
                    "t_end": round(p.t_end, 6), "cycle": p.cycle}
                   for p in motion.phases if p.t_start <= t[-1]],
        "episodes": {kind: [ep(e) for e in episodes if e.kind == kind]
                     for kind in pth.EPISODE_KINDS},
        "frames": tr.frames_json(t, px, xyz, ~masks["no_hand"]),
    }
    if motion.turn is not None:
        turn = motion.turn
        d["orientation"] = {
            "hand_frame": HAND_FRAME_DEFINITION,
            "handedness_mediapipe": ("Left", "Right")[cut.handedness],
            "plane_rotation": "R_x(tilt_x) R_y(tilt_y) R_z(roll), about the tip",
            "roll_deg": {"mean": round(float(np.degrees(turn.roll[0])), 6),
                         "amplitude": round(float(np.degrees(turn.roll[1])), 6),
                         "period_s": round(turn.roll[2], 6), "phase_rad": round(turn.roll[3], 6)},
            **{name: {"amplitude_deg": round(float(np.degrees(p[0])), 6),
                      "period_s": round(p[1], 6), "phase_rad": round(p[2], 6)}
               for name, p in (("tilt_x", turn.tilt_x), ("tilt_y", turn.tilt_y))},
        }
        d["frames"]["hand_quat_wxyz"] = tr.rounded(
            quat.continuous(hand_frame_truth(cut, pth.turn_quats(turn, t))), 9)
    if openness is not None:
        d["pinch"] = {
            "aperture": APERTURE_DEFINITION,
            "warp": ("lfd_daemon.synth.pinch: index flexed by flex_rad (MCP, PIP, DIP) × (1 - "
                     "openness), foreshortened in the photo plane, and turned abduct_rad × (1 - "
                     "openness) towards the thumb; thumb turned about its CMC and lengthened (at "
                     "most max_stretch) towards closed_gap hand sizes beside the closed index "
                     "tip; depth stays the flat hand's"),
            "flex_rad": [float(v) for v in FLEX_RAD],
            "abduct_rad": ABDUCT_RAD,
            "max_stretch": MAX_STRETCH,
            "closed_gap_hand_sizes": CLOSED_GAP,
        }
        d["frames"]["openness"] = tr.rounded(openness, 6)
        d["frames"]["aperture_m"] = tr.rounded(np.linalg.norm(xyz[:, 4] - xyz[:, 8], axis=1), 6)
    if motion.curve is not None:
        d["motion"] = _motion_truth(motion.curve)
    return d


MOTION_SAMPLES = 201


def _motion_truth(c: pth.Curve) -> dict[str, Any]:
    """The demonstration's curve and the true shape it varies (path.py)."""
    u = np.linspace(0.0, 1.0, MOTION_SAMPLES)
    return {
        "path": c.path,
        "definition": ("p(u) = start + u chord + amplitude |chord| shape(u) across + "
                       "sum_j sin(j pi u) noise_m[j-1], u = min_jerk((t - t_start) / "
                       "duration_s); shape: s sin(2 pi u), c sin(pi u), line 0"),
        "t_start": round(c.t0, 6),
        "duration_s": round(c.T, 6),
        "start_m": tr.rounded(c.start_m, 9),
        "goal_m": tr.rounded(c.start_m + c.chord_m, 9),
        "across": tr.rounded(c.across, 9),
        "amplitude": round(c.amplitude, 9),
        "amplitude_nominal": pth.NOMINAL_AMPLITUDE[c.path],
        "noise_m": tr.rounded(c.noise_m, 9),
        "true_path_xyz": tr.rounded(
            c.at_progress(u, pth.NOMINAL_AMPLITUDE[c.path], noise=False), 9),
        "path_xyz": tr.rounded(c.at_progress(u), 9),
    }


def write_wav(path: Path, pcm: np.ndarray) -> None:
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(FS_HZ)
        w.writeframes(np.asarray(pcm, "<i2").tobytes())


def write_transcript(path: Path, sound: Soundtrack) -> None:
    with open(path, "w", newline="") as f:
        out = csv.writer(f, lineterminator="\n")
        out.writerow(["t", "word"])
        for w in sound.words:
            out.writerow([f"{w.t_start:.4f}", w.word])


def sidecars(recording: Path) -> dict[str, Path]:
    """Files written with a recording: inside a bundle, or beside `X.db3` as `X.*`."""
    if recording.suffix == ".db3":
        return {"truth": tr.truth_path(recording), "audio": recording.with_suffix(".wav"),
                "transcript": recording.with_suffix(".transcript.csv"),
                "meta": recording.with_suffix(".meta.json")}
    return {"truth": recording / "truth.json", "audio": recording / "audio.wav",
            "transcript": recording / "transcript.csv"}


def write(syn: Synthetic, outs: list[Path]) -> list[Path]:
    """Write the recording to each of `outs` (at most one bundle directory and one `.db3`)
    from one rendering, each with its truth and audio; returns every file written. All or
    nothing: everything is written into staging places and renamed in at the end."""
    from lfd_daemon.files import staged_dir, staged_files
    from lfd_daemon.sources.bundle import FILES

    with contextlib.ExitStack() as stack:
        staged = {o: (stack.enter_context(staged_files(o.parent)) / o.name if o.suffix == ".db3"
                      else stack.enter_context(staged_dir(o, FILES)))
                  for o in outs}
        _write(syn, [staged[o] for o in outs])
    written: list[Path] = []
    for out in outs:
        files = sidecars(out)
        if syn.soundtrack is not None:
            written += [files["audio"], files["transcript"]] + (
                [files["meta"]] if "meta" in files else [])
        written += [out, files["truth"]]
    return written


def _write(syn: Synthetic, outs: list[Path]) -> None:
    from lfd_daemon.files import atomic_write_json
    from lfd_daemon.sources.bundle import BundleWriter, sidecar_meta
    from lfd_daemon.sources.rs_writer import write_db3

    fps, k = syn.spec.cfg.fps, syn.intrinsics
    db3 = [o for o in outs if o.suffix == ".db3"]
    meta = {"synthetic": True, "truth": "truth.json", "seed": syn.spec.seed,
            "photo": syn.truth["photo"]["file"]}
    bundles = [BundleWriter(o, fps, k, depth_scale=DEPTH_SCALE, generator=GENERATOR,
                            extra_meta=meta) for o in outs if o.suffix != ".db3"]

    def frames() -> Iterator[tuple[float, np.ndarray, np.ndarray]]:
        for f in syn.frames():
            for b in bundles:
                b.write(*f)
            yield f

    if db3:
        write_db3(db3[0], frames(), k, fps, depth_scale=DEPTH_SCALE)
    else:
        for _ in frames():
            pass
    offset = 0.0 if syn.soundtrack is None else syn.soundtrack.offset_s
    for b in bundles:
        b.close(audio_offset_s=offset)
    for out in outs:
        files = sidecars(out)
        if syn.soundtrack is not None:
            write_wav(files["audio"], syn.soundtrack.pcm)
            write_transcript(files["transcript"], syn.soundtrack)
            if "meta" in files:  # a .db3 keeps the audio clock in X.meta.json
                atomic_write_json(files["meta"], sidecar_meta(offset, GENERATOR))
        tr.dump(syn.truth, files["truth"])
