"""Shared fixtures: the shared real data, and a figures table printed at the end of the run."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
_FIGURES: list[tuple[str, str, float, str, str]] = []


def shared_data() -> Path:
    return Path(os.environ.get("LFD_SHARED_DATA", REPO.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared() -> Path:
    path = shared_data()
    if not path.is_dir():
        pytest.skip(f"shared data not found at {path} (set LFD_SHARED_DATA)")
    return path


class Figures:
    """Numbers a test measured; printed as one table in the terminal summary."""

    def __init__(self, nodeid: str) -> None:
        self.nodeid = nodeid

    def record(self, name: str, value: float, unit: str = "", limit: str = "") -> None:
        _FIGURES.append((self.nodeid.split("::")[-1], name, float(value), unit, limit))


@pytest.fixture
def figures(request: pytest.FixtureRequest) -> Figures:
    return Figures(request.node.nodeid)


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:  # noqa: ARG001
    if not _FIGURES:
        return
    tr = terminalreporter
    tr.section("figures")
    w = max(len(t) for t, *_ in _FIGURES)
    n = max(len(name) for _, name, *_ in _FIGURES)
    for test, name, value, unit, limit in _FIGURES:
        lim = f"  (limit {limit})" if limit else ""
        tr.write_line(f"{test:<{w}}  {name:<{n}}  {value:>12.6g} {unit}{lim}")
