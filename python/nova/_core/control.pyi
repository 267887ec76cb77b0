"""
Quadrotor model, reference generation and the SQP-RTI NMPC with HOCBFs.
"""
from __future__ import annotations
import numpy
import numpy.typing
import typing
__all__: list[str] = ['Nmpc', 'NmpcResult', 'NmpcSettings', 'QuadrotorParams', 'ReferenceGenerator', 'ReferenceSettings', 'cone_cbf', 'hocbf', 'make_reference', 'quadrotor_dynamics', 'rk4_step', 'rk4_step_sensitivities', 'solve_qp']
class QuadrotorParams:
    """
    Quadrotor constants (SI): thrust per motor k_tau·u², drag torque k_mu·u², X layout.
    """
    def __init__(self, mass: typing.SupportsFloat | typing.SupportsIndex = 1.3, k_tau: typing.SupportsFloat | typing.SupportsIndex = 0.1993, k_mu: typing.SupportsFloat | typing.SupportsIndex = 0.0031888000000000003, arm_length: typing.SupportsFloat | typing.SupportsIndex = 0.125, inertia: typing.Any = (0.01, 0.01, 0.018), gravity: typing.SupportsFloat | typing.SupportsIndex = 9.81, u_min: typing.SupportsFloat | typing.SupportsIndex = 0.05, u_max: typing.SupportsFloat | typing.SupportsIndex = 8.0, drag_xy: typing.SupportsFloat | typing.SupportsIndex = 0.0, drag_z: typing.SupportsFloat | typing.SupportsIndex = 0.0) -> None:
        ...
    @property
    def arm_length(self) -> float:
        ...
    @property
    def drag_xy(self) -> float:
        """
        rotor drag per unit mass along body x, y (1/s)
        """
    @property
    def drag_z(self) -> float:
        """
        rotor drag per unit mass along body z (1/s)
        """
    @property
    def gravity(self) -> float:
        ...
    @property
    def hover_input(self) -> float:
        """
        sqrt(m g / (4 k_tau))
        """
    @property
    def inertia(self) -> numpy.typing.NDArray[numpy.float64]:
        ...
    @property
    def k_mu(self) -> float:
        ...
    @property
    def k_tau(self) -> float:
        ...
    @property
    def mass(self) -> float:
        ...
    @property
    def max_thrust(self) -> float:
        """
        4 k_tau u_max² (N)
        """
    @property
    def u_max(self) -> float:
        ...
    @property
    def u_min(self) -> float:
        ...
class NmpcSettings:
    """
    NMPC settings (seed weights by default); validated by Nmpc().
    """
    def __init__(self, model: QuadrotorParams = ..., horizon: typing.SupportsInt | typing.SupportsIndex = 10, dt: typing.SupportsFloat | typing.SupportsIndex = 0.2, Qx: typing.Any = (150, 100, 150, 15, 15, 15, 50, 15, 15, 50, 5, 5, 5), Qu: typing.Any = (1, 1, 1, 1), Q_orbit: typing.SupportsFloat | typing.SupportsIndex = 20.0, v_max: typing.SupportsFloat | typing.SupportsIndex = 25.0, omega_max: typing.SupportsFloat | typing.SupportsIndex = 40.0, cbf_lambda: typing.SupportsFloat | typing.SupportsIndex = 2.0, cbf_radius: typing.SupportsFloat | typing.SupportsIndex = 1.0, slack_weight: typing.SupportsFloat | typing.SupportsIndex = 100.0, state_bound_weight: typing.SupportsFloat | typing.SupportsIndex = 100000.0, u_ref: str = 'zero', max_iterations: typing.SupportsInt | typing.SupportsIndex = 1, step_tol: typing.SupportsFloat | typing.SupportsIndex = 1e-08, max_obstacles: typing.SupportsInt | typing.SupportsIndex = 10, shift_s: typing.SupportsFloat | typing.SupportsIndex = 0.02, qp_max_iterations: typing.SupportsInt | typing.SupportsIndex = 2000, line_search_steps: typing.SupportsInt | typing.SupportsIndex = 8, tilt_max: typing.SupportsFloat | typing.SupportsIndex = 3.141592653589793, multiple_shooting: bool = True, gap_weight: typing.SupportsFloat | typing.SupportsIndex = 1000.0, cbf_form: str = 'hocbf') -> None:
        ...
    @property
    def Q_orbit(self) -> float:
        ...
    @property
    def Qu(self) -> numpy.typing.NDArray[numpy.float64]:
        ...
    @property
    def Qx(self) -> numpy.typing.NDArray[numpy.float64]:
        ...
    @property
    def cbf_form(self) -> str:
        ...
    @property
    def cbf_lambda(self) -> float:
        ...
    @property
    def cbf_radius(self) -> float:
        ...
    @property
    def dt(self) -> float:
        ...
    @property
    def gap_weight(self) -> float:
        ...
    @property
    def horizon(self) -> int:
        ...
    @property
    def line_search_steps(self) -> int:
        ...
    @property
    def max_iterations(self) -> int:
        ...
    @property
    def max_obstacles(self) -> int:
        ...
    @property
    def model(self) -> QuadrotorParams:
        ...
    @property
    def multiple_shooting(self) -> bool:
        ...
    @property
    def omega_max(self) -> float:
        ...
    @property
    def qp_max_iterations(self) -> int:
        ...
    @property
    def shift_s(self) -> float:
        ...
    @property
    def slack_weight(self) -> float:
        ...
    @property
    def state_bound_weight(self) -> float:
        ...
    @property
    def step_tol(self) -> float:
        ...
    @property
    def tilt_max(self) -> float:
        """
        Largest body-z angle from vertical (rad; pi: no limit).
        """
    @property
    def u_ref(self) -> str:
        ...
    @property
    def v_max(self) -> float:
        ...
