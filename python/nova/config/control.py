"""Control section: the vehicle model, the NMPC and the reference generator."""

from __future__ import annotations

import math
from typing import Literal, Optional

from pydantic import Field, model_validator

from nova.config.base import ProfiledSection, Section, vector

# PX4's SIH quad-x (src/modules/sih/sih_params.c defaults): SIH_MASS 1 kg, SIH_T_MAX 5 N per motor,
# SIH_Q_MAX 0.1 N·m per motor, SIH_L_ROLL = SIH_L_PITCH = 0.2 m, SIH_IXX/IYY/IZZ 0.025/0.025/0.030 kg·m².
_SIH_U_MAX = 8.0  # chosen: the seed's command range, so u_min and the NMPC's input weights Qu keep their scale
_SIH_K_TAU = 4 * 5.0 / (4 * _SIH_U_MAX ** 2)  # 4·k_τ·u_max² = 20 N: 0.078125 N per unit²


class VehicleConfig(ProfiledSection):
    """Quadrotor model (seed: 1.3 kg, 25 cm motor span, thrust-to-weight ≈ 4 with u ∈ [0.05, 8]).

    The seed leaves k_τ, k_μ, l and J open. k_τ makes u = 8 on all four motors give 4·m·g:
    k_τ = 4·1.3·9.81 / (4·8²) ≈ 0.1993 N per unit². l is half the 25 cm diagonal motor span; k_μ = 0.016·k_τ
    (a typical drag-torque/thrust ratio of 1.6 cm); J of a 1.3 kg, 25 cm frame.

    Profiles (:meth:`profile`, or the section given as a name: ``control: {vehicle: quadx-1kg}``):
    ``seed`` = the defaults above (51 N total thrust); ``quadx-1kg`` = PX4's SIH quad-x, 1 kg and 20 N
    (docs/configuration.md, "Vehicle profiles").
    """

    PROFILE_KIND = "vehicle"
    PROFILES = {
        "seed": {},
        "quadx-1kg": {
            "mass_kg": 1.0,
            "k_tau": _SIH_K_TAU,
            "k_mu": _SIH_K_TAU * (0.1 / 5.0),  # SIH_Q_MAX / SIH_T_MAX = 2 cm
            "arm_length_m": 0.2 * math.sqrt(2.0),  # motors at (±0.2, ±0.2) m
            "inertia": [0.025, 0.025, 0.030],
            "u_min": 0.05,
            "u_max": _SIH_U_MAX,
        },
    }

    mass_kg: float = Field(1.3, gt=0, le=100)
    k_tau: float = Field(0.1993, gt=0, le=100, description="thrust per motor = k_tau·u² (N)")
    k_mu: float = Field(0.1993 * 0.016, gt=0, le=10, description="drag torque per motor = k_mu·u² (N·m)")
    arm_length_m: float = Field(0.125, gt=0, le=5, description="motor distance from the centre (m), X layout")
    inertia: vector(3, "diagonal of J (kg·m²)") = [0.010, 0.010, 0.018]
    u_min: float = Field(0.05, ge=0, le=100)
    u_max: float = Field(8.0, gt=0, le=100)
    rotor_drag: vector(3, "linear rotor drag per unit mass along body x, y, z (1/s) in the NMPC's model, acting on "
                          "the velocity through the air (still air: the velocity over the ground); x and y must be "
                          "equal; [0, 0, 0] is the seed's model (docs/control.md, \"Rotor drag in the model\")") = \
        [0.0, 0.0, 0.0]

    @model_validator(mode="after")
    def _bounds(self) -> "VehicleConfig":
        if self.u_min >= self.u_max:
            raise ValueError(f"u_min ({self.u_min}) must be < u_max ({self.u_max})")
        d = self.rotor_drag
        if not all(math.isfinite(x) and x >= 0 for x in d) or d[0] != d[1]:
            raise ValueError(f"rotor_drag must be finite, >= 0 and equal x and y (the NMPC's model takes drag symmetric "
                             f"in body x, y), got {d}")
        if min(self.inertia) <= 0:
            raise ValueError(f"inertia entries must be > 0, got {self.inertia}")
        return self

    @property
    def thrust_max_N(self) -> float:
        """Total thrust with every motor at u_max: 4·k_τ·u_max² (N)."""
        return 4.0 * self.k_tau * self.u_max ** 2


