"""Atomic file writes: a run file or skills file is either the old one or the new one."""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import tempfile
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
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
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
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".partial"))
    except OSError as e:
        raise InputError(f"cannot write {out}: {e.strerror}") from None
    try:
        os.chmod(tmp, 0o777 & ~_UMASK)  # mkdtemp's 0700 would hide the run from other users
        yield tmp
    except BaseException as e:
        shutil.rmtree(tmp, ignore_errors=True)
        _name_final(e, tmp, out)
        raise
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
    try:
        directory.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=directory, prefix=".staged.", suffix=".partial"))
    except OSError as e:
        raise InputError(f"cannot write {directory}: {e.strerror}") from None
    try:
        yield tmp
    except BaseException as e:
        shutil.rmtree(tmp, ignore_errors=True)
        _name_final(e, tmp, directory)
        raise
    for name in os.listdir(tmp):
        os.replace(tmp / name, directory / name)
    tmp.rmdir()
    _fsync_dir(directory)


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
