"""Settings of the closed-loop simulator: loop rates, latency, the plant's extras and the IMU noise.

The stack's own settings (camera, IMU and control rates, NMPC, UKF, …) stay in :class:`nova.config.NovaConfig`;
these are only what the simulator adds around it. Values are documented in docs/simulation.md.
"""

from __future__ import annotations

from typing import Any, Dict, Literal, Mapping, Optional, Sequence

from pydantic import Field, model_validator

from nova.config.base import ProfiledSection, Section, vector
from nova.config.control import VehicleConfig
from nova.sim.sensing import SensingConfig


class RatesConfig(Section):
    """The simulator's own loop rates (Hz). The plant and the PX4-like inner loop run at `plant_hz`; the others are
    sampled on it. The stack's rates are the stack's configuration: the camera's `camera.rate_hz`, the IMU's
    `imu.rate_hz` and the control loop's `control.rate_hz` (:class:`nova.config.NovaConfig`)."""

    plant_hz: float = Field(1000.0, ge=100, le=10000, description="plant integration + inner rate loop (Hz)")
    attitude_hz: float = Field(50.0, gt=0, le=500, description="flight-controller attitude to the UKF (Hz)")
    record_hz: float = Field(50.0, gt=0, le=1000, description="ground-truth logging for the metrics (Hz)")


class PlantConfig(ProfiledSection):
    """What the real vehicle adds to, or has other than, the NMPC's model (docs/simulation.md, "Plant
    differences"). Profiles (:meth:`profile`, ``nova sim --plant NAME``) are sets of changes over the defaults;
    ``nominal`` is the defaults, the plant every result so far was measured on."""

    PROFILE_KIND = "plant"
    PROFILES = {
        "nominal": {},
        "heavy": {"mass_error": 0.20},
        "light": {"mass_error": -0.20},
        "weak-battery": {"thrust_scale": 0.7},
        "slow-rates": {"rate_time_constant_scale": 2.0},
        "fast-rates": {"rate_time_constant_scale": 0.5},
        "slow-motors": {"motor_tau_s": 0.06},
        "quadx-1kg": {"vehicle": "quadx-1kg", "mass_error": 0.0, "motor_tau_s": 0.05},  # SIH_T_TAU 0.05 s
    }

    vehicle: Optional[VehicleConfig] = Field(
        None, description="the true airframe (a VehicleConfig or a profile name, e.g. 'quadx-1kg'); None = the "
                          "controller's model (control.vehicle). Its flight controller (InnerLoop) knows it")
    mass_error: float = Field(0.05, ge=-0.5, le=0.5, description="true mass = (1 + mass_error)·the airframe's mass")
    thrust_scale: float = Field(
        1.0, ge=0.1, le=2.0, description="true motor thrust and drag torque = thrust_scale·k·u² of the airframe "
                                         "(0.7: a battery that lost 30 %); the flight controller does not know it")
    rate_time_constant_scale: float = Field(
        1.0, ge=0.25, le=4.0, description="the rate loop's time constant ×this (s): its gains become rate_kp/s and "
                                          "rate_ki/s²; 1/rate_kp = 50 ms in roll and pitch before the motor lag")
    motor_tau_s: float = Field(0.03, ge=0, le=1, description="first-order motor lag time constant (s); 0 = none")
    rotor_drag: vector(3, "linear rotor drag per unit mass along body x, y, z (1/s)") = [0.30, 0.30, 0.10]
    wind_mean_mps: vector(3, "mean wind in W (m/s)") = [1.0, 0.5, 0.0]
    gust_std_mps: float = Field(1.0, ge=0, le=30, description="std of the Ornstein-Uhlenbeck gust per axis (m/s)")
    gust_tau_s: float = Field(2.0, gt=0, le=600, description="gust correlation time (s)")
    drone_radius_m: float = Field(0.2, gt=0, le=5, description="collision radius of the drone body (m)")
    ground_strike_mps: float = Field(1.0, gt=0, le=50, description="a touch-down after take-off faster than this "
                                     "(m/s, downward) is a ground strike, counted as a collision")


class InnerLoopConfig(Section):
    """Body-rate + collective-thrust loop standing in for PX4's rate controller (nominal J, mixer inverse)."""

    rate_kp: vector(3, "rate P gain (1/s) roll, pitch, yaw") = [20.0, 20.0, 8.0]
    rate_ki: vector(3, "rate I gain (1/s²)") = [4.0, 4.0, 2.0]
    integrator_limit: float = Field(2.0, ge=0, le=100, description="clamp of each integrated rate error (rad)")
    rate_max: vector(3, "largest accepted rate setpoint (rad/s); PX4 MC_ROLLRATE_MAX etc. 220/220/200 °/s") = [
        3.84, 3.84, 3.49]