class NmpcConfig(Section):
    """Nonlinear MPC (seed: N = 10, dt = 0.2 s, Qx, Qu = I, Q_o = 20). Choices the seed leaves open are documented
    in docs/control.md: λ = 2, Q_max = 1 m, L1 slack weight 100 (20 let the loop cut through a 3-point cluster at 0.29 m, 100 keeps 1.75 m; acados diverged at 1e3, this solver stays finite there), soft
    velocity/rate boxes with weight 1e5, ū = 0 (the seed's; the measured steady hover error it causes is < 1 mm,
    below the issue's 0.1 m threshold, so the hover input stays an option only).
    """

    horizon: int = Field(10, ge=1, le=100, description="shooting intervals N")
    dt: float = Field(0.2, gt=0, le=5, description="interval length (s), RK4 integrated")
    Qx: vector(13, "state weights (p, v, q, ω); the quaternion's w and z weights (yaw) are 100, not 50: with "
               "the trail goal (control.reference.goal) the drone moves across the line of sight and must turn its "
               "camera faster (docs/control.md)") = [150, 100, 150, 15, 15, 15, 100, 15, 15, 100, 5, 5, 5]
    Qu: vector(4, "input weights") = [1.0, 1.0, 1.0, 1.0]
    Q_orbit: float = Field(
        20.0, ge=0, le=1e6, description="weight on body lateral velocity (v_y^B)²; with the trail goal the pipeline "
                                        "fades it out as that goal turns away from the line of sight "
                                        "(control.reference.trail_orbit_fade_deg): held at 20 it turned the body "
                                        "(and camera) toward the motion, off the target, while the drone moved "
                                        "across the line of sight (docs/control.md, \"Goal on the target's "
                                        "trail\")")
    v_max: float = Field(25.0, gt=0, le=200, description="velocity box (m/s)")
    omega_max: float = Field(40.0, gt=0, le=200, description="angular velocity box (rad/s)")
    cbf_lambda: float = Field(2.0, gt=0, le=100, description="HOCBF λ in ḧ + 2λḣ + λ²h ≥ 0 (1/s)")
    cbf_radius_m: float = Field(1.0, ge=0, le=50, description="CBF radius Q_max kept from obstacle points (m); the seed uses max(Q_x, Q_y) = 0.4 m, the default adds a margin")
    cbf_form: Literal["hocbf", "cone"] = Field(
        "hocbf", description="the obstacle rows' barrier: the seed's squared-distance HOCBF, or 'cone', the "
        "collision cone h = d·v' + ‖v'‖ √(‖d‖² − r²), which binds only on points the relative velocity heads into "
        "(docs/control.md, 'Which obstacle points, which barrier')")
    plan_gate_m: Optional[float] = Field(
        None, ge=0, le=50,
        description="None: every obstacle point gets CBF rows (the seed's). A distance (m): only the points that the "
        "last plan (straight-line relative motion before the first) passes closer than cbf_radius_m + this "
        "do, each moved at its velocity in T: a point the plan already clears by that margin cannot bind a "
        "barrier that is conservative at speed (docs/control.md, 'Which obstacle points, which barrier')")
    slack_weight: float = Field(100.0, gt=0, le=1e6, description="L1 penalty on CBF slacks")
    state_bound_weight: float = Field(1e5, gt=0, le=1e8, description="L1 penalty on velocity/rate box and tilt violations")
    tilt_max_deg: float = Field(180.0, gt=0, le=180, description="largest body-z angle from vertical on the predicted nodes (deg); 180 = no limit (the seed's)")
    shooting: Literal["multiple", "single"] = Field("multiple", description="multiple shooting (nodes kept, gaps closed by the QP) or single shooting (nodes = RK4 rollout)")
    gap_weight: float = Field(1e3, gt=0, le=1e8, description="L1 weight of the dynamics gaps in the multiple-shooting line-search merit")
    u_ref: Literal["hover", "zero"] = Field("zero", description="ū: the seed's 0 (default) or the hover input")
    max_iterations: int = Field(1, ge=1, le=100, description="SQP iterations per control step (1 = RTI)")
    max_obstacles: int = Field(
        10, ge=0, le=100,
        description="obstacle points K handled per step: the frame's TTC points (perception.obstacles.k = 10); with "
        "the geometry memory on (pipeline.geometry_memory), 16 holds its 6 points as well")
    qp_max_iterations: int = Field(2000, ge=1, le=100000, description="active-set iteration cap of the QP")

    @model_validator(mode="after")
    def _weights(self) -> "NmpcConfig":
        if min(self.Qx) < 0:
            raise ValueError(f"Qx entries must be >= 0, got {self.Qx}")
        if min(self.Qu) <= 0:
            raise ValueError(f"Qu entries must be > 0 (the QP Hessian must be positive definite), got {self.Qu}")
        return self


