"""Reading run files back with Rerun's own readers: the dataframe API for the recording,
`rerun rrd print` for the blueprint (the dataframe API loads recordings only)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import rerun as rr

from lfd_daemon.logging_rerun.screenshot import rerun_binary

RERUN = rerun_binary()
_DATA = re.compile(r" - /(world|status|hand|voice|segments)")
_CLASSES = "3D|2D|TimeSeries|TextDocument|TextLog|Dataframe|BarChart|Tensor|Graph|Map"
_ROW = re.compile(rf"┆ \[({_CLASSES})\]\s+┆ \[([^\]]*)\]\s+┆ \[([^\]]*)\]")


def blueprint_views(rrd: Path) -> list[tuple[str, str, str]]:
    """(class, name, origin) of every view in the file's blueprint, which `save` writes
    first: reading stops at the first chunk of the recording itself."""
    views = []
    with subprocess.Popen([RERUN, "rrd", "print", "-vvv", str(rrd)], stdout=subprocess.PIPE,
                          stderr=subprocess.DEVNULL, text=True) as p:
        assert p.stdout is not None
        for line in p.stdout:
            if line.startswith("Chunk(") and _DATA.search(line):
                break
            views += [m.groups() for m in _ROW.finditer(line)]
        p.kill()
    return views


def columns(rrd: Path) -> dict[str, list[str]]:
    """Entity path → its component names."""
    out: dict[str, list[str]] = {}
    for c in rr.dataframe.load_recording(str(rrd)).schema().component_columns():
        out.setdefault(c.entity_path, []).append(c.component_name.removeprefix(
            "rerun.components."))
    return out


def times_s(rrd: Path, entity: str, component: str) -> np.ndarray:
    """The `time` stamps (s) at which `entity` has `component`."""
    view = rr.dataframe.load_recording(str(rrd)).view(index="time", contents=entity)
    table = view.filter_is_not_null(f"{entity}:{component}").select("time").read_all()
    return pc.cast(table.column("time"), pa.int64()).to_numpy() * 1e-9


def frames(rrd: Path, entity: str, component: str) -> np.ndarray:
    """The `frame` indices at which `entity` has `component` (the timeline the viewer
    opens on)."""
    view = rr.dataframe.load_recording(str(rrd)).view(index="frame", contents=entity)
    table = view.filter_is_not_null(f"{entity}:{component}").select("frame").read_all()
    return pc.cast(table.column("frame"), pa.int64()).to_numpy()


def static_values(rrd: Path, entity: str, component: str) -> list:
    """The static value of `entity`'s `component` ([] when it has none)."""
    view = rr.dataframe.load_recording(str(rrd)).view(index="time", contents=entity)
    table = view.select_static(f"{entity}:{component}").read_all()
    return table.column(0).to_pylist()[0] if table.num_rows else []


ROBOT_BODIES = ("link0", "link1", "link2", "link3", "link4", "link5", "link6", "link7", "hand",
                "left_finger", "right_finger")
GEOMETRY = {"boxes3d": "HalfSize3D", "capsules3d": "Length"}


def assert_robot(rrd: Path, t_end_s: float, min_hz: float = 30.0) -> dict[str, np.ndarray]:
    """Every Panda body, the table and the object have static geometry, and every moving
    body a transform at ≥ `min_hz` over the whole run; returns each body's pose times."""
    cols = columns(rrd)
    times = {}
    for path in [f"/world/robot/links/{b}" for b in ROBOT_BODIES] + ["/world/scene/object"]:
        geoms = [(f"{path}/{k}", c) for k, c in GEOMETRY.items() if f"{path}/{k}" in cols]
        assert geoms, f"{path}: no geometry"
        assert all(static_values(rrd, g, c) for g, c in geoms), f"{path}: geometry not static"
        t = times_s(rrd, path, "Translation3D")
        assert t.size >= 2, f"{path}: no per-frame transform"
        assert (t.size - 1) / (t[-1] - t[0]) >= min_hz, f"{path}: {t.size} poses"
        assert t[0] <= 0.1 and t[-1] >= t_end_s - 0.1, f"{path}: poses {t[0]}..{t[-1]} s"
        times[path] = t
    assert static_values(rrd, "/world/scene/table/boxes3d", "HalfSize3D")
    return times


def values(rrd: Path, entity: str, component: str) -> tuple[np.ndarray, list]:
    """(`time` in s, the values) of `entity`'s temporal `component`, one-element batches
    unwrapped (a transform's translation, a single point, a text)."""
    view = rr.dataframe.load_recording(str(rrd)).view(index="time", contents=entity)
    col = f"{entity}:{component}"
    table = view.filter_is_not_null(col).select("time", col).read_all()
    t = pc.cast(table.column("time"), pa.int64()).to_numpy() * 1e-9
    return t, [v[0] if isinstance(v, list) and len(v) == 1 else v
               for v in table.column(col).to_pylist()]
