"""Session configuration: the defaults of DESIGN.md, and the shipped two-host JSON5 files."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import pytest

from lfd_daemon.config import ZenohConfig
from lfd_daemon.errors import ConfigError
from lfd_daemon.transport.session import listen_endpoints, session_config

CONFIGS = Path(__file__).resolve().parents[3] / "configs"


def _get(cfg, key: str):
    return json.loads(cfg.get_json(key))


def test_sim_listens_on_loopback_others_connect_with_retry_no_multicast() -> None:
    zc = ZenohConfig()
    sim = session_config(zc, "sim")
    assert _get(sim, "mode") == "router"
    assert listen_endpoints(sim) == ["tcp/127.0.0.1:7447"]
    node = session_config(zc, "node")
    assert _get(node, "mode") == "peer"
    assert _get(node, "connect/endpoints") == ["tcp/127.0.0.1:7447"]
    retry = _get(node, "connect/retry")
    assert (retry["period_init_ms"], retry["period_max_ms"]) == (100, 500)
    for cfg in (sim, node):
        assert _get(cfg, "scouting/multicast/enabled") is False


@pytest.mark.parametrize("name", ["zenoh-robot-host.json5", "zenoh-camera-host.json5"])
def test_shipped_two_host_configs_load_when_only_their_owner_can_read_them(
    name: str, tmp_path
) -> None:
    path = tmp_path / name
    shutil.copy(CONFIGS / name, path)
    users = tmp_path / "users.txt"
    shutil.copy(CONFIGS / "zenoh-users.txt.example", users)
    users.chmod(0o600)
    path.write_text(path.read_text().replace("/etc/lfd-daemon/zenoh-users.txt", str(users)))
    path.chmod(0o600)
    zc = dataclasses.replace(ZenohConfig(), config_file=str(path))
    cfg = session_config(zc, "sim", listen=["tcp/127.0.0.1:7999"])
    assert _get(cfg, "mode") == "router"
    assert listen_endpoints(cfg) == ["tcp/127.0.0.1:7999"]
    secret = users if name == "zenoh-robot-host.json5" else path  # inline password there
    secret.chmod(0o640)
    with pytest.raises(ConfigError, match="accessible by group or others"):
        session_config(zc, "sim")


def test_a_missing_config_file_is_a_config_error(tmp_path) -> None:
    zc = dataclasses.replace(ZenohConfig(), config_file=str(tmp_path / "nope.json5"))
    with pytest.raises(ConfigError, match="not found"):
        session_config(zc, "node")
