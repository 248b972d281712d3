"""A benchmark figure as `bench --json` writes it: the median of its samples, their range, and
the reference it is measured beside (the same work done another way), with their ratio.

Pure: no I/O.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Figure:
    name: str
    unit: str
    median: float
    min: float
    max: float
    reference_name: str | None = None
    reference_median: float | None = None

    @classmethod
    def of(cls, name: str, unit: str, samples: Sequence[float],
           reference: Figure | None = None) -> Figure:
        """The median and range of `samples` (NaN for none), beside `reference` if given."""
        a = np.asarray(samples, dtype=float)
        med, lo, hi = ((float(np.median(a)), float(a.min()), float(a.max())) if a.size
                       else (math.nan,) * 3)
        f = cls(name, unit, med, lo, hi)
        return f if reference is None else f.beside(reference)

    def beside(self, reference: Figure) -> Figure:
        """This figure with `reference` as its reference."""
        return dataclasses.replace(self, reference_name=reference.name,
                                   reference_median=reference.median)

    @property
    def ratio(self) -> float | None:
        """median / reference median (None without a reference)."""
        if self.reference_median is None:
            return None
        return self.median / self.reference_median if self.reference_median else math.nan

    def to_json(self) -> dict:
        return {"name": self.name, "unit": self.unit, "median": self.median, "min": self.min,
                "max": self.max, "reference_name": self.reference_name,
                "reference_median": self.reference_median, "ratio": self.ratio}


def with_p99(name: str, ms: Sequence[float], reference: Figure | None = None) -> list[Figure]:
    """`name_ms` (median and range) and `name_p99_ms`."""
    return [Figure.of(f"{name}_ms", "ms", ms, reference),
            Figure.of(f"{name}_p99_ms", "ms", [float(np.percentile(ms, 99))] if ms else [])]


def unit_of(name: str) -> str:
    """The unit a figure's name ends in (`_ms`, `_ms_per_s`, `_us`, `_s`, `_pct`, ...)."""
    for suffix, unit in (("_ms_per_s", "ms/s"), ("_per_s", "1/s"), ("_ms", "ms"), ("_us", "µs"),
                         ("_mm", "mm"), ("_s", "s"), ("rtf", "x"), ("_factor", "x"),
                         ("speedup_vs_mp", "x"), ("_frac", ""), ("_pct", "%")):
        if name.endswith(suffix):
            return unit
    return "%" if "_pct" in name else ""


def single(values: Mapping[str, float]) -> list[Figure]:
    """Figures measured once (or already a median): median = min = max, unit from the name."""
    return [Figure(k, unit_of(k), float(v), float(v), float(v)) for k, v in values.items()]


def medians(figures: Iterable[Figure]) -> dict[str, float]:
    """name → median."""
    return {f.name: f.median for f in figures}
