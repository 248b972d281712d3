"""`truth.json` of a synthetic recording: what the scene really was, frame by frame.

Schema (docs/bundle.md, "truth.json"): per-frame times, the tracked point (index tip, landmark
8) in camera frame C and in pixels, all 21 landmarks, the hand-visible flag, for a turning
hand its frame's orientation, for a pinching hand its openness and thumb-index aperture; the
artefact episodes; keyword onsets and ends; the designed phases and the segments as the segmenter
defines them on the noise-free path; and what made it (photo, seed, hand size, intrinsics).
`load_truth` reads it back as arrays, for the accuracy tests.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lfd_daemon.errors import InputError
from lfd_daemon.messages import Intrinsics
from lfd_daemon.synth.path import EPISODE_KINDS

FORMAT = "lfd-synth-truth"
VERSION = 1


@dataclass(frozen=True)
class KeywordTruth:
    word: str
    t_start: float  # onset, run clock (s)
    t_end: float
    voice: str


@dataclass(frozen=True)
class EpisodeTruth:
    kind: str  # dropout | misregistration | no_hand
    first_frame: int
    last_frame: int  # inclusive
    t_start: float  # time of the first frame
    t_end: float  # time of the last frame
    offset_px: tuple[float, float] = (0.0, 0.0)  # misregistration: depth shift against colour


@dataclass(frozen=True, eq=False)
class Truth:
    """Ground truth as arrays; N frames. Boolean arrays flag each frame's episodes."""

    t: np.ndarray  # (N,) s
    tip_xyz: np.ndarray  # (N, 3) m in C
    tip_px: np.ndarray  # (N, 2)
    landmarks_px: np.ndarray  # (N, 21, 2)
    landmarks_xyz: np.ndarray  # (N, 21, 3)
    hand_visible: np.ndarray  # (N,) bool
    dropout: np.ndarray  # (N,) bool: fingertip depth missing, hand in view
    misregistered: np.ndarray  # (N,) bool: hand shifted in depth against colour
    no_hand: np.ndarray  # (N,) bool
    episodes: tuple[EpisodeTruth, ...]
    keywords: tuple[KeywordTruth, ...]
    segments: tuple[dict[str, Any], ...]  # as segments.json: label, t_start/t_end or t, cycle
    phases: tuple[dict[str, Any], ...]  # the designed motion pieces
    intrinsics: Intrinsics
    fps: float
    hand_size_m: float
    depth_noise_mm: float  # σ(z) = depth_noise_mm · z² (z in m)
    audio_offset_s: float | None
    photo: str
    seed: int
    meta: dict[str, Any]  # everything else in the file (scene, generator, ...)
    hand_quat: np.ndarray | None = None  # (N, 4) wxyz hand frame → C (`synth --turn` only)
    aperture_m: np.ndarray | None = None  # (N,) thumb tip → index tip (`synth --pinch` only)
    openness: np.ndarray | None = None  # (N,) 1 the photo's open hand, 0 pinched (`--pinch`)


def truth_path(recording: str | Path) -> Path:
    """Where the truth of a recording lives: `DIR/truth.json`, or `X.truth.json` beside `X.db3`."""
    p = Path(recording)
    if p.is_dir():
        return p / "truth.json"
    if p.suffix == ".json":
        return p
    return p.with_suffix(".truth.json")


def load_truth(path: str | Path) -> Truth:
    """Read a truth file (or the truth of a bundle directory or `.db3`)."""
    f = truth_path(path)
    try:
        d = json.loads(f.read_text())
    except FileNotFoundError:
        raise InputError(f"no truth file at {f}") from None
    except (OSError, ValueError) as e:
        raise InputError(f"cannot read truth file {f}: {e}") from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        fmt = d.get("format") if isinstance(d, dict) else None
        raise InputError(f"{f} is not a synthetic truth file (format {fmt!r})")
    try:
        return _truth_from(d)
    except (KeyError, TypeError, IndexError, ValueError) as e:
        raise InputError(f"{f}: malformed truth ({type(e).__name__}: {e})") from None


def _truth_from(d: dict) -> Truth:
    fr = d["frames"]
    n = len(fr["t"])
    eps = tuple(EpisodeTruth(kind, e["first_frame"], e["last_frame"], e["t_start"], e["t_end"],
                             tuple(e.get("offset_px", (0.0, 0.0))))
                for kind in EPISODE_KINDS for e in d["episodes"][kind])
    flags = {k: np.zeros(n, bool) for k in EPISODE_KINDS}
    for e in eps:
        flags[e.kind][e.first_frame : e.last_frame + 1] = True
    k = d["intrinsics"]
    known = {"frames", "episodes", "keywords", "segments", "phases", "intrinsics", "fps",
             "hand_size_m", "depth_noise_mm", "audio_offset_s", "photo", "seed"}
    return Truth(
        t=np.asarray(fr["t"], float),
        tip_xyz=np.asarray(fr["tip_xyz"], float).reshape(n, 3),
        tip_px=np.asarray(fr["tip_px"], float).reshape(n, 2),
        landmarks_px=np.asarray(fr["landmarks_px"], float).reshape(n, 21, 2),
        landmarks_xyz=np.asarray(fr["landmarks_xyz"], float).reshape(n, 21, 3),
        hand_visible=np.asarray(fr["hand_visible"], bool),
        dropout=flags["dropout"],
        misregistered=flags["misregistration"],
        no_hand=flags["no_hand"],
        episodes=eps,
        keywords=tuple(KeywordTruth(w["word"], w["t_start"], w["t_end"], w.get("voice", ""))
                       for w in d["keywords"]),
        segments=tuple(d["segments"]),
        phases=tuple(d["phases"]),
        intrinsics=Intrinsics(k["fx"], k["fy"], k["cx"], k["cy"], k["width"], k["height"],
                              tuple(k.get("dist", (0.0,) * 5))),
        fps=float(d["fps"]),
        hand_size_m=float(d["hand_size_m"]),
        depth_noise_mm=float(d["depth_noise_mm"]),
        audio_offset_s=d.get("audio_offset_s"),
        photo=d["photo"]["file"],
        seed=int(d["seed"]),
        meta={key: v for key, v in d.items() if key not in known},
        hand_quat=(np.asarray(fr["hand_quat_wxyz"], float).reshape(n, 4)
                   if "hand_quat_wxyz" in fr else None),
        aperture_m=np.asarray(fr["aperture_m"], float) if "aperture_m" in fr else None,
        openness=np.asarray(fr["openness"], float) if "openness" in fr else None,
    )


def rounded(a: np.ndarray, nd: int) -> list:
    return np.round(np.asarray(a, float), nd).tolist()


def frames_json(t: np.ndarray, lm_px: np.ndarray, lm_xyz: np.ndarray, visible: np.ndarray,
                tip: int = 8) -> dict[str, Any]:
    """The per-frame part: micrometres and millipixels are far below any error measured."""
    return {
        "t": rounded(t, 6),
        "tip_xyz": rounded(lm_xyz[:, tip], 6),
        "tip_px": rounded(lm_px[:, tip], 3),
        "hand_visible": [bool(v) for v in visible],
        "landmarks_px": rounded(lm_px, 3),
        "landmarks_xyz": rounded(lm_xyz, 6),
    }


def dump(d: dict[str, Any], path: Path) -> None:
    """Write atomically, keys in a stable order, so the same seed gives the same bytes."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(d, indent=None, separators=(",", ":")) + "\n")
    tmp.replace(path)
