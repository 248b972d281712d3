"""Atomic file writes: a run file or skills file is either the old one or the new one.

A writer holds an exclusive `flock` on its temporary file or staging directory while it works,
so a later write to the same place can tell what a killed process (kill -9, a power loss) left
behind: unlocked and older than `STALE_S`, it is removed.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import shutil
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

from lfd_daemon.errors import InputError


def _umask() -> int:
    """The process umask, read without changing it where Linux tells (os.umask only sets)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


_UMASK = _umask()
STALE_S = 60.0  # far longer than between creating a staging place and locking it


def _lock(fd: int) -> None:
    """Mark `fd`'s file as being written by this process, until it exits. Where the file
    system has no flock for it (NFS emulates it by fcntl locks, which need write access, so a
    directory is refused) it stays unmarked, and sweeps there leave everything."""
    with contextlib.suppress(OSError):
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)


def _sweep(parent: Path, prefix: str, suffix: str) -> None:
    """Remove the entries `prefix*suffix` of `parent` whose writer is gone: older than
    `STALE_S` and their lock free (a live writer holds it; a dead one's went with it)."""
    try:
        names = [n for n in os.listdir(parent) if n.startswith(prefix) and n.endswith(suffix)]
    except OSError:
        return
    now = time.time()
    for name in names:
        path = parent / name
        try:
            if now - os.lstat(path).st_mtime < STALE_S:
                continue
            fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            continue  # held, or a file system that cannot tell: leave it
        finally:
            os.close(fd)
        if path.is_dir():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink(missing_ok=True)


@contextlib.contextmanager
def naming(path: Path) -> Iterator[None]:
    """An OSError in the block names `path` (a buffered write's error names no file), so a
    full disk is reported as the file it stopped."""
    try:
        yield
    except OSError as e:
        if e.filename is None:
            raise OSError(e.errno, e.strerror, str(path)) from None
        raise


def atomic_write(path: Path, write: Callable[[IO[bytes]], None]) -> None:
    """Write through `write(f)` into a temporary file beside `path`, fsync, then rename."""
    path = Path(path)
    with naming(path):
        _atomic_write(path, write)


def _atomic_write(path: Path, write: Callable[[IO[bytes]], None]) -> None:
    _sweep(path.parent, f".{path.name}.", ".tmp")
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        _lock(fd)
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp's 0600 would hide run files from other users
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)  # the rename survives a power loss only once this is synced
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda f: f.write(text.encode()))


def atomic_write_json(path: Path, data: Any, indent: int = 2) -> None:
    atomic_write_text(path, json_text(data, indent) + "\n")


_ARRAY = "\x00array "  # a placeholder no text of ours holds (json escapes it as \u0000)
_NUMBERS = {int, float}  # exactly: bool is an int, but no number in JSON
_SEQUENCES = {list, tuple}


def json_text(data: Any, indent: int) -> str:
    """`data` as indented JSON with each list of numbers (nested too) on one line: the
    structure reads as before, and the numbers go through json's C encoder. An indented dump
    is encoded in Python throughout: a skills file's 10,000 floats took 25-60 ms, at every
    release. NaN and infinity are refused (ValueError), as by `allow_nan=False`."""
    arrays: list[str] = []

    def numeric(v: list | tuple) -> bool:
        """Non-empty and only numbers, or only such lists (the element types in C)."""
        types = set(map(type, v))
        return bool(v) and (types <= _NUMBERS or (types <= _SEQUENCES and all(map(numeric, v))))

    def lift(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: lift(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            if numeric(v):
                arrays.append(json.dumps(v, allow_nan=False))
                return f"{_ARRAY}{len(arrays) - 1}"
            return [lift(x) for x in v]
        return v

    text = json.dumps(lift(data), indent=indent, allow_nan=False)
    return re.sub(r'"\\u0000array (\d+)"', lambda m: arrays[int(m.group(1))], text)


@contextlib.contextmanager
def staged_dir(out: Path, replaces: tuple[str, ...]) -> Iterator[Path]:
    """A fresh sibling directory to write a command's files into; when the block succeeds its
    entries move into `out` (each name of `replaces` a new run did not write is removed from
    `out`), when it fails it is removed: a failed command leaves `out` as it was."""
    out = Path(out)
    with _staging(out.parent, f".{out.name}.", out) as tmp:
        os.chmod(tmp, 0o777 & ~_UMASK)  # mkdtemp's 0700 would hide the run from other users
        yield tmp
        if not out.exists():
            os.rename(tmp, out)  # the whole run appears at once
        else:
            for name in {*replaces, *os.listdir(tmp)}:
                old = out / name
                if old.is_dir() and not old.is_symlink():
                    shutil.rmtree(old)
                else:
                    old.unlink(missing_ok=True)
            for name in os.listdir(tmp):
                os.rename(tmp / name, out / name)
            tmp.rmdir()
    _fsync_dir(out.parent)
    _fsync_dir(out)


@contextlib.contextmanager
def staged_files(directory: Path) -> Iterator[Path]:
    """A hidden directory inside `directory` to write files into under their final names;
    when the block succeeds they are renamed into `directory` (replacing any of the same
    name), when it fails it is removed: for outputs that are files beside others (`X.db3`
    with its sidecars), where a sibling directory may not be writable."""
    directory = Path(directory)
    with _staging(directory, ".staged.", directory) as tmp:
        yield tmp
        for name in os.listdir(tmp):
            os.replace(tmp / name, directory / name)
        tmp.rmdir()
    _fsync_dir(directory)


@contextlib.contextmanager
def _staging(parent: Path, prefix: str, final: Path) -> Iterator[Path]:
    """A new directory `parent/prefix*.partial`, locked for the block (which moves its
    entries into place at the end) and removed if the block fails; what killed writers
    left under the same prefix is swept first."""
    try:
        parent.mkdir(parents=True, exist_ok=True)
        _sweep(parent, prefix, ".partial")
        tmp = Path(tempfile.mkdtemp(dir=parent, prefix=prefix, suffix=".partial"))
        fd = os.open(tmp, os.O_RDONLY | os.O_DIRECTORY)
    except OSError as e:
        raise InputError(f"cannot write {final}: {e.strerror}") from None
    try:
        _lock(fd)
        yield tmp
    except BaseException as e:
        shutil.rmtree(tmp, ignore_errors=True)
        _name_final(e, tmp, final)
        raise
    finally:
        os.close(fd)


def _name_final(e: BaseException, tmp: Path, final: Path) -> None:
    """An error on a staged file names the file it was to become, not the staging place."""
    if isinstance(e, OSError) and isinstance(e.filename, str) and e.filename.startswith(
            f"{tmp}{os.sep}"):
        e.filename = str(final / os.path.relpath(e.filename, tmp))


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