class ReferenceConfig(Section):
    """Goal shifting and ramp (seed reference generation), plus two terms the seed does not have (docs/control.md,
    "Disturbance feed-forward, field-of-view climb, rate lead"): the relative acceleration the NMPC's model lacks
    (target acceleration, rotor drag, wind, mass error), estimated from the IMU and the UKF's v_T, of which the
    part pushing the drone toward the target is fed forward over the horizon; and a climb above the vertical offset
    when the tilt that acceleration needs would put the target above the body-fixed camera's view."""

    d_safe_m: float = Field(6.0, gt=0, le=100, description="horizontal distance kept from the target (m)")
    ramp_s: float = Field(1.0, gt=0, le=60, description="ramp time blending the goal from the current position (s)")
    vertical_offset_m: float = Field(0.0, ge=-50, le=100, description="height above the target (m)")
    goal: Literal["trail", "line_of_sight"] = Field(
        "trail",
        description="where on the d_safe circle around the target the goal lies: 'trail' = where the target's own "
        "past path crosses it (dead-reckoned from the drone's velocity over the ground, "
        "nova.estimation.TargetTrail), so the drone follows the target around a corner instead of cutting it; "
        "'line_of_sight' = the seed's, on the line target → drone. With the trail all 24 whole missions (four, "
        "seeds 0–5) meet the goals; the line of sight collides 10 times in the 6 whole urban missions. It falls "
        "back to the line of sight where v_W is not observed (docs/control.md, \"Goal on the target's trail\")")
    trail_max_angle_deg: float = Field(
        60.0, gt=0, le=180, description="the trail goal's bearing is kept within this angle of the line of sight "
                                        "(deg)")
    trail_max_age_s: float = Field(
        3.0, gt=0, le=120, description="trail points older than this are dropped (s): their error grows with age "
                                       "as the integral of the world-velocity error. A target slower than d_safe "
                                       "/ this age (or stopped) leaves no trail beyond d_safe, and the goal goes "
                                       "back to the line of sight")
    trail_orbit_fade_deg: float = Field(
        10.0, gt=0, le=180, description="the NMPC's orbit weight falls linearly from control.nmpc.Q_orbit to 0 as "
                                        "the trail goal's angle from the line of sight grows to this (deg)")
    trail_max_odometry_age_s: float = Field(
        3.0, gt=0, le=60, description="the trail goal needs a world-velocity correction by the depth odometry at "
                                      "most this long ago (s; pairs are 0.1–0.7 s apart); without it the trail is "
                                      "IMU dead reckoning and the goal goes back to the line of sight. In a 90° turn "
                                      "the pairs fail for 2–3 s while v_W stays good: 1.5 s (the value before "
                                      "2026-12-25) put the goal on the line of sight in the middle of the turn; the "
                                      "std gate, which grows during the dead reckoning, is the check within it "
                                      "(docs/control.md, \"The gates that turn the goal\")")
    trail_max_horizontal_age_s: Optional[float] = Field(
        None, gt=0, le=600, description="None (the default): not checked. A time (s): the trail goal also needs a pair "
                                        "that placed v_W horizontally (at least one horizontal direction to 1 m/s) "
                                        "at most this long ago: a ground plane seen from above corrects only the "
                                        "vertical. 5 s was measured with the IMU's own bias prior (docs/estimation.md,"
                                        " 'The IMU's own bias prior'): it keeps elevated-tracking under the "
                                        "realistic sensing, but turns the trail off before the urban maze's first "
                                        "turn, where the odometry placed nothing horizontally for 7 s")
    trail_max_velocity_std_mps: float = Field(
        1.0, gt=0, le=100, description="the trail goal also needs the world-velocity filter's horizontal std (m/s; "
                                       "across the trail's bearing, or its larger eigenvalue: trail_std_direction) "
                                       "at most this: a view the depth odometry cannot place horizontally (a "
                                       "ground plane seen from above) leaves it to grow, and the goal goes back "
                                       "to the line of sight. 1 m/s: the crossing the goal turns to is ≈ 1 s old "
                                       "(d_safe / the target's speed in the urban maze and over elevated-tracking's "
                                       "field), so a 1σ error moves it by the CBF radius. 1.5 (before 2026-12-25, on "
                                       "the larger eigenvalue) opened the trail under the realistic sensing where "
                                       "the filter's std across was 1.4–1.8 m/s and v_W 6–10 m/s off "
                                       "(docs/control.md, \"The gates that turn the goal\")")
    trail_std_direction: Literal["largest", "across"] = Field(
        "across", description="which std of v_W the trail's gates (trail_max_velocity_std_mps, trail_angle_sigmas) "
                              "read: 'across' (the default since 2026-12-25), its std across the trail's bearing "
                              "from the target (the direction in which a v_W error turns the goal; along the "
                              "bearing it moves the crossing along the trail): in a corridor the walls place v_W "
                              "across the line of sight and not along it; 'largest', the larger eigenvalue of "
                              "its horizontal block, which closed the gate at the urban maze's corners "
                              "(docs/control.md, \"The gates that turn the goal\")")
    trail_angle_sigmas: float = Field(
        0.0, ge=0, le=10, description="k > 0: the trail goal follows the trail's angle from the line of sight only "
                                      "where it exceeds atan(k σ_v a / d_safe), σ_v the world-velocity filter's "
                                      "horizontal std (m/s) and a the time since the target passed the d_safe "
                                      "crossing (s): σ_v held since then moves the crossing σ_v a across. Within "
                                      "that angle the goal stays on the line of sight. 0: off (docs/control.md, "
                                      "\"Goal on the target's trail\")")
    trail_turn_rate_deg_s: float = Field(
        45.0, gt=0, le=3600, description="the goal's angle from the line of sight moves toward the trail's (or back "
                                         "to 0 without a trail) at most this fast (deg/s): no goal jumps")
    trail_spacing_m: float = Field(
        0.25, gt=0, le=10, description="a trail point is kept each time the target has moved this far (m)")
    disturbance_feedforward: Literal["off", "closing", "target", "drone", "drone+closing", "all"] = Field(
        "closing", description="what of the estimated relative acceleration is fed forward over the horizon: "
                               "'closing' = the target's part that pushes the drone toward it, along the line of "
                               "sight (braking, turns); 'target' = the target's whole estimated acceleration; "
                               "'drone' = the drone's own from the IMU (drag, wind, mass "
                               "error); 'all'; 'off'. The estimate always drives the field-of-view climb. "
                               "Measured in docs/control.md: only 'closing' helped")
    disturbance_bandwidth_rad_s: float = Field(
        8.0, gt=0, le=50, description="bandwidth ω of the target-acceleration observer on v_T (critically damped, "
                                      "1/s)")
    disturbance_imu_bandwidth_rad_s: float = Field(
        5.0, gt=0, le=100, description="low-pass bandwidth of the drone's own disturbance from the IMU (1/s)")
    disturbance_max_mps2: float = Field(
        6.0, ge=0, le=50, description="largest fed-forward disturbance, per horizontal norm and vertically (m/s²)")
    fov_margin_deg: float = Field(
        12.0, ge=0, le=90, description="the target may sit this far above the optical axis before the reference "
                                       "climbs (deg; the D455's vertical half field of view is 29°)")
    fov_max_extra_height_m: float = Field(
        4.0, ge=0, le=50, description="largest climb above the vertical offset for the field of view (m); 0 = off")
    fov_climb_rate_mps: float = Field(
        1.5, gt=0, le=20, description="rate limit of that climb and of its release (m/s)")
    look_ahead_max_deg: float = Field(
        25.0, ge=0, le=35, description="the yaw reference turns the camera from the target toward the drone's "
                                       "velocity over the ground by at most this (deg; 0 = off, the seed's yaw on "
                                       "the target; 25 by default since 2026-12-25): the drone follows the trail "
                                       "round a corner 50–85° off its camera's axis, into what it last saw "
                                       "seconds ago, and v_W is not known well enough (1–3 m/s off on some urban "
                                       "seeds) to place what it saw then. The target stays in view: the colour "
                                       "camera's horizontal half field of view is 44°, a target's half width at "
                                       "d_safe ≈ 10°. On 100 untouched urban seeds 1 run collided against 2 off; "
                                       "under the realistic sensing 2 of 10 against 1 (it turns toward a v_W "
                                       "that sensing does not know; docs/control.md, \"Look where you go\")")
    look_ahead_speed_mps: vector(2, "the look-ahead grows from 0 to full between these speeds over the ground "
                                    "(m/s): the velocity's direction means nothing in a hover") = [0.5, 1.5]
    look_ahead_s: float = Field(
        0.6, ge=0, le=5, description="the velocity the look-ahead turns toward is the one the NMPC's last plan "
                                     "flies this far ahead (s; its velocity change in T added to v_W): round a "
                                     "corner the velocity swings 70° within a second, and the camera has to be "
                                     "there first. 0: the velocity now")
    look_ahead_tau_s: float = Field(
        0.3, gt=0, le=10, description="time constant of the look-ahead's low-pass (s): the velocity's direction "
                                      "jitters with the world-velocity estimate")
    floor_clearance_m: float = Field(
        1.0, ge=0, le=50, description="the NMPC keeps the drone this high above the ground estimated under the "
                                      "target (its box's bottom edge), as a soft floor on the predicted nodes; "
                                      "below that height after take-off, the floor is the highest height reached "
                                      "(m; 0 = no floor)")
    floor_rise_mps: float = Field(
        1.0, gt=0, le=50, description="the floor rises by at most this speed (m/s; it falls at once): a jump of the "
                                      "ground estimate (a wrong box bottom) must not become a sudden climb")

    @model_validator(mode="after")
    def _look_ahead_speeds(self) -> "ReferenceConfig":
        lo, hi = self.look_ahead_speed_mps
        if not 0 <= lo < hi:
            raise ValueError(f"look_ahead_speed_mps must be [low, high] with 0 <= low < high (m/s), got "
                             f"{self.look_ahead_speed_mps}")
        return self


