"""`lfd-daemon report RUN_DIR`: PNG figures of a run, of the kinds in the source paper.

trajectory_x.png   the tracked point's X (base frame) with grasp/release markers and segments
speed_split.png    hand speed between grasp and release, split into move and position
skill_<name>.png   each learned DMP beside its demonstration, adapted to three new goals
move_final_velocity.png   the move DMP adapted to three final velocities
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from lfd_daemon.errors import InputError
from lfd_daemon.session.runfiles import TRAJECTORY_COLUMNS, TRAJECTORY_HEADER

SEGMENT_COLORS = {"reach": "tab:blue", "move": "tab:green", "position": "tab:orange"}
EVENT_COLORS = {"grasp": "tab:red", "release": "tab:purple"}
GOAL_OFFSETS_M = ((0.0, 0.0, 0.0), (0.05, 0.05, 0.0), (-0.05, 0.08, 0.0), (0.05, -0.05, 0.05))


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="PNG figures of a run directory")
    p.add_argument("run_dir", metavar="RUN_DIR", help="a directory written by process or run")
    p.set_defaults(func=run)


def _read_trajectory(path: Path) -> Any:
    import numpy as np

    if not path.is_file():
        raise InputError(f"run file missing: {path}")
    with open(path) as f:
        header = f.readline().strip().split(",")
        has_rows = bool(f.readline().strip())
    if header != TRAJECTORY_HEADER.split(","):
        raise InputError(f"{path}: header {','.join(header)!r}, expected {TRAJECTORY_HEADER}")
    if not has_rows:
        raise InputError(f"{path}: no rows")
    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as e:
        raise InputError(f"{path}: {e}") from None
    if data.shape[1] != TRAJECTORY_COLUMNS:
        raise InputError(f"{path}: expected rows of {TRAJECTORY_COLUMNS} numbers")
    return data


def _read_segments(path: Path) -> list[dict[str, Any]]:
    if not path.is_file():
        raise InputError(f"run file missing: {path}")
    try:
        segments = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise InputError(f"{path}: {e}") from None
    if not isinstance(segments, list) or not all(_segment_ok(s) for s in segments):
        raise InputError(f"{path}: expected a list of {{label, t_start, t_end}} / {{label, t}}")
    return segments


def _segment_ok(s: Any) -> bool:
    def num(k: str) -> bool:
        return isinstance(s.get(k), int | float) and math.isfinite(s[k])

    return isinstance(s, dict) and isinstance(s.get("label"), str) and (
        num("t") or (num("t_start") and num("t_end") and s["t_start"] <= s["t_end"]))


def run(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import numpy as np

    from lfd_daemon.config import load_config
    from lfd_daemon.skills import load_task

    run_dir = Path(args.run_dir)
    if not run_dir.is_dir():
        raise InputError(f"run directory not found: {run_dir}")
    traj = _read_trajectory(run_dir / "trajectory.csv")
    segments = _read_segments(run_dir / "segments.json")
    skills_path = run_dir / "skills.json"
    task = load_task(skills_path) if skills_path.is_file() else None
    T = task.T_base_cam if task is not None else np.array(load_config().calibration.T_base_camera)

    written = [
        _plot_trajectory(run_dir, traj, segments, T),
        _plot_speed(run_dir, traj, segments, load_config().segmentation),
    ]
    if task is not None:
        written += _plot_skills(run_dir, task)
    for path in written:
        print(path)
    return 0


def _spans(ax: Any, segments: list[dict[str, Any]], labels: bool) -> None:
    for s in segments:
        if "t" in s and s["label"] in EVENT_COLORS:
            ax.axvline(s["t"], color=EVENT_COLORS[s["label"]], ls="--", lw=1.2,
                       label=s["label"] if labels else None)
        elif "t_start" in s:
            ax.axvspan(s["t_start"], s["t_end"], color=SEGMENT_COLORS.get(s["label"], "0.8"),
                       alpha=0.15, label=s["label"] if labels else None)


def _dedup_legend(ax: Any) -> None:
    handles, names = ax.get_legend_handles_labels()
    seen = dict(zip(names, handles, strict=True))
    ax.legend(seen.values(), seen.keys(), loc="best", fontsize=8)


def _plot_trajectory(run_dir: Path, traj: Any, segments: list[dict[str, Any]], T: Any) -> Path:
    import matplotlib.pyplot as plt

    x_w = traj[:, 1:4] @ T[:3, :3].T + T[:3, 3]
    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.plot(traj[:, 0], x_w[:, 0], "k-", lw=1.2, label="index tip X")
    _spans(ax, segments, labels=True)
    ax.set(xlabel="t (s)", ylabel="X in base frame (m)", title="Tracked point and MTM segments")
    _dedup_legend(ax)
    return _save(fig, run_dir / "trajectory_x.png")


def _plot_speed(run_dir: Path, traj: Any, segments: list[dict[str, Any]], seg_cfg: Any) -> Path:
    """The filtered speed, and over each grasp→release window the RTS-smoothed speed that the
    segmenter split on (the same smoother and settings)."""
    import matplotlib.pyplot as plt
    import numpy as np

    from lfd_daemon.segmentation.smooth import rts_smooth

    speed = np.linalg.norm(traj[:, 4:7], axis=1)
    fig, ax = plt.subplots(figsize=(9, 3.5))
    ax.plot(traj[:, 0], speed, color="0.6", lw=0.8, label="speed (filtered)")
    grasps = [s["t"] for s in segments if s["label"] == "grasp" and "t" in s]
    releases = [s["t"] for s in segments if s["label"] == "release" and "t" in s]
    for g in grasps:
        r = min((t for t in releases if t > g), default=None)
        m = (traj[:, 0] >= g) & (traj[:, 0] <= (np.inf if r is None else r)) & (traj[:, 7] == 1)
        if m.sum() >= 3:
            _, v = rts_smooth(traj[m, 0], traj[m, 1:4], np.ones(m.sum(), bool),
                              seg_cfg.smooth_accel_std, seg_cfg.smooth_meas_std_m)
            ax.plot(traj[m, 0], np.linalg.norm(v, axis=1), "k-", lw=1.3,
                    label="speed (RTS-smoothed, split on)")
    moves = [s for s in segments if s["label"] in ("move", "position") and "t_start" in s]
    _spans(ax, [s for s in segments if s["label"] in ("move", "position", "grasp", "release")],
           labels=True)
    for s in moves:
        if s["label"] == "position":
            ax.axvline(s["t_start"], color="tab:orange", lw=1.5, label="move/position split")
    if moves:
        ax.set_xlim(min(s["t_start"] for s in moves) - 0.5, max(s["t_end"] for s in moves) + 0.5)
    ax.set(xlabel="t (s)", ylabel="|v| (m/s)", title="Move and position, split on the speed")
    _dedup_legend(ax)
    return _save(fig, run_dir / "speed_split.png")


def _plot_skills(run_dir: Path, task: Any) -> list[Path]:
    import matplotlib.pyplot as plt
    import numpy as np

    written = []
    for name, skill in task.skills.items():
        if not skill.count:
            continue
        rec = skill.records[-1]
        demo = next((d.segments[name] for d in task.demos
                     if d.index == rec.demo and name in d.segments), None)
        fig, axes = plt.subplots(1, 3, figsize=(12, 3.5), sharex=True)
        for i, off in enumerate(GOAL_OFFSETS_M):
            goal = rec.goal + np.array(off)
            gv = rec.goal_velocity if skill.variant == "goal_velocity" else None
            ro = skill.rollout(rec.start, goal, rec.duration_s, rec.start_velocity, gv)
            for d, ax in enumerate(axes):
                ax.plot(ro.t_s, ro.pos[:, d], lw=1.2, color=f"C{i}",
                        label="DMP, demo goal" if i == 0 else f"new goal {i}")
                ax.plot(ro.t_s[-1], goal[d], "o", color=f"C{i}", ms=4)
        if demo is not None:
            for d, ax in enumerate(axes):
                ax.plot(demo.t_s, demo.pos[:, d], "k--", lw=1.0, label="demonstration")
        for d, ax in enumerate(axes):
            ax.set(xlabel="t (s)", ylabel=f"{'xyz'[d]} (m)")
        axes[0].legend(fontsize=7)
        fig.suptitle(f"{name}: {skill.count} demonstration(s), adapted to new goals")
        written.append(_save(fig, run_dir / f"skill_{name}.png"))
    move = task.skills["move"]
    if move.count:
        rec = move.records[-1]
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.5), sharex=True)
        for i, k in enumerate((0.0, 0.5, 1.0, 1.5)):
            gv = k * rec.goal_velocity if k else np.zeros(3)
            ro = move.rollout(rec.start, rec.goal, rec.duration_s, rec.start_velocity, gv)
            lab = f"final velocity x{k:g}"
            axes[0].plot(ro.t_s, ro.pos[:, 0], color=f"C{i}", label=lab)
            axes[1].plot(ro.t_s, ro.vel[:, 0], color=f"C{i}", label=lab)
            axes[1].plot(ro.t_s[-1], gv[0], "o", color=f"C{i}", ms=4)
        axes[0].set(xlabel="t (s)", ylabel="x (m)")
        axes[1].set(xlabel="t (s)", ylabel="vx (m/s)")
        axes[0].legend(fontsize=7)
        fig.suptitle("move: adapted to final velocities (demonstrated x1)")
        written.append(_save(fig, run_dir / "move_final_velocity.png"))
    return written


def _save(fig: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt

    from lfd_daemon.files import atomic_write

    fig.tight_layout()
    try:  # whole or not at all: a full disk leaves no cut-off PNG
        atomic_write(path, lambda f: fig.savefig(f, dpi=100, format="png"))
    finally:
        plt.close(fig)
    return path
