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


@pytest.mark.parametrize("toml, fragment", [
    ("[tracking]\nmodel_complexity = 7\n", "tracking.model_complexity"),
    ("[rerun]\ndepth_hz = 0\n", "rerun.depth_hz"),
    ("[camera]\nmax_depth_m = nan\n", "camera.max_depth_m"),
    ("[kalman]\nmax_coast_s = inf\n", "kalman.max_coast_s"),
    ("[skills]\nridge = -1\n", "skills.ridge"),
    ("[skills]\nn_weights = 0\n", "skills.n_weights"),
    ("[segmentation]\nsmooth_meas_std_m = 0\n", "segmentation.smooth_meas_std_m"),
    ("[calibration]\nT_base_camera = [[1,0,0,0],[0,1,0,0],[0,0,2,0],[0,0,0,1]]\n",
     "rigid"),
])
def test_out_of_range_values_are_refused(tmp_path, toml, fragment):
    from lfd_daemon.config import load_config
    from lfd_daemon.errors import ConfigError

    path = tmp_path / "c.toml"
    path.write_text(toml)
    with pytest.raises(ConfigError, match=fragment):
        load_config(path)