class HoverThrustConfig(Section):
    """Online estimate of the hover thrust (PX4's mc_hover_thrust_estimator; docs/control.md, "Thrust honesty"):
    a scalar Kalman filter on θ, the fraction of the model's full thrust that holds the real vehicle in hover,
    from the commanded thrust against the IMU's specific force along body z. The NMPC, the disturbance observer
    and the hold then see the mass m_eff = θ̂ · T_max / g (their thrust stays in the model's newtons, the unit
    the flight controller takes it in). On by default since 2026-12-25 (docs/control.md, "Thrust honesty"); off,
    the NMPC flies the model's mass."""

    enabled: bool = Field(True, description="estimate the hover thrust and scale the NMPC's mass by it")
    init_std: float = Field(0.1, gt=0, le=1, description="initial std of θ (fraction of full thrust); PX4's "
                                                         "HTE_HT_ERR_INIT")
    process_std: float = Field(0.0035, ge=0, le=1, description="random walk of θ (per √s): with accel_noise_mps2 "
                                                               "at 50 Hz a steady-state time constant of ≈ 0.5 s "
                                                               "and ≈ 1 % std of θ̂ (docs/control.md); a sudden "
                                                               "change inside the innovation gate is followed at "
                                                               "that pace, a larger one by the variance bump")
    accel_noise_mps2: float = Field(0.5, gt=0, le=50, description="std of the specific force along body z about "
                                                                  "g·c/θ (m/s²): IMU noise, motor lag, drag")
    accel_gate_mps2: float = Field(3.0, gt=0, le=50, description="fuse only while the vertical acceleration "
                                                                 "|(R f_B)_z − g| is below this (m/s²)")
    innovation_gate: float = Field(3.0, gt=0, le=100, description="fuse only innovations within this many std; "
                                                                  "PX4's HTE_ACC_GATE")
    command_min: float = Field(0.05, ge=0, le=1, description="fuse only commands c (fraction of full thrust) "
                                                             "within [command_min, command_max]: at the limits "
                                                             "the mixer does not deliver what was asked")
    command_max: float = Field(0.95, gt=0, le=1, description="see command_min")
    hover_min: float = Field(0.1, gt=0, lt=1, description="θ̂ is kept within [hover_min, hover_max]; PX4's "
                                                          "MPC_THR_HOVER range")
    hover_max: float = Field(0.9, gt=0, le=1, description="see hover_min")
    max_speed_mps: float = Field(
        10.0, gt=0, le=100, description="fuse only while the drone's estimated speed over the ground is below this "
                                        "(m/s; PX4's HTE_VXY_THR): in fast forward flight the rotor drag along "
                                        "body z lowers f_z (θ̂ read 8 % high at 60 km/h in forest-trail)")
    airborne_height_m: float = Field(
        0.5, gt=0, le=50, description="the drone counts as airborne above this height over the ground estimated "
                                      "under the target (m; the missions start at 0.15 m); without a ground "
                                      "estimate, once it rose this much above its lowest estimated height")
    takeoff_ramp_per_s: float = Field(
        0.5, ge=0, le=10, description="on the ground, while the command asks for more than θ̂, θ̂ rises by this "
                                      "× the model's hover thrust per second (a take-off ramp: the NMPC has no "
                                      "integral action)")

    @model_validator(mode="after")
    def _ranges(self) -> "HoverThrustConfig":
        if self.command_min >= self.command_max:
            raise ValueError(f"command_min ({self.command_min}) must be < command_max ({self.command_max})")
        if self.hover_min >= self.hover_max:
            raise ValueError(f"hover_min ({self.hover_min}) must be < hover_max ({self.hover_max})")
        return self


