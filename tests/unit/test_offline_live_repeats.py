"""The offline and live shells share the session core instead of repeating it: no run of six
or more lines stands in both, to the letter or with other names, strings and numbers."""

from __future__ import annotations

import io
import keyword
import tokenize
from pathlib import Path

PKG = Path(__file__).resolve().parents[2] / "lfd_daemon"
OFFLINE = ("offline.py", "commands/process.py")
LIVE = ("daemon/live.py", "daemon/node.py", "daemon/sinks.py", "daemon/workers.py",
        "commands/run.py")
RUN = 6
THIN = 3  # a line of fewer shape tokens (`)`, `else:`, `return x`) says too little to count


def shape_lines(source: str) -> list[tuple[int, str]]:
    """(line number, shape) per logical line: names, strings and numbers made alike."""
    lines: dict[int, list[str]] = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type in (tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT,
                        tokenize.DEDENT, tokenize.ENDMARKER):
            continue
        if tok.type == tokenize.NAME and not keyword.iskeyword(tok.string):
            text = "N"
        elif tok.type == tokenize.STRING:
            text = "S"
        elif tok.type == tokenize.NUMBER:
            text = "0"
        else:
            text = tok.string
        lines.setdefault(tok.start[0], []).append(text)
    return [(n, " ".join(t)) for n, t in sorted(lines.items()) if len(t) >= THIN]


def runs(paths: tuple[str, ...]) -> dict[tuple[str, ...], str]:
    found: dict[tuple[str, ...], str] = {}
    for rel in paths:
        shaped = shape_lines((PKG / rel).read_text())
        for i in range(len(shaped) - RUN + 1):
            window = tuple(s for _, s in shaped[i:i + RUN])
            found.setdefault(window, f"{rel}:{shaped[i][0]}-{shaped[i + RUN - 1][0]}")
    return found


def test_shape_lines_sees_renamed_copies() -> None:
    a = shape_lines("x = f(a, 1)\nif x > 2:\n    y = g(x, 'p')\n")
    b = shape_lines("u = h(b, 7)\nif u > 9:\n    w = k(u, 'q')\n")
    assert a == b and len(a) == 3
    assert shape_lines("x = f(a)\n") != shape_lines("x = f(a, b)\n")


def test_no_run_of_six_lines_repeats_between_offline_and_live() -> None:
    offline, live = runs(OFFLINE), runs(LIVE)
    assert offline and live
    shared = sorted(f"{offline[w]} ~ {live[w]}" for w in offline.keys() & live.keys())
    assert not shared, shared
