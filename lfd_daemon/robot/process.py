"""Start `lfd-daemon sim` as a child process and wait for its readiness line (shell).

For `execute`/`demo` when no sim is running, and for tests and benchmarks: the child gets its
own process group, so stopping it takes everything it started; a deadline bounds every wait.
"""

from __future__ import annotations

import contextlib
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
import typing
from collections import deque
from pathlib import Path

from lfd_daemon.errors import DeviceError
from lfd_daemon.signals import PARENT_ENV

READY_PREFIX = "lfd-daemon sim: ready on "


def free_tcp_endpoint(host: str = "127.0.0.1") -> str:
    """A loopback TCP endpoint on a port the kernel just handed out (free for a moment)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return f"tcp/{host}:{s.getsockname()[1]}"


class SimProcess:
    """`lfd-daemon sim` in a child process; a context manager that always reaps it."""

    def __init__(
        self, *, listen: str | None = None, robot: str | None = None,
        config: str | os.PathLike[str] | None = None, fast: bool = False,
        ready_timeout_s: float = 30.0,
    ) -> None:
        self.argv = [sys.executable, "-m", "lfd_daemon", "sim"]
        if config is not None:
            self.argv += ["--config", str(Path(config))]
        if robot is not None:
            self.argv += ["--robot", robot]
        if listen is not None:
            self.argv += ["--listen", listen]
        if fast:
            self.argv.append("--fast")
        self.ready_timeout_s = ready_timeout_s
        self.ready_line = ""
        self.stdout_lines: queue.Queue[str] = queue.Queue()
        self.stderr_tail: deque[str] = deque(maxlen=50)
        self.proc: subprocess.Popen[str] | None = None

    def __enter__(self) -> SimProcess:
        self.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()

    def start(self) -> str:
        """Spawn and block until the readiness line (returned); DeviceError on failure."""
        # the sim goes with this process, even killed with kill -9 (signals.die_with_parent;
        # with the thread that calls this, so call it from one that lives as long)
        env = {**os.environ, PARENT_ENV: str(os.getpid())}
        self.proc = subprocess.Popen(
            self.argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            start_new_session=True, env=env,
        )
        threading.Thread(target=self._pump, args=(self.proc.stdout, False), daemon=True).start()
        threading.Thread(target=self._pump, args=(self.proc.stderr, True), daemon=True).start()
        deadline = time.monotonic() + self.ready_timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                self.stop()
                raise DeviceError(f"sim not ready within {self.ready_timeout_s:g} s")
            try:
                line = self.stdout_lines.get(timeout=min(left, 0.1))
            except queue.Empty:
                if self.proc.poll() is not None:
                    time.sleep(0.05)  # let the stderr pump catch the last lines
                    raise DeviceError(
                        f"sim exited with status {self.proc.returncode} before it was ready: "
                        + " | ".join(self.stderr_tail)
                    ) from None
                continue
            if line.startswith(READY_PREFIX):
                self.ready_line = line
                return line

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """SIGTERM, wait up to `timeout_s`, then SIGKILL the process group; the exit status."""
        proc = self.proc
        if proc is None:
            return None
        if proc.poll() is None:
            _signal_group(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                _signal_group(proc.pid, signal.SIGKILL)
                proc.wait(5.0)
        _signal_group(proc.pid, signal.SIGKILL)  # anything it left behind
        return proc.returncode

    def _pump(self, stream: typing.TextIO, is_stderr: bool) -> None:
        for line in stream:
            line = line.rstrip("\n")
            if is_stderr:
                self.stderr_tail.append(line)
            else:
                self.stdout_lines.put(line)


def _signal_group(pid: int, sig: signal.Signals) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pid, sig)