class SaturationConfig(Section):
    """What the controller does when its command saturates: attitude before thrust (docs/control.md, "Thrust
    honesty"). Of these only the flip guard is on by default; each action logs one warning per controller."""

    thrust_max_fraction: float = Field(
        1.0, ge=0.5, le=1, description="the collective thrust sent is at most this fraction of the model's full "
                                       "thrust, the rest left to the rate loop's torques (attitude before "
                                       "thrust, as PX4's mixer desaturates); 1 = no cap")
    tilt_guard: bool = Field(
        False, description="when the estimated tilt exceeds control.nmpc.tilt_max_deg (the NMPC's tilt rows are "
                           "soft and linearised), the roll/pitch rate command is corrected so that the tilt "
                           "returns to the limit at tilt_return_rate; needs a tilt limit below 180°")
    tilt_return_rate: float = Field(5.0, gt=0, le=100, description="rate of that return (1/s)")
    flip_guard_deg: Optional[float] = Field(
        60.0, gt=0, lt=180,
        description="the same guard at this tilt (deg) whatever tilt_guard says: a flip guard, not a tracking "
                    "limit (the ideal whole missions pitch at most 42°; under realistic sensing the NMPC, chasing a "
                    "target 21 m ahead in forest-trail seed 44, pitched through 90° to 158°, docs/control.md "
                    "'Flip guard'); the NMPC's own tilt rows stay off (control.nmpc.tilt_max_deg). None: no guard")