class NmpcResult:
    """
    One NMPC step: input, prediction, solver report, flight command.
    """
    def __repr__(self) -> str:
        ...
    @property
    def U(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        Inputs (N, 4).
        """
    @property
    def X(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        Predicted states (N+1, 13) = [p_T, v_T, q_TB wxyz, ω_B].
        """
    @property
    def body_rates(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        Body-rate command (rad/s): ω_B of the predicted node x_1.
        """
    @property
    def cost(self) -> float:
        """
        Merit (objective with the L1 penalties) of the prediction.
        """
    @property
    def iterations(self) -> int:
        """
        SQP iterations.
        """
    @property
    def max_bound_violation(self) -> float:
        """
        Largest excess of the predicted nodes over the velocity / rate boxes (m/s or rad/s) or below the floor (m).
        """
    @property
    def max_gap(self) -> float:
        """
        Largest dynamics gap |RK4(x_k, u_k) − x_{k+1}|∞ of the predicted nodes (0 in single shooting).
        """
    @property
    def max_slack(self) -> float:
        """
        Largest CBF violation max(0, −c) of the last QP.
        """
    @property
    def max_tilt(self) -> float:
        """
        Largest body-z angle from vertical on nodes 1..N (rad).
        """
    @property
    def ok(self) -> bool:
        """
        status == 'success'; otherwise the command is the hover fallback.
        """
    @property
    def qp_iterations(self) -> int:
        """
        Active-set iterations (all SQP iterations).
        """
    @property
    def solve_cpu_us(self) -> float:
        """
        Process CPU time of the C++ solve (µs); differs from the wall time when the OS preempts.
        """
    @property
    def solve_time_us(self) -> float:
        """
        Wall time inside the C++ solve (µs).
        """
    @property
    def status(self) -> str:
        """
        'success', 'qp_max_iterations', 'qp_infeasible', 'qp_failed' or 'non_finite'.
        """
    @property
    def step_length(self) -> float:
        """
        Line-search step of the last SQP iteration.
        """
    @property
    def thrust_N(self) -> float:
        """
        Collective thrust k_tau Σ u0² (N).
        """
    @property
    def thrust_normalized(self) -> float:
        """
        thrust_N / max_thrust in [0, 1].
        """
    @property
    def u0(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        First motor input (4,).
        """
class Nmpc:
    """
    SQP-RTI NMPC with soft HOCBF obstacle rows (dual active-set QP, no allocation).
    """
    def __init__(self, settings: NmpcSettings) -> None:
        ...
    def reset(self) -> None:
        """
        Forget the warm start.
        """
    def set_air_velocity(self, c_T: typing.Any, rate: typing.Any = None) -> None:
        """
        The velocity of T's origin through the air (m/s, T axes) that the model's rotor drag acts on, from the next solve on, changing at `rate` (m/s²; None: constant) over the horizon; nothing changes without drag in the model.
        """
    def set_drag(self, drag_xy: typing.SupportsFloat | typing.SupportsIndex, drag_z: typing.SupportsFloat | typing.SupportsIndex) -> None:
        """
        The model's rotor drag (1/s per unit mass along body x = y, and z) from the next solve on.
        """
    def set_floor(self, z_min: typing.SupportsFloat | typing.SupportsIndex) -> None:
        """
        Soft floor p_z >= z_min (m, in T) on the predicted nodes from the next solve on, weighted like the velocity box; -inf (the default) turns it off.
        """
    def set_mass(self, mass_kg: typing.SupportsFloat | typing.SupportsIndex) -> None:
        """
        The model's mass (kg) from the next solve on: the hover-thrust estimate's effective mass θ̂·T_max/g (the thrust command stays in the model's newtons); ū follows when u_ref is hover.
        """
    def set_orbit_weight(self, q_orbit: typing.SupportsFloat | typing.SupportsIndex) -> None:
        """
        The orbit weight Q_o on (v_y^B)² from the next solve on.
        """
    def set_warm_start(self, U: typing.Any) -> None:
        """
        Replace the warm-start inputs (N, 4).
        """
    def solve(self, x0: typing.Any, reference: typing.Any, obstacles_T: typing.Any = None, obstacle_velocities_T: typing.Any = None) -> NmpcResult:
        """
        One control step. x0 (13,) = [p_T, v_T, q_TB wxyz, ω_B]; reference (13,) or (N+1, 13); obstacles_T (K, 3) points in T (K ≤ max_obstacles) or None; obstacle_velocities_T (K, 3) or (3,) (one for all points) their velocities in T, or None (static in T). A point static in the world moves in T at −v_target.
        """
    @property
    def air_velocity(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        The air velocity c in use.
        """
    @property
    def air_velocity_rate(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        The air velocity's rate over the horizon in use (m/s²).
        """
    @property
    def drag(self) -> tuple[float, float]:
        """
        The model's rotor drag in use (drag_xy, drag_z), 1/s.
        """
    @property
    def floor(self) -> float:
        """
        The floor z_min (m, in T; -inf: off).
        """
    @property
    def mass(self) -> float:
        """
        The model's mass in use (kg).
        """
    @property
    def orbit_weight(self) -> float:
        """
        The orbit weight Q_o in use.
        """
    @property
    def settings(self) -> NmpcSettings:
        ...
    @property
    def u_ref(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        ū used in the cost.
        """
class ReferenceSettings:
    """
    Reference generation: d_safe, ramp, vertical offset.
    """
    def __init__(self, d_safe: typing.SupportsFloat | typing.SupportsIndex = 6.0, ramp_s: typing.SupportsFloat | typing.SupportsIndex = 1.0, vertical_offset: typing.SupportsFloat | typing.SupportsIndex = 0.0, fx: typing.SupportsFloat | typing.SupportsIndex = 325.2, cx: typing.SupportsFloat | typing.SupportsIndex = 323.1, horizon: typing.SupportsInt | typing.SupportsIndex = 10, dt: typing.SupportsFloat | typing.SupportsIndex = 0.2) -> None:
        ...
    @property
    def cx(self) -> float:
        ...
    @property
    def d_safe(self) -> float:
        ...
    @property
    def dt(self) -> float:
        ...
    @property
    def fx(self) -> float:
        ...
    @property
    def horizon(self) -> int:
        ...
    @property
    def ramp_s(self) -> float:
        ...
    @property
    def vertical_offset(self) -> float:
        ...
class ReferenceGenerator:
    """
    Stateful reference generator (keeps its settings).
    """
    def __init__(self, settings: ReferenceSettings) -> None:
        ...
    def generate(self, p_T: typing.Any, q_TB: typing.Any, t_since_start: typing.SupportsFloat | typing.SupportsIndex, pixel_x: typing.Any = None, a_dist_T: typing.Any = None, extra_height: typing.SupportsFloat | typing.SupportsIndex = 0.0, yaw_offset: typing.SupportsFloat | typing.SupportsIndex = 0.0, goal_direction: typing.Any = None) -> numpy.typing.NDArray[numpy.float64]:
        """
        Reference (N+1, 13) from the robot position p_T (m), attitude q_TB [w, x, y, z], time since the start of the approach (s) and the target's pixel column x (px; None: line-of-sight yaw). a_dist_T (m/s², T; None: zero): relative acceleration the NMPC's model lacks, fed forward over the horizon (p̄_k −= ½ a t_k², v̄_k = −a t_k, q̄ tilted along −a − g). extra_height (m) is added to the vertical offset, yaw_offset (rad) to the yaw reference. goal_direction (2, T; None or zero: the line of sight): the goal's horizontal bearing from the target, at d_safe.
        """
    @property
    def settings(self) -> ReferenceSettings:
        ...
def cone_cbf(x: typing.Any, u: typing.Any, s_T: typing.Any, params: QuadrotorParams, cbf_lambda: typing.SupportsFloat | typing.SupportsIndex = 2.0, radius: typing.SupportsFloat | typing.SupportsIndex = 1.0, w_T: typing.Any = None) -> dict:
    """
    Collision-cone barrier terms h = d·v' + ν ρ, ḣ, c = ḣ + λh and ∂c/∂x, ∂c/∂u (cbf.hpp; h_ddot is 0); w_T is the point's velocity in T (None: 0).
    """
def hocbf(x: typing.Any, u: typing.Any, s_T: typing.Any, params: QuadrotorParams, cbf_lambda: typing.SupportsFloat | typing.SupportsIndex = 2.0, radius: typing.SupportsFloat | typing.SupportsIndex = 1.0, w_T: typing.Any = None) -> dict:
    """
    HOCBF terms h, ḣ, ḧ, c = ḧ + 2λḣ + λ²h and ∂c/∂x, ∂c/∂u; w_T is the point's velocity in T (None: 0).
    """
def make_reference(p_T: typing.Any, q_TB: typing.Any, t_since_start: typing.SupportsFloat | typing.SupportsIndex, d_safe: typing.SupportsFloat | typing.SupportsIndex = 6.0, ramp_s: typing.SupportsFloat | typing.SupportsIndex = 1.0, vertical_offset: typing.SupportsFloat | typing.SupportsIndex = 0.0, pixel_x: typing.Any = None, fx: typing.SupportsFloat | typing.SupportsIndex = 325.2, cx: typing.SupportsFloat | typing.SupportsIndex = 323.1, horizon: typing.SupportsInt | typing.SupportsIndex = 10, dt: typing.SupportsFloat | typing.SupportsIndex = 0.2, a_dist_T: typing.Any = None, extra_height: typing.SupportsFloat | typing.SupportsIndex = 0.0, yaw_offset: typing.SupportsFloat | typing.SupportsIndex = 0.0, goal_direction: typing.Any = None) -> numpy.typing.NDArray[numpy.float64]:
    """
    Reference (N+1, 13): goal at horizontal distance d_safe on the line of sight (or along goal_direction, 2 in T, when given and non-zero), ramp α(t), yaw-only q̄ (tilted and shifted over the horizon by the disturbance feed-forward a_dist_T, see ReferenceGenerator), yaw_offset (rad) added to ψ̄.
    """
def quadrotor_dynamics(x: typing.Any, u: typing.Any, params: QuadrotorParams) -> numpy.typing.NDArray[numpy.float64]:
    """
    ẋ = f(x, u) of the 13-state model (13,).
    """
def rk4_step(x: typing.Any, u: typing.Any, dt: typing.SupportsFloat | typing.SupportsIndex, params: QuadrotorParams) -> numpy.typing.NDArray[numpy.float64]:
    """
    One RK4 step of length dt (s), u held; the quaternion is not renormalised.
    """
def rk4_step_sensitivities(x: typing.Any, u: typing.Any, dt: typing.SupportsFloat | typing.SupportsIndex, params: QuadrotorParams) -> tuple[numpy.typing.NDArray[numpy.float64], numpy.typing.NDArray[numpy.float64], numpy.typing.NDArray[numpy.float64]]:
    """
    (x_next, A = ∂x⁺/∂x, B = ∂x⁺/∂u).
    """
def solve_qp(H: typing.Any, g: typing.Any, lb: typing.Any, ub: typing.Any, C: typing.Any, cl: typing.Any, cu: typing.Any, rho: typing.Any, max_iterations: typing.SupportsInt | typing.SupportsIndex = 2000) -> dict:
    """
    Dense QP min ½zᵀHz + gᵀz + Σ rho_i·dist(C_i z, [cl_i, cu_i]) s.t. lb ≤ z ≤ ub (rho = inf: hard row; bounds may be ±inf). Returns z, multipliers (Hz + g − y_box − Cᵀy_row = 0), status, iterations.
    """
