"""Zenoh session configuration in one place (shell: reads files, opens sockets).

Every node but the sim is a peer that connects to the sim's endpoint and keeps retrying
(100 ms doubling to 500 ms), so any start order works. Multicast scouting is off: two
processes that only listen never meet, and on a shared network a stranger's session must not
join by accident. A `zenoh.config_file` (router mode, TLS, access control; see
configs/zenoh-*.json5) replaces these defaults as a whole, after its credential files have
been checked to be readable by their owner only.
"""

from __future__ import annotations

import json
import os
import re
import stat
from collections.abc import Sequence
from pathlib import Path
from typing import Literal

import zenoh

from lfd_daemon.config import ZenohConfig, expand
from lfd_daemon.errors import ConfigError, DeviceError

Role = Literal["sim", "node"]

# config keys that name a file holding a secret (zenoh 1.x)
_SECRET_FILE_KEYS = (
    "transport/auth/usrpwd/dictionary_file",
    "transport/auth/pubkey/private_key_file",
    "transport/link/tls/listen_private_key",
    "transport/link/tls/connect_private_key",
)


def session_config(
    zc: ZenohConfig, role: Role, *, listen: Sequence[str] | None = None
) -> zenoh.Config:
    """The zenoh.Config for a sim (router, listens) or any other node (peer, connects).

    `listen` overrides where the sim listens (tests use free ports).
    """
    try:
        return _session_config(zc, role, listen)
    except zenoh.ZError as e:
        m = re.search(r'msg: "([^"]*)"', str(e))
        reason = (m.group(1) if m else str(e).splitlines()[0]).split(" at /")[0]
        raise ConfigError(f"zenoh: {reason}") from None


def _session_config(zc: ZenohConfig, role: Role, listen: Sequence[str] | None) -> zenoh.Config:
    if zc.config_file:
        cfg = _from_file(expand(zc.config_file))
        if listen is not None:
            cfg.insert_json5("listen/endpoints", json.dumps(list(listen)))
        return cfg
    cfg = zenoh.Config()
    retry = {"period_init_ms": zc.retry_init_ms, "period_max_ms": zc.retry_max_ms,
             "period_increase_factor": 2}
    if role == "sim":
        cfg.insert_json5("mode", '"router"')
        cfg.insert_json5("listen/endpoints", json.dumps(list(listen or (zc.listen,))))
        cfg.insert_json5("listen/exit_on_failure", "true")  # a taken port is an error, now
    else:
        cfg.insert_json5("mode", '"peer"')
        cfg.insert_json5("listen/endpoints", "[]")
        cfg.insert_json5("connect/endpoints", json.dumps(list(zc.connect)))
        # -1 without exit_on_failure: open returns at once and keeps retrying in the background
        # (0 would try once and give up)
        cfg.insert_json5("connect/timeout_ms", "-1")
        cfg.insert_json5("connect/exit_on_failure", "false")
        cfg.insert_json5("connect/retry", json.dumps(retry))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("scouting/delay", "0")  # nothing to scout for: don't wait 500 ms in open
    return cfg


def open_session(cfg: zenoh.Config) -> zenoh.Session:
    """zenoh.open with its failure (e.g. a port in use) as one DeviceError line."""
    try:
        return zenoh.open(cfg)
    except zenoh.ZError as e:
        raise DeviceError(f"cannot open the Zenoh session: {e}") from None


def listen_endpoints(cfg: zenoh.Config) -> list[str]:
    """The endpoints a config listens on, for the readiness line."""
    eps = json.loads(cfg.get_json("listen/endpoints"))
    if isinstance(eps, dict):  # mode-dependent form
        mode = json.loads(cfg.get_json("mode")) or "peer"
        eps = eps.get(mode, [])
    return list(eps)


def check_secret_file(path: Path, what: str) -> None:
    """Raise ConfigError unless `path` exists and only its owner may read or write it."""
    try:
        mode = path.stat().st_mode
    except OSError as e:
        raise ConfigError(f"{what} {path}: {e.strerror}") from None
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ConfigError(
            f"{what} {path} is accessible by group or others (mode {stat.S_IMODE(mode):04o});"
            f" run chmod 600 {path}"
        )


def _from_file(path: Path) -> zenoh.Config:
    if not path.is_file():
        raise ConfigError(f"zenoh.config_file not found: {path}")
    try:
        cfg = zenoh.Config.from_file(str(path))
    except zenoh.ZError as e:
        raise ConfigError(f"zenoh.config_file {path}: {e}") from None
    if json.loads(cfg.get_json("transport/auth/usrpwd/password")) is not None:
        check_secret_file(path, "zenoh config with an inline password")
    for key in _SECRET_FILE_KEYS:
        value = json.loads(cfg.get_json(key))
        if value:
            check_secret_file(Path(os.path.expanduser(value)), key)  # zenoh reads it from CWD
    return cfg