class DragEstimateConfig(Section):
    """In-flight estimate of the rotor drag along body x and y (``nova.control.DragEstimator``; docs/control.md,
    "Rotor drag in the model"): a scalar Kalman filter on d_xy from the accelerometer's body x, y against the
    velocity over the ground in body axes (still air), f_B,xy = −d_xy v_B,xy. It starts from
    control.vehicle.rotor_drag's x and sets the NMPC's model drag (z stays the configured one). Off by default,
    like the drag model."""

    enabled: bool = Field(False, description="estimate d_xy in flight and give it to the NMPC's model")
    init_std: float = Field(0.2, gt=0, le=5, description="initial std of d_xy (1/s)")
    process_std: float = Field(0.01, ge=0, le=5, description="random walk of d_xy (1/s per √s)")
    accel_noise_mps2: float = Field(0.5, gt=0, le=50, description="std of the accelerometer's body x, y about "
                                                                  "−d_xy v (m/s²): IMU noise, gusts, wind")
    min_speed_mps: float = Field(3.0, ge=0, le=100, description="fuse only while the horizontal velocity in body "
                                                                "axes is at least this (m/s)")
    max_rate_rad_s: float = Field(2.0, gt=0, le=100, description="fuse only while |ω| is below this (rad/s): an "
                                                                 "IMU off the centre of mass reads its lever arm's "
                                                                 "centripetal acceleration")
    max_drag: float = Field(2.0, gt=0, le=20, description="d̂_xy is kept within [0, max_drag] (1/s)")


