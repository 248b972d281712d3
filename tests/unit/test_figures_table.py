"""The terminal table says what the robot made of a teleop session: no robot at all, or a
link lost on the way (issue 12: losing the sim must not be silent)."""

from __future__ import annotations

from lfd_daemon.commands.process import figures_table
from lfd_daemon.contracts import EndedBy, LinkFigures, Summary, TeleopFigures


def _summary(teleop: TeleopFigures | None) -> Summary:
    return Summary("s", "src", "teleop", EndedBy.END_OF_SOURCE, 10, 10, 1.0, 1.0, {"depth": 10},
                   "index_tip", None, 0, {}, {}, {}, {}, 0, 0, 1.0, teleop)


def _teleop(states: int, link: LinkFigures) -> TeleopFigures:
    return TeleopFigures(97, 0, states, states or None, 0 if states else None, link, 0)


def _row(s: Summary) -> str:
    rows = [r for r in figures_table(s).splitlines() if r.startswith("teleop")]
    assert len(rows) == 1
    return rows[0]


def test_no_robot_is_said() -> None:
    row = _row(_summary(_teleop(0, LinkFigures(False, 0, 0.0, None))))
    assert "97 targets sent" in row and "no robot answered" in row


def test_a_lost_link_is_said_with_its_time() -> None:
    row = _row(_summary(_teleop(1728, LinkFigures(True, 1, 4.7, 4.7))))
    assert "1728 robot states back, 0 rejected" in row
    assert "link lost 1 time(s), 4.7 s without states" in row and "down" not in row
    row = _row(_summary(_teleop(900, LinkFigures(False, 2, 6.25, 1.5))))
    assert "link lost 2 time(s), 6.2 s without states, down at the end" in row


def test_a_steady_link_and_no_teleop() -> None:
    row = _row(_summary(_teleop(1728, LinkFigures(True, 0, 0.0, None))))
    assert "lost" not in row
    assert "teleop" not in figures_table(_summary(None))
