"""The typed configuration: seed defaults, YAML round-trip, and rejection of bad files with clear messages."""

import subprocess
import sys

import pytest
import yaml

from nova.cli import main
from nova.config import ConfigError, NovaConfig, load_config


def test_defaults_are_the_seed_values():
    c = NovaConfig()
    assert (c.camera.fx, c.camera.fy, c.camera.cx, c.camera.cy) == (325.2, 430.9, 323.1, 246.9)
    assert (c.camera.width, c.camera.height, c.camera.rate_hz) == (640, 480, 30.0)
    assert c.extrinsics.q_BC == [-0.5, 0.5, -0.5, 0.5]
    assert c.extrinsics.t_BC == [0.061, 0.047, -0.065]
    assert c.perception.histogram.bin_m == 0.15
    o = c.perception.obstacles
    assert (o.grid_cols, o.grid_rows, o.k, o.robot_qx_m, o.robot_qy_m) == (17, 17, 10, 0.4, 0.2)
    assert (c.perception.detector.input_width, c.perception.detector.input_height) == (320, 256)
    assert c.imu.rate_hz == 200.0
    assert (c.control.nmpc.horizon, c.control.nmpc.dt) == (10, 0.2)


def test_updated_applies_nested_changes_and_validates_them():
    c = NovaConfig().updated({"control": {"rate_hz": 100.0}, "camera": {"rate_hz": 60.0}})
    assert c.control.rate_hz == 100.0 and c.camera.rate_hz == 60.0
    assert c.control.nmpc == NovaConfig().control.nmpc and c.camera.fx == NovaConfig().camera.fx  # the rest kept
    with pytest.raises(ConfigError, match="control.rate_hz"):
        NovaConfig().updated({"control": {"rate_hz": -1.0}})


def test_yaml_round_trip_and_partial_override(tmp_path):
    f = tmp_path / "cfg.yaml"
    f.write_text(NovaConfig().to_yaml())
    assert NovaConfig.from_yaml(f) == NovaConfig()
    f.write_text("camera:\n  rate_hz: 60\ncontrol:\n  reference:\n    d_safe_m: 8\n")
    c = load_config(f)
    assert c.camera.rate_hz == 60.0 and c.control.reference.d_safe_m == 8.0
    assert c.camera.fx == 325.2  # untouched keys keep their defaults


def test_exponent_floats_without_a_dot_are_numbers_in_files_and_overrides(tmp_path):
    """YAML 1.1 (PyYAML's default) reads ``1e4`` as a string, which the strict sections refused."""
    from nova.config import parse_overrides

    f = tmp_path / "cfg.yaml"
    f.write_text("pipeline:\n  world_velocity: {min_direction_information: 1e4, odometry_stamp_std_s: 1.2E-3}\n")
    wv = load_config(f).pipeline.world_velocity
    assert wv.min_direction_information == 1e4 and wv.odometry_stamp_std_s == 1.2e-3
    tree = parse_overrides(["a.b=-2e-3", "a.c=1e", "a.d=7"])
    assert tree == {"a": {"b": -0.002, "c": "1e", "d": 7}}


@pytest.mark.parametrize(
    "doc, needle",
    [
        ({"camera": {"fxx": 1.0}}, "camera.fxx: unknown key"),
        ({"bogus_section": {}}, "bogus_section: unknown key"),
        ({"camera": {"fx": -3}}, "camera.fx: Input should be greater than 0"),
        ({"camera": {"width": "wide"}}, "camera.width: Input should be a valid integer"),
        ({"camera": {"width": 640.5}}, "camera.width"),
        ({"camera": {"rate_hz": True}}, "camera.rate_hz"),
        ({"extrinsics": {"q_BC": [1, 1, 0, 0]}}, "must be a unit quaternion"),
        ({"extrinsics": {"t_BC": [0, 0]}}, "extrinsics.t_BC: List should have at least 3 items"),
        ({"perception": {"obstacles": {"corridor": "sideways"}}}, "perception.obstacles.corridor"),
        ({"perception": {"histogram": {"min_depth_m": 30}}}, "min_depth_m (30.0) must be < max_depth_m"),
        ({"control": {"vehicle": {"u_min": 9}}}, "u_min (9.0) must be < u_max"),
        ({"control": {"nmpc": {"Qx": [1, 2, 3]}}}, "control.nmpc.Qx"),
    ],
)
def test_bad_values_are_rejected_with_the_key_named(doc, needle):
    with pytest.raises(ConfigError) as info:
        NovaConfig.from_dict(doc)
    assert needle in str(info.value)
    assert isinstance(info.value, ValueError)


def test_non_mapping_and_bad_yaml(tmp_path):
    with pytest.raises(ConfigError, match="mapping"):
        NovaConfig.from_dict([1, 2])
    f = tmp_path / "bad.yaml"
    f.write_text("camera: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        NovaConfig.from_yaml(f)
    with pytest.raises(ConfigError, match="does not exist"):
        NovaConfig.from_yaml(tmp_path / "missing.yaml")


def test_config_is_immutable():
    c = NovaConfig()
    with pytest.raises(Exception):
        c.camera.fx = 1.0


def test_cli_config_show_and_check(tmp_path, capsys):
    assert main(["config", "show"]) == 0
    shown = yaml.safe_load(capsys.readouterr().out)
    assert shown["camera"]["fx"] == 325.2
    good = tmp_path / "good.yaml"
    good.write_text("imu:\n  rate_hz: 400\n")
    assert main(["config", "check", str(good)]) == 0
    assert "ok" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text("imu:\n  rate_hz: -1\n")
    assert main(["config", "check", str(bad)]) == 1
    assert "imu.rate_hz" in capsys.readouterr().err


def test_console_entry_point_help():
    out = subprocess.run([sys.executable, "-m", "nova", "--help"], capture_output=True, text=True, check=True)
    assert "config" in out.stdout and "bench" in out.stdout


def test_cli_frames_walks_the_chain(capsys):
    assert main(["frames", "--pixel", "323.1", "246.9", "--depth", "10"]) == 0
    out = capsys.readouterr().out
    assert "p_T = [-10.061" in out
    assert main(["frames", "--pixel", "9999", "0"]) == 2
    assert "outside" in capsys.readouterr().err
