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


@pytest.mark.parametrize("toml, message", [
    ("[skills]\nn_samples = 100000000000\n",
     "skills.n_samples = 100000000000: must be in [2, 10000]"),
    ("[skills]\nn_weights = 10000000\n", "skills.n_weights = 10000000: must be in [2, 1000]"),
    ("[skills]\ndt_s = 1e-12\n", "skills.dt_s = 1e-12: must be in [0.0001, 0.1]"),
    ("[robot]\nmax_speed_mps = 5.0\n", "robot.max_speed_mps = 5.0: must be in (0, 1.7]"),
    ("[robot]\nworkspace_max_m = [0.6, 0.35, 50.0]\n", "robot.workspace_max_m = (0.6, 0.35, 50.0)"),
    ("[camera]\nwidth = 100000\n", "camera.width = 100000: must be in [1, 16384]"),
    ("[synth]\ncycles = 1000000\n", "synth.cycles = 1000000: must be in [1, 100]"),
    ("[kalman]\npx_std_m = 0\n", "kalman.px_std_m = 0.0: must be in (0, 1]"),
    ("[zenoh]\nstate_hz = 1e9\n", "zenoh.state_hz = 1000000000.0: must be in (0, 1000]"),
    ("[voice]\nchunk_s = 100\n", "voice.chunk_s = 100.0: must be in [0.005, 2]"),
])
def test_every_number_has_a_physical_range(tmp_path, toml, message) -> None:
    path = tmp_path / "c.toml"
    path.write_text(toml)
    with pytest.raises(ConfigError) as e:
        load_config(path)
    assert message in str(e.value)


def test_every_numeric_setting_carries_its_range_as_field_metadata() -> None:
    import dataclasses
    import typing

    from lfd_daemon.config import Config

    cfg = Config()
    for section in dataclasses.fields(Config):
        hints = typing.get_type_hints(type(getattr(cfg, section.name)))
        for f in dataclasses.fields(getattr(cfg, section.name)):
            numeric = any(t in (int, float) for t in (hints[f.name], *typing.get_args(
                hints[f.name]))) or "float" in str(hints[f.name])
            if numeric and f"{section.name}.{f.name}" != "calibration.T_base_camera":  # own check
                assert "range" in f.metadata, f"{section.name}.{f.name} has no range"


def test_a_translation_in_millimetres_is_refused_with_a_hint(tmp_path) -> None:
    path = tmp_path / "c.toml"
    path.write_text("[calibration]\nT_base_camera = [[0.0, 0.0, 1.0, -150.0], [-1.0, 0.0, 0.0, "
                    "0.0], [0.0, -1.0, 0.0, 300.0], [0.0, 0.0, 0.0, 1.0]]\n")
    with pytest.raises(ConfigError) as e:
        load_config(path)
    assert "calibration.T_base_camera: translation 335.4 m must be in [0, 5] m" in str(e.value)
    assert "looks like millimetres: 0.335 m" in str(e.value)


def test_an_out_of_range_setting_is_one_line_and_exit_2(tmp_path, capsys) -> None:
    from lfd_daemon.cli import main

    bad = tmp_path / "bad.toml"
    bad.write_text("[skills]\nn_samples = 100000000000\n")
    rc = main(["process", "--source", "nothing.mp4", "--out", str(tmp_path / "o"),
               "--config", str(bad)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert err[0] == ("lfd-daemon: error: skills.n_samples = 100000000000: must be in "
                      "[2, 10000]")


@pytest.mark.parametrize("toml, message", [
    ('[teleop]\ngripper = "hand"\n', "teleop.gripper"),
    ("[teleop]\npinch_open_m = 0.02\n", "teleop.pinch_open_m 0.02 must be above"),
    ("[teleop]\npinch_hysteresis_m = 1.0\n", "teleop.pinch_hysteresis_m = 1.0: must be in"),
])
def test_teleop_pinch_settings_are_checked(tmp_path, toml, message) -> None:
    path = tmp_path / "c.toml"
    path.write_text(toml)
    with pytest.raises(ConfigError, match=message):
        load_config(path)
    assert load_config(None).teleop.gripper == "voice"  # today's behaviour by default
