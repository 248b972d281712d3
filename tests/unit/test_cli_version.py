"""`lfd-daemon --version`: one line with what a bug report needs, the stack's versions."""

from __future__ import annotations

from importlib import metadata

import pytest

from lfd_daemon import __version__
from lfd_daemon.cli import STACK, main


def test_version_is_one_line_with_the_stack(capsys) -> None:
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    (line,) = capsys.readouterr().out.splitlines()
    assert line.startswith(f"lfd-daemon {__version__} (")
    for name in STACK:
        try:
            assert f"{name} {metadata.version(name)}" in line
        except metadata.PackageNotFoundError:
            assert f"{name} not installed" in line