class ImuNoiseConfig(Section):
    """IMU noise per sample at the IMU rate and bias random walks (a BMI055/BMI088-class MEMS IMU, as in a D455)."""

    accel_noise_mps2: float = Field(0.03, ge=0, le=10, description="white noise std per sample (m/s²)")
    gyro_noise_rps: float = Field(0.003, ge=0, le=10, description="white noise std per sample (rad/s)")
    accel_bias_init_mps2: float = Field(0.05, ge=0, le=10, description="initial bias std per axis (m/s²)")
    gyro_bias_init_rps: float = Field(0.005, ge=0, le=10, description="initial bias std per axis (rad/s)")
    accel_bias_walk: float = Field(0.002, ge=0, le=10, description="bias random walk (m/s² per √s)")
    gyro_bias_walk: float = Field(0.0002, ge=0, le=10, description="bias random walk (rad/s per √s)")
    attitude_noise_rad: float = Field(0.002, ge=0, le=1, description="flight-controller attitude error std (rad)")


# UKF noise the simulator flies with by default (docs/simulation.md, "UKF noise"): the range-dependent vision model
# with the measured spread of the box-centre + histogram-depth measurement (σ ≈ 0.1–0.3 m at 5–10 m, mode jumps
# between the ATV and the mannequin of ~0.6 m) and the target's unknown acceleration (up to ~2 m/s²). With the
# seed's constants (0.01 / 0.001 m, 0.1 m/s²/√s) the χ² gate rejects most measurements and the loop diverges.
SIM_UKF_NOISE = {
    "vision_noise_model": "range",
    "vision_depth_noise_coeff": 0.02,
    "vision_bearing_noise": 0.01,
    "vision_noise_floor": 0.3,
    "accel_noise": [2.0, 2.0, 1.0],
}


def with_sim_ukf_noise(config, overrides: Optional[Mapping[str, Any]] = None):
    """`config` with :data:`SIM_UKF_NOISE` applied (only the keys the installed UKF section knows), `overrides`
    (entries of it, :attr:`SimConfig.ukf_noise`) over it."""
    ukf = config.estimation.ukf
    noise = {**SIM_UKF_NOISE, **dict(overrides or {})}
    known = {k: v for k, v in noise.items() if k in type(ukf).model_fields}
    if not known:
        return config
    data = config.model_dump(mode="json")
    data["estimation"]["ukf"].update(known)
    return type(config).from_dict(data)


def parse_sim_ukf_noise(items: Sequence[str]) -> Dict[str, Any]:
    """``KEY=VALUE`` items (YAML values; ``nova sim --sim-ukf``) → entries over :data:`SIM_UKF_NOISE`. ValueError
    for a malformed item or a key that is not one of its entries; the values are checked by
    :class:`SimConfig`."""
    from nova.config.base import load_yaml

    out: Dict[str, Any] = {}
    for item in items:
        key, sep, value = str(item).partition("=")
        key = key.strip()
        if not sep or key not in SIM_UKF_NOISE:
            raise ValueError(f"--sim-ukf {item!r}: expected KEY=VALUE with KEY one of {sorted(SIM_UKF_NOISE)}")
        out[key] = load_yaml(value)
    return out


class SimConfig(Section):
    """Everything the simulator adds around the onboard stack."""

    rates: RatesConfig = RatesConfig()
    plant: PlantConfig = PlantConfig()
    inner_loop: InnerLoopConfig = InnerLoopConfig()
    imu: ImuNoiseConfig = ImuNoiseConfig()
    perception_latency_s: float = Field(0.04, ge=0, le=1, description="capture → pipeline delay of a frame (s)")
    render: bool = Field(True, description="MuJoCo rendering (False: the world's fast geometry-only mode)")
    metrics_start: Literal["acquisition", "start"] = Field(
        "acquisition", description="distance/speed metrics from the first target lock, or from t = 0"
    )
    tuned_ukf_noise: bool = Field(
        True, description="fly with SIM_UKF_NOISE (range model, measured noise) instead of the seed's constants")
    ukf_noise: Dict[str, Any] = Field(
        default_factory=dict, description="entries over SIM_UKF_NOISE (nova sim --sim-ukf KEY=VALUE), e.g. "
                                          "{vision_depth_noise_coeff: 0.002}; needs tuned_ukf_noise")
    settle_s: float = Field(0.0, ge=0, le=600, description="distance metrics start this long after acquisition (s)")
    sensing: SensingConfig = Field(
        SensingConfig(), description="the sensing profile (nova.sim.sensing): a SensingConfig or a profile name, "
                                     "'ideal' (default, today's sensors) or 'realistic' (issue 15)")

    @model_validator(mode="after")
    def _check_ukf_noise(self) -> "SimConfig":
        unknown = sorted(set(self.ukf_noise) - set(SIM_UKF_NOISE))
        if unknown:
            raise ValueError(f"ukf_noise: {unknown} are not entries of SIM_UKF_NOISE {sorted(SIM_UKF_NOISE)}")
        if self.ukf_noise:
            if not self.tuned_ukf_noise:
                raise ValueError("ukf_noise changes the simulator's tuned UKF noise: it needs tuned_ukf_noise "
                                 "(nova sim: --sim-ukf without --seed-ukf-noise)")
            from nova.config import NovaConfig

            with_sim_ukf_noise(NovaConfig(), self.ukf_noise)  # a wrong value fails here, naming its key
        return self
