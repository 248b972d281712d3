"""`lfd-daemon` command line: argv → config → command. The only place that picks exit codes.

Exit status: 0 success, 2 bad usage or bad input (one line on stderr, no traceback),
1 internal error after startup. Each command module in `lfd_daemon.commands` provides
`add_parser(subparsers)` and `run(args) -> int` and keeps heavy imports inside `run`.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import logging
import sys
import typing
from collections.abc import Sequence

from lfd_daemon.errors import EXIT_UNAVAILABLE, DeviceError, LfdError, StageError
from lfd_daemon.signals import term_interrupts

COMMANDS = (
    "process",
    "bench",
    "sim",
    "rollout",
    "report",
    "execute",
    "synth",
    "models",
    "run",
    "demo",
    "record",
    "calibrate",
    "tasks",
    "motion",
    "voice",
    "recover",
    "robot",
)

PROG = "lfd-daemon"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> typing.NoReturn:  # one line, exit 2
        raise _UsageError(message)


class _UsageError(Exception):
    pass


class _Version(argparse.Action):
    """--version: one unwrapped line, looked up only when asked for."""

    def __call__(self, parser: argparse.ArgumentParser, *_: object) -> typing.NoReturn:
        print(version_line())
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog=PROG, description="Teach a robot arm by demonstration.")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    parser.add_argument("--version", action=_Version, nargs=0,
                        help="this version and the stack's (for a bug report)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"lfd_daemon.commands.{name}").add_parser(sub)
    return parser


# what a bug report needs: the versions the pins fix (constraints.txt), from the installed
# metadata, without importing them (MediaPipe alone takes 0.3 s)
STACK = ("mediapipe", "numpy", "opencv-python-headless", "rerun-sdk", "mujoco", "eclipse-zenoh",
         "pocketsphinx", "pyrealsense2")


def version_line() -> str:
    from importlib import metadata

    from lfd_daemon import __version__

    def have(name: str) -> str:
        try:
            return f"{name} {metadata.version(name)}"
        except metadata.PackageNotFoundError:
            return f"{name} not installed"

    return f"{PROG} {__version__} ({', '.join(have(n) for n in STACK)}; Python " \
        f"{sys.version.split()[0]})"


def main(argv: Sequence[str] | None = None) -> int:
    """A signal while the command modules load (0.3 s) ends it as one later would: exit 130,
    no traceback."""
    try:
        with term_interrupts():
            return _main(argv)
    except KeyboardInterrupt:
        return 130


def _main(argv: Sequence[str] | None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except _UsageError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    logging.basicConfig(
        level=(logging.WARNING, logging.INFO, logging.DEBUG)[min(args.verbose, 2)],
        format="%(asctime)s %(name)s %(levelname)s: %(message)s",
    )
    try:
        return int(args.func(args) or 0)
    except DeviceError as e:  # may come later: a service retries it
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return EXIT_UNAVAILABLE
    except LfdError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    except StageError as e:  # the session was finished with what it had
        reason = (f"stage {e.stage} failed: {os_error_line(e.cause)}"
                  if isinstance(e.cause, OSError) else str(e))
        print(f"{PROG}: error: {reason}", file=sys.stderr)
        return 1
    except OSError as e:  # a full disk, a lost mount: the file, the errno, no traceback
        logging.getLogger(PROG).debug("OS error", exc_info=True)
        print(f"{PROG}: error: {os_error_line(e)}", file=sys.stderr)
        return 1
    except Exception:
        logging.getLogger(PROG).exception("internal error")
        return 1


def os_error_line(e: OSError) -> str:
    """The first OSError of a chain (what failed, not the cleanup that failed after it)."""
    while isinstance(e.__context__, OSError) and not e.__suppress_context__:
        e = e.__context__
    name = errno.errorcode.get(e.errno or 0, "?")
    where = f"{e.filename}: " if e.filename is not None else ""
    return f"{where}{e.strerror or e} (errno {e.errno} {name})"


if __name__ == "__main__":
    sys.exit(main())
