import pytest

from lfd_daemon.config import config_from_dict, load_config
from lfd_daemon.errors import ConfigError


def test_default_config_loads():
    cfg = load_config()
    assert cfg.tracking.point == "index_tip"
    assert len(cfg.calibration.T_base_camera) == 4


@pytest.mark.parametrize(
    "data, fragment",
    [
        ({"camera": {"hfov": 60}}, "unknown key 'camera.hfov'"),
        ({"cameras": {}}, "unknown section 'cameras'"),
        ({"tracking": {"point": "thumb"}}, "'index_tip'"),
        ({"camera": {"max_depth_m": "far"}}, "expected a number"),
        ({"tracking": {"max_num_hands": 0}}, "max_num_hands"),
    ],
)
def test_bad_config_names_the_key(data, fragment):
    with pytest.raises(ConfigError, match=".*") as e:
        config_from_dict(data)
    assert fragment in str(e.value)


def test_unknown_key_in_file_exits_2(tmp_path, capsys):
    from lfd_daemon.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text("[kalman]\nmax_coast = 1\n")
    rc = main(["process", "--source", "nothing.mp4", "--out", str(tmp_path / "o"),
               "--config", str(bad)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and "kalman.max_coast" in err[0]
    assert err[0].startswith("lfd-daemon: error:")
