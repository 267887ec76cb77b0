"""The look-ahead yaw (control.reference.look_ahead_*): the camera turned from the target toward where the drone
goes, as far as the target stays in view (docs/control.md, "Look where you go")."""

import math

import numpy as np
import pytest

from nova._core import geometry as g
from nova.config import NovaConfig, parse_overrides
from nova.control import ControlInput, NmpcController
from nova.control.look_ahead import LookAheadYaw, target_yaw


def test_target_yaw_centres_the_target():
    # The target on the centre column: the drone's own yaw; 65 px right of it at fx 325: atan(0.2) to the right.
    assert target_yaw(np.array([-6.0, 0.0, 0.0]), 0.4, 323.1, 325.2, 323.1) == pytest.approx(0.4)
    assert target_yaw(np.array([-6.0, 0.0, 0.0]), 0.4, 323.1 + 65.04, 325.2, 323.1) == pytest.approx(
        0.4 - math.atan(0.2), abs=1e-9)
    # Without a box: the line of sight to T's origin.
    assert target_yaw(np.array([-6.0, 0.0, 0.0]), 1.0, None, 325.2, 323.1) == pytest.approx(0.0)
    assert target_yaw(np.array([0.0, -6.0, 0.0]), 1.0, None, 325.2, 323.1) == pytest.approx(math.pi / 2)


def test_offset_toward_the_velocity_clipped_and_faded_in():
    la = LookAheadYaw(25.0, [0.5, 1.5], 0.3)
    lim = math.radians(25.0)
    assert la.wanted(0.0, np.array([0.0, 4.0, 0.0])) == pytest.approx(lim)        # 90° left: clipped
    assert la.wanted(0.0, np.array([0.0, -4.0, 0.0])) == pytest.approx(-lim)      # 90° right
    v10 = 4.0 * np.array([math.cos(math.radians(10)), math.sin(math.radians(10)), 0.0])
    assert la.wanted(0.0, v10) == pytest.approx(math.radians(10.0))               # inside the limit: all of it
    assert la.wanted(math.radians(10.0), v10) == pytest.approx(0.0, abs=1e-12)    # already looking there
    assert la.wanted(0.0, np.array([0.0, 0.4, 0.0])) == 0.0                       # below the ramp: hover
    assert la.wanted(0.0, np.array([0.0, 1.0, 0.0])) == pytest.approx(0.5 * lim)  # half-way up the ramp
    assert la.wanted(0.0, None) == 0.0
    assert la.wanted(0.0, np.array([np.nan, 1.0, 0.0])) == 0.0
    # The bearing wraps: a velocity at 170° seen from a yaw of −170° is 20° to the right, not 340° to the left.
    v170 = 4.0 * np.array([math.cos(math.radians(170)), math.sin(math.radians(170)), 0.0])
    assert la.wanted(math.radians(-170.0), v170) == pytest.approx(math.radians(-20.0))
    # Straight behind the camera: turned the full limit one way (the way round is arbitrary, not 0).
    assert abs(la.wanted(0.0, np.array([-4.0, 1e-9, 0.0]))) == pytest.approx(lim)
    off = LookAheadYaw(0.0, [0.5, 1.5], 0.3)
    assert not off.enabled and off.wanted(0.0, np.array([0.0, 4.0, 0.0])) == 0.0


def test_offset_is_low_passed_and_reset():
    la = LookAheadYaw(25.0, [0.5, 1.5], 0.3)
    v = np.array([0.0, 4.0, 0.0])
    assert la.update(0.0, 0.0, v) == 0.0                                           # starts on the target
    assert la.update(0.3, 0.0, v) == pytest.approx(math.radians(25.0) * (1 - math.exp(-1.0)))
    for k in range(2, 40):
        la.update(0.3 * k, 0.0, v)
    assert la.offset_rad == pytest.approx(math.radians(25.0), rel=1e-6)
    la.reset()
    assert la.offset_rad == 0.0


@pytest.mark.parametrize("kw", [dict(max_deg=-1.0), dict(max_deg=90.0), dict(max_deg=math.nan),
                                dict(speed_mps=[1.5, 0.5]), dict(speed_mps=[-1.0, 1.0]), dict(tau_s=0.0)])
def test_bad_settings_are_refused(kw):
    args = dict(max_deg=25.0, speed_mps=[0.5, 1.5], tau_s=0.3) | kw
    with pytest.raises(ValueError):
        LookAheadYaw(**args)


def test_config_refuses_a_reversed_speed_ramp():
    with pytest.raises(ValueError, match="look_ahead_speed_mps"):
        NovaConfig().updated(parse_overrides(["control.reference.look_ahead_speed_mps=[2.0, 1.0]"]))
    with pytest.raises(ValueError):
        NovaConfig().updated(parse_overrides(["control.reference.look_ahead_max_deg=50"]))


def _yaw_rate_after(max_deg: float, ticks: int = 25):
    cfg = NovaConfig().updated(parse_overrides([f"control.reference.look_ahead_max_deg={max_deg}"]))
    ctl = NmpcController(cfg, d_safe_m=6.0, vertical_offset_m=1.0)
    q = np.asarray(g.yaw_quat(0.0), dtype=float)
    p_T, v_T = np.array([-6.0, 0.0, 1.0]), np.zeros(3)
    out = None
    for k in range(ticks):
        # Behind the target at d_safe, facing it, keeping pace with it while both fly left (+y) over the ground.
        out = ctl.command(ControlInput(t=0.02 * k, p_T=p_T, v_T=v_T, q_TB=q, w_B=np.zeros(3),
                                       v_W=np.array([0.0, 4.0, 0.0])))
    return ctl.yaw_offset_rad, out


def test_controller_turns_the_camera_toward_the_velocity():
    off, out = _yaw_rate_after(25.0)
    assert out.ok
    assert 0.0 < off <= math.radians(25.0) + 1e-12
    assert out.body_rates[2] > 0.05                      # yawing left, toward the motion
    off0, out0 = _yaw_rate_after(0.0)
    assert off0 == 0.0 and out0.ok
    assert abs(out0.body_rates[2]) < 1e-3                # the seed's yaw: stays on the target