class ControlConfig(Section):
    vehicle: VehicleConfig = Field(VehicleConfig(), description="the vehicle model; a profile name "
                                   "(VehicleConfig.PROFILES: seed, quadx-1kg) or its values")
    nmpc: NmpcConfig = NmpcConfig()
    reference: ReferenceConfig = ReferenceConfig()
    hover_thrust: HoverThrustConfig = HoverThrustConfig()
    drag_estimate: DragEstimateConfig = DragEstimateConfig()
    saturation: SaturationConfig = SaturationConfig()
    rate_hz: float = Field(50.0, gt=0, le=1000, description="control loop rate (Hz): the tick of the onboard loop "
                           "and the NMPC's warm-start shift 1/rate_hz")
    rate_command_lead_s: float = Field(
        0.3, ge=0, le=2, description="the body-rate command is the NMPC plan's ω this far ahead (s), linearly "
                                     "interpolated between nodes (the NMPC's own command is node 1, dt ahead); the "
                                     "lead covers the rate loop's and the motors' lag (docs/control.md)")

    @model_validator(mode="after")
    def _tilt_guard_needs_a_limit(self) -> "ControlConfig":
        if self.saturation.tilt_guard and self.nmpc.tilt_max_deg >= 180.0:
            raise ValueError("control.saturation.tilt_guard needs a tilt limit: set control.nmpc.tilt_max_deg "
                             f"below 180 (got {self.nmpc.tilt_max_deg})")
        return self
