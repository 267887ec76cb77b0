"""
Target-centric error-state UKF (IMU + vision + attitude).
"""
from __future__ import annotations
import nova._core.geometry
import numpy
import numpy.typing
import typing
__all__: list[str] = ['DepthOdometry', 'DepthOdometryResult', 'DepthOdometrySettings', 'STATE_DIM', 'TANGENT_ORDER', 'Ukf', 'UkfSettings', 'UkfStatus', 'VisionNoiseModel', 'chi2_quantile', 'status_reason', 'time_ukf']
class VisionNoiseModel:
    """
    Vision measurement noise model.
    
    Members:
    
      constant : seed: diagonal std vision_noise on the T axes
    
      range : stereo: c·r² along the line of sight, σ_bearing·r across it
    """
    __members__: typing.ClassVar[dict[str, VisionNoiseModel]]
    constant: typing.ClassVar[VisionNoiseModel]
    range: typing.ClassVar[VisionNoiseModel]
    @typing.overload
    def __eq__(self, other: VisionNoiseModel) -> bool:
        ...
    @typing.overload
    def __eq__(self, other: typing.Any) -> bool:
        ...
    def __getstate__(self) -> int:
        ...
    def __hash__(self) -> int:
        ...
    def __index__(self) -> int:
        ...
    def __init__(self, value: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def __int__(self) -> int:
        ...
    @typing.overload
    def __ne__(self, other: VisionNoiseModel) -> bool:
        ...
    @typing.overload
    def __ne__(self, other: typing.Any) -> bool:
        ...
    def __repr__(self) -> str:
        ...
    def __setstate__(self, state: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def __str__(self) -> str:
        ...
    @property
    def name(self) -> str:
        ...
    @property
    def value(self) -> int:
        ...
class UkfStatus:
    """
    Outcome of one filter call; only applied / reinitialized change the state.
    
    Members:
    
      applied
    
      reinitialized
    
      gated
    
      dropped_too_old
    
      rejected_nonfinite
    
      rejected_time_backwards
    
      rejected_future
    
      rejected_invalid
    
      not_initialized
    
      rejected_time_jump
    """
    __members__: typing.ClassVar[dict[str, UkfStatus]]
    applied: typing.ClassVar[UkfStatus]
    dropped_too_old: typing.ClassVar[UkfStatus]
    gated: typing.ClassVar[UkfStatus]
    not_initialized: typing.ClassVar[UkfStatus]
    reinitialized: typing.ClassVar[UkfStatus]
    rejected_future: typing.ClassVar[UkfStatus]
    rejected_invalid: typing.ClassVar[UkfStatus]
    rejected_nonfinite: typing.ClassVar[UkfStatus]
    rejected_time_backwards: typing.ClassVar[UkfStatus]
    rejected_time_jump: typing.ClassVar[UkfStatus]
    @typing.overload
    def __eq__(self, other: UkfStatus) -> bool:
        ...
    @typing.overload
    def __eq__(self, other: typing.Any) -> bool:
        ...
    def __getstate__(self) -> int:
        ...
    def __hash__(self) -> int:
        ...
    def __index__(self) -> int:
        ...
    def __init__(self, value: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def __int__(self) -> int:
        ...
    @typing.overload
    def __ne__(self, other: UkfStatus) -> bool:
        ...
    @typing.overload
    def __ne__(self, other: typing.Any) -> bool:
        ...
    def __repr__(self) -> str:
        ...
    def __setstate__(self, state: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    def __str__(self) -> str:
        ...
    @property
    def name(self) -> str:
        ...
    @property
    def value(self) -> int:
        ...
class UkfSettings:
    """
    UKF settings; defaults are the seed's values. Process noise values are continuous-time densities (std per √s). Checked when a Ukf is built (ValueError naming the field).
    """
    vision_noise_model: VisionNoiseModel
    def __init__(self) -> None:
        ...
    def validate(self) -> None:
        """
        Raise ValueError naming the first bad field.
        """
    @property
    def accel_bias_noise(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        accelerometer bias random walk (m/s²/√s)
        """
    @accel_bias_noise.setter
    def accel_bias_noise(self, arg1: typing.Any) -> None:
        ...
    @property
    def accel_noise(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        linear acceleration noise density (m/s²/√s), incl. the target's motion
        """
    @accel_noise.setter
    def accel_noise(self, arg1: typing.Any) -> None:
        ...
    @property
    def alpha(self) -> float:
        """
        sigma-point spread α (Van der Merwe)
        """
    @alpha.setter
    def alpha(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def attitude_noise(self) -> float:
        """
        attitude std per quaternion component
        """
    @attitude_noise.setter
    def attitude_noise(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def beta(self) -> float:
        """
        sigma-point β
        """
    @beta.setter
    def beta(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def buffer_capacity(self) -> int:
        """
        events kept; 0: 400 per buffered second
        """
    @buffer_capacity.setter
    def buffer_capacity(self, arg0: typing.SupportsInt | typing.SupportsIndex) -> None:
        ...
    @property
    def delay_buffer_s(self) -> float:
        """
        history kept for delayed measurements (s)
        """
    @delay_buffer_s.setter
    def delay_buffer_s(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def gate_probability(self) -> float:
        """
        χ²₃ innovation gate probability
        """
    @gate_probability.setter
    def gate_probability(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def gravity(self) -> float:
        """
        m/s² along −z of T
        """
    @gravity.setter
    def gravity(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def gyro_bias_noise(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        gyroscope bias random walk (rad/s/√s)
        """
    @gyro_bias_noise.setter
    def gyro_bias_noise(self, arg1: typing.Any) -> None:
        ...
    @property
    def gyro_noise(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        angular velocity noise density (rad/s/√s)
        """
    @gyro_noise.setter
    def gyro_noise(self, arg1: typing.Any) -> None:
        ...
    @property
    def init_accel_bias_std(self) -> float:
        """
        m/s²
        """
    @init_accel_bias_std.setter
    def init_accel_bias_std(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def init_attitude_std(self) -> float:
        """
        rad
        """
    @init_attitude_std.setter
    def init_attitude_std(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def init_gyro_bias_std(self) -> float:
        """
        rad/s
        """
    @init_gyro_bias_std.setter
    def init_gyro_bias_std(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def init_omega_std(self) -> float:
        """
        rad/s
        """
    @init_omega_std.setter
    def init_omega_std(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def init_position_std(self) -> float:
        """
        m
        """
    @init_position_std.setter
    def init_position_std(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def init_velocity_std(self) -> float:
        """
        m/s (also on re-initialisation)
        """
    @init_velocity_std.setter
    def init_velocity_std(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def kappa(self) -> float:
        """
        sigma-point κ
        """
    @kappa.setter
    def kappa(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def max_imu_gap_s(self) -> float:
        """
        a longer IMU gap is rejected (s)
        """
    @max_imu_gap_s.setter
    def max_imu_gap_s(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def max_lead_s(self) -> float:
        """
        a measurement may lead the IMU by this much (s)
        """
    @max_lead_s.setter
    def max_lead_s(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def max_step_s(self) -> float:
        """
        longer IMU gaps are integrated in substeps (s)
        """
    @max_step_s.setter
    def max_step_s(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def stale_after_s(self) -> float:
        """
        no vision update this long: stale (s)
        """
    @stale_after_s.setter
    def stale_after_s(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def vision_bearing_noise(self) -> float:
        """
        range model: std across the line of sight = σ_b·r (rad)
        """
    @vision_bearing_noise.setter
    def vision_bearing_noise(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def vision_depth_noise_coeff(self) -> float:
        """
        range model: line-of-sight std = c·r² (1/m)
        """
    @vision_depth_noise_coeff.setter
    def vision_depth_noise_coeff(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
    @property
    def vision_noise(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        constant vision noise std on the T axes (m)
        """
    @vision_noise.setter
    def vision_noise(self, arg1: typing.Any) -> None:
        ...
    @property
    def vision_noise_floor(self) -> float:
        """
        range model: per-axis floor (m)
        """
    @vision_noise_floor.setter
    def vision_noise_floor(self, arg0: typing.SupportsFloat | typing.SupportsIndex) -> None:
        ...
class Ukf:
    """
    Target-centric error-state UKF: p_T, v_T (robot relative to the target, T frame, gravity aligned, z up), q_TB [w, x, y, z], omega_B, accel/gyro biases. Tangent order TANGENT_ORDER.
    """
    state_dim: typing.ClassVar[int] = 18
    def __init__(self, settings: UkfSettings = ...) -> None:
        ...
    def initialize(self, t: typing.SupportsFloat | typing.SupportsIndex, p_T: typing.Any, v_T: typing.Any = (0.0, 0.0, 0.0), q_TB: typing.Any = (1.0, 0.0, 0.0, 0.0), omega_B: typing.Any = (0.0, 0.0, 0.0), accel_bias: typing.Any = (0.0, 0.0, 0.0), gyro_bias: typing.Any = (0.0, 0.0, 0.0), covariance: typing.Any = None) -> None:
        """
        Start at time t (s). covariance (18, 18) in tangent order, default from the settings' init_*_std. Raises ValueError on a non-finite value or a covariance that is not symmetric positive definite.
        """
    def position_noise(self, p_T_meas: typing.Any, range: typing.SupportsFloat | typing.SupportsIndex | None = None, model: VisionNoiseModel | None = None) -> numpy.typing.NDArray[numpy.float64]:
        """
        Vision covariance (3, 3) m² the filter uses for p_T_meas (range default |p_T_meas|, model default the configured one).
        """
    def predict(self, t: typing.SupportsFloat | typing.SupportsIndex, accel_B: typing.Any, gyro_B: typing.Any) -> UkfStatus:
        """
        One IMU sample at time t (s): specific force accel_B (m/s², body FLU) and rate gyro_B (rad/s), held from the filter time to t. Non-finite values or t <= time give a rejected status, state untouched.
        """
    def update_attitude(self, t_meas: typing.SupportsFloat | typing.SupportsIndex, q_TB: typing.Any) -> UkfStatus:
        """
        Flight-controller attitude q_TB [w, x, y, z] measured at t_meas (s). χ²-gated; returns a UkfStatus.
        """
    def update_position(self, t_meas: typing.SupportsFloat | typing.SupportsIndex, p_T_meas: typing.Any, covariance: typing.Any = None, range: typing.SupportsFloat | typing.SupportsIndex | None = None) -> UkfStatus:
        """
        Vision: robot position relative to the target in T (m), measured at t_meas (s; may be up to delay_buffer_s old). Noise: covariance (3, 3) m² if given, else the range model at `range` (m) if given, else the configured model at |p_T_meas|. χ²-gated; returns a UkfStatus.
        """
    @property
    def accel_bias(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        m/s², body
        """
    @property
    def buffered_events(self) -> int:
        ...
    @property
    def counters(self) -> dict:
        """
        all counters as a dict
        """
    @property
    def covariance(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (18, 18) error-state covariance in tangent order
        """
    @property
    def dropped(self) -> int:
        """
        measurements older than the buffer
        """
    @property
    def gate_threshold(self) -> float:
        """
        χ²₃ gate threshold
        """
    @property
    def gated(self) -> int:
        """
        measurements gated
        """
    @property
    def gyro_bias(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        rad/s, body
        """
    @property
    def initialized(self) -> bool:
        ...
    @property
    def last_nis(self) -> float:
        """
        normalised innovation squared of the last gate test
        """
    @property
    def last_vision_time(self) -> float:
        """
        s
        """
    @property
    def omega_B(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        rad/s, body, bias-corrected
        """
    @property
    def p_T(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        m, robot relative to target, T
        """
    @property
    def q_TB(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        attitude [w, x, y, z]
        """
    @property
    def rejected(self) -> int:
        """
        calls rejected (non-finite, time, invalid, not initialised)
        """
    @property
    def settings(self) -> UkfSettings:
        """
        a copy of the settings
        """
    @property
    def stale(self) -> bool:
        """
        no vision update applied for longer than stale_after_s
        """
    @property
    def time(self) -> float:
        """
        filter time (s)
        """
    @property
    def v_T(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        m/s, T
        """
class DepthOdometrySettings:
    """
    Translation-only depth odometry settings (docs/estimation.md). Checked on construction (ValueError naming the field).
    """
    def __init__(self, stride_px: typing.SupportsInt | typing.SupportsIndex = 4, normal_step_px: typing.SupportsInt | typing.SupportsIndex = 2, max_points: typing.SupportsInt | typing.SupportsIndex = 5000, min_depth_m: typing.SupportsFloat | typing.SupportsIndex = 0.3, max_depth_m: typing.SupportsFloat | typing.SupportsIndex = 12.0, max_depth_jump: typing.SupportsFloat | typing.SupportsIndex = 0.05, min_incidence: typing.SupportsFloat | typing.SupportsIndex = 0.15, noise_floor_m: typing.SupportsFloat | typing.SupportsIndex = 0.005, noise_coeff: typing.SupportsFloat | typing.SupportsIndex = 0.003, huber_k: typing.SupportsFloat | typing.SupportsIndex = 2.0, gate_sigma: typing.SupportsFloat | typing.SupportsIndex = 6.0, initial_gate_m: typing.SupportsFloat | typing.SupportsIndex = 0.6, max_iterations: typing.SupportsInt | typing.SupportsIndex = 8, convergence_m: typing.SupportsFloat | typing.SupportsIndex = 0.0001, min_inliers: typing.SupportsInt | typing.SupportsIndex = 40, prior_std_m: typing.SupportsFloat | typing.SupportsIndex = 0.1, min_information: typing.SupportsFloat | typing.SupportsIndex = 1000.0, normal_consistency: typing.SupportsFloat | typing.SupportsIndex = 0.0, probe_m: typing.SupportsFloat | typing.SupportsIndex = 0.15, max_guess_retained: typing.SupportsFloat | typing.SupportsIndex = 0.25) -> None:
        ...
    @property
    def convergence_m(self) -> float:
        ...
    @property
    def gate_sigma(self) -> float:
        """
        outlier gate on r/σ
        """
    @property
    def huber_k(self) -> float:
        """
        Huber threshold on r/σ
        """
    @property
    def initial_gate_m(self) -> float:
        """
        first iteration's gate (m)
        """
    @property
    def max_depth_jump(self) -> float:
        """
        discontinuity: |Δz| > this · z
        """
    @property
    def max_depth_m(self) -> float:
        ...
    @property
    def max_guess_retained(self) -> float:
        """
        a probed direction keeping more of the offset than this follows its guess: its information is removed
        """
    @property
    def max_iterations(self) -> int:
        ...
    @property
    def max_points(self) -> int:
        ...
    @property
    def min_depth_m(self) -> float:
        ...
    @property
    def min_incidence(self) -> float:
        """
        |cos(normal, ray)| below: grazing
        """
    @property
    def min_information(self) -> float:
        """
        smallest eigenvalue of Λ for status 'ok' (1/m²)
        """
    @property
    def min_inliers(self) -> int:
        ...
    @property
    def noise_coeff(self) -> float:
        """
        1/m
        """
    @property
    def noise_floor_m(self) -> float:
        """
        σ(z) = floor + coeff z² (m)
        """
    @property
    def normal_consistency(self) -> float:
        """
        min |cos| between the ±normal_step and ±1-block normals; 0: no check
        """
    @property
    def normal_step_px(self) -> int:
        """
        normals from the blocks at ± this many blocks
        """
    @property
    def prior_std_m(self) -> float:
        """
        prior std around the guess (m)
        """
    @property
    def probe_m(self) -> float:
        """
        guess-independence probe: offset of a second solve along the two weakest directions (m); 0: off
        """
    @property
    def stride_px(self) -> int:
        """
        block size: both frames averaged over stride × stride px
        """
class DepthOdometryResult:
    """
    One frame pair's translation estimate.
    """
    @property
    def covariance_T(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (3, 3) (information + prior)⁻¹ (m²)
        """
    @property
    def delta_c_T(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        camera-origin displacement, T axes (m)
        """
    @property
    def delta_p_T(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        body-origin displacement p_1 − p_0, T axes (m)
        """
    @property
    def guess_retained(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        per eigen-direction of the data's information (ascending), the fraction of the probe's offset its result kept: ~0 observed, ~1 the guess; 0 where not probed
        """
    @property
    def information_T(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        (3, 3) information of the data on delta_p_T (1/m²), T axes
        """
    @property
    def information_eigenvalues(self) -> numpy.typing.NDArray[numpy.float64]:
        """
        eigenvalues of information_T, ascending (1/m²)
        """
    @property
    def iterations(self) -> int:
        ...
    @property
    def n_inliers(self) -> int:
        """
        associated samples inside the gate
        """
    @property
    def n_samples(self) -> int:
        """
        usable frame-0 samples
        """
    @property
    def probe_removed(self) -> int:
        """
        directions whose information the guess-independence probe removed (0-2)
        """
    @property
    def rms_residual_m(self) -> float:
        """
        inlier point-to-plane RMS (m)
        """
    @property
    def status(self) -> str:
        """
        'ok', 'degenerate' (a direction unobserved: it stays at the guess), 'too_few_points' (delta_p_T is the guess), 'invalid_input'
        """
    @property
    def time_us(self) -> float:
        """
        wall time of the native estimate (µs)
        """
    @property
    def usable(self) -> bool:
        """
        status is 'ok' or 'degenerate'
        """
class DepthOdometry:
    """
    Camera translation between two depth frames against the static scene, rotation known from the attitudes (projective point-to-plane Gauss–Newton). Buffers prepared once.
    """
    def __init__(self, intrinsics: nova._core.geometry.PinholeIntrinsics, extrinsics: nova._core.geometry.CameraExtrinsics, settings: DepthOdometrySettings = ...) -> None:
        ...
    def estimate(self, depth0: typing.Any, q_TB0: typing.Any, depth1: typing.Any, q_TB1: typing.Any, delta_p_T_guess: typing.Any = (0.0, 0.0, 0.0), exclude0: typing.Any = None, exclude1: typing.Any = None) -> DepthOdometryResult:
        """
        Frame 0 → 1: depth maps (H, W) m (0 = invalid) of the camera's size, attitudes q_TB [w, x, y, z] at both capture times, the expected body displacement (3,) m (prior mean), optional boxes (cx, cy, w, h) px of moving things to ignore in frame 0 / 1. Returns a DepthOdometryResult (a copy).
        """
    def estimate_next(self, depth1: typing.Any, q_TB0: typing.Any, q_TB1: typing.Any, delta_p_T_guess: typing.Any = (0.0, 0.0, 0.0), exclude0: typing.Any = None, exclude1: typing.Any = None) -> DepthOdometryResult:
        """
        As estimate, with frame 0 = the depth1 of the previous call (or of set_last): each map is averaged once in a stream. Status 'invalid_input' before any frame (depth1 is kept for the next call).
        """
    def set_last(self, depth: typing.Any) -> None:
        """
        Keep depth (H, W) m as the next estimate_next's frame 0 without estimating.
        """
    @property
    def settings(self) -> DepthOdometrySettings:
        ...
def chi2_quantile(p: typing.SupportsFloat | typing.SupportsIndex, dof: typing.SupportsInt | typing.SupportsIndex) -> float:
    """
    χ² quantile (exact for 3 dof, Wilson–Hilferty otherwise).
    """
def status_reason(status: UkfStatus) -> str:
    """
    Human-readable reason of a UkfStatus.
    """
def time_ukf(settings: UkfSettings, repeats: typing.SupportsInt | typing.SupportsIndex = 2000) -> dict:
    """
    Native medians (µs) of predict, on-time vision update, attitude update and a 40 ms delayed vision update.
    """
STATE_DIM: int = 18
TANGENT_ORDER: tuple = ('p_T', 'v_T', 'theta_B', 'omega_B', 'accel_bias', 'gyro_bias')
