"""`nova bench track` (issue 22): the controller alone on a plant that differs from its model, the target on four
paths. The paths' kinematics are consistent, the PD baseline flies, and the NMPC's feed-forward of its whole
estimated disturbance keeps it within the issue's 0.3 m RMS where the PD is not, a 30 % thrust over-estimate
included."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nova.bench import track
from nova.config import ConfigError, NovaConfig, parse_overrides
from nova.sim.config import PlantConfig


@pytest.mark.parametrize("name", sorted(track.PATHS))
def test_each_path_has_consistent_kinematics(name):
    """v is the derivative of p and a that of v (central differences at times between the switches of the
    acceleration, which fall on whole seconds), and the path starts at rest."""
    at = track.PATHS[name]()
    p0, v0, _ = at(0.0)
    assert np.allclose(v0, 0.0) and p0[2] == track.TARGET_Z_M
    h = 0.01
    for t in np.arange(0.25, 30.0, 0.5):
        (pm, vm, _), (p, v, a), (pp, vp, _) = at(t - h), at(t), at(t + h)
        assert np.allclose((pp - pm) / (2 * h), v, atol=0.05), (name, t)
        assert np.allclose((vp - vm) / (2 * h), a, atol=0.1), (name, t)


def test_the_paths_have_their_issue_speeds():
    speeds = {name: max(np.linalg.norm(track.PATHS[name]()(t)[1]) for t in np.arange(0, 30, 0.1))
              for name in track.PATHS}
    assert speeds == pytest.approx({"line": 10.0, "circle": 5.0, "zigzag": 8.0, "stop-go": 10.0}, abs=1e-6)


def _quadx(ff: str = "all") -> NovaConfig:
    return NovaConfig().updated({"control": {"vehicle": "quadx-1kg", "rate_command_lead_s": 0.2,
                                             "reference": {"d_safe_m": 8.0, "disturbance_feedforward": ff}}})


def test_the_pd_baseline_follows_the_circle_on_its_own_model():
    r = track.fly("circle", "pd", _quadx(), "quadx-1kg", duration_s=15.0)
    assert not r.lost
    assert r.rms_distance_error_m < 1.0 and r.rms_height_error_m < 0.3
    assert r.tilt_max_deg < 45.0  # well inside its 60° limit on this gentle path
    assert r.climb_max_m == 0.0


def test_the_nmpc_feeding_its_whole_disturbance_forward_beats_the_pd_on_another_airframe():
    """The quad-x 1 kg plant (PX4 SIH's parameters, 50 ms motors, drag and gusts): the line at 10 m/s."""
    config = _quadx()
    nmpc = track.fly("line", "nmpc", config, "quadx-1kg", duration_s=15.0)
    pd = track.fly("line", "pd", config, "quadx-1kg", duration_s=15.0)
    closing = track.fly("line", "nmpc", _quadx("closing"), "quadx-1kg", duration_s=15.0)
    assert not (nmpc.lost or pd.lost or closing.lost)
    assert nmpc.rms_distance_error_m <= 0.3 < pd.rms_distance_error_m
    # drag and wind left to the feedback ("closing" feeds only the target's braking forward) cost a lag
    assert closing.rms_distance_error_m > 2 * nmpc.rms_distance_error_m


def test_a_30_percent_thrust_over_estimate_is_absorbed_by_the_disturbance_feedforward():
    """The model says 26 N on the 20 N vehicle (thrust ×0.77): the stop-go target, from hover."""
    weak = PlantConfig(**{**PlantConfig.profile("quadx-1kg").model_dump(), "thrust_scale": 0.77})
    r = track.fly("stop-go", "nmpc", _quadx(), weak, duration_s=25.0)
    assert not r.lost
    assert r.tilt_max_deg < 60.0 and r.distance_min_m > 6.0
    assert r.rms_distance_error_m < 0.6 and r.rms_height_error_m < 0.5


def test_fly_rejects_bad_arguments():
    with pytest.raises(ValueError, match="unknown path"):
        track.fly("spiral")
    with pytest.raises(ValueError, match="unknown controller"):
        track.fly("line", "lqr")
    with pytest.raises(ValueError, match="duration_s > settle_s"):
        track.fly("line", duration_s=3.0, settle_s=5.0)
    with pytest.raises(TypeError, match="PlantConfig or a profile name"):
        track.fly("line", plant=0.7)
    with pytest.raises(ValueError, match="unknown plant profile"):
        track.fly("line", plant="glider")


def test_the_command_prints_json_and_rejects_unknown_names(capsys):
    from nova.cli import main

    assert main(["bench", "track", "--paths", "circle", "--controllers", "pd", "--duration", "6", "--settle", "1",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["plant"] == "quadx-1kg" and [r["path"] for r in out["results"]] == ["circle"]
    assert main(["bench", "track", "--paths", "spiral"]) == 2
    assert "unknown path or controller" in capsys.readouterr().err
    assert main(["bench", "track", "--set", "control.rate_command_lead_s=-1"]) == 2
    assert "rate_command_lead_s" in capsys.readouterr().err


def test_overrides_parse_to_a_nested_mapping_and_bad_ones_are_refused():
    tree = parse_overrides(["control.rate_command_lead_s=0.2", "control.reference.d_safe_m=8"],
                           {"control": {"vehicle": "quadx-1kg"}})
    assert tree == {"control": {"vehicle": "quadx-1kg", "rate_command_lead_s": 0.2,
                                "reference": {"d_safe_m": 8}}}
    base = {"control": {"reference": {"d_safe_m": 6}}}
    parse_overrides(["control.reference.d_safe_m=9"], base)
    assert base == {"control": {"reference": {"d_safe_m": 6}}}  # the mapping given is not changed
    for bad in ("control.rate_command_lead_s", "=3", "control..x=1", "control.vehicle=a: [b"):
        with pytest.raises(ConfigError):
            parse_overrides([bad])
    with pytest.raises(ConfigError, match="is a value, not a section"):
        parse_overrides(["a=1", "a.b=2"])
    with pytest.raises(TypeError, match="KEY=VALUE string"):
        parse_overrides([3])


def _post_pass(lam: float, offset_m: float = 0.3):
    # The barrier's reach with the seed's yaw on the target: the look-ahead yaw (default since 2026-12-25) turns the
    # body into the swerve and moves the λ = 6 pass from 1.87 to 2.09 m (docs/control.md, "CBF conservativeness").
    config = NovaConfig().updated({"control": {"vehicle": "quadx-1kg", "nmpc": {"cbf_lambda": lam},
                                               "reference": {"d_safe_m": 8.0, "look_ahead_max_deg": 0.0}}})
    return track.fly("line", "nmpc", config, "quadx-1kg", duration_s=16.0, post_offset_m=offset_m)


def test_the_cbf_passes_a_post_beside_the_path_within_two_radii_with_lambda_6_and_far_wider_with_2():
    """The issue's case: five points on a post 0.3 m off the 10 m/s line, CBF radius 1 m. The squared-distance
    HOCBF binds on a point within √(r² + 2v²/λ²) of the path: 7.1 m at λ = 2, 2.0 m at λ = 6."""
    wide, tight = _post_pass(2.0), _post_pass(6.0)
    assert not (wide.lost or tight.lost)
    assert wide.post_clearance_m > 4.0 and wide.post_swerve_m > 4.0
    assert 1.0 <= tight.post_clearance_m <= 2.0
    assert tight.post_swerve_m < wide.post_swerve_m / 2
    assert tight.height_min_m > 0.5  # the soft floor (1 m above the ground) holds within its softness


def test_a_post_is_refused_beside_any_path_but_the_line():
    with pytest.raises(ValueError, match="line path only"):
        track.fly("circle", post_offset_m=0.3)
    with pytest.raises(ValueError, match="speed_mps"):
        track.fly("line", speed_mps=0.0)
