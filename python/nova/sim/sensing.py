"""The sensing profile of the simulator (issue 15): what the drone's sensors get wrong, each model a typed section.

``SimConfig.sensing`` is a :class:`SensingConfig`, given by its fields or by the name of a profile
(``nova sim --sensing NAME``; in a mapping ``sensing: realistic``):

* ``ideal`` (the default in this step): every model off (``None``), the simulator of every result so far (the
  true attitude plus white noise at ``rates.attitude_hz``, one exact clock, a constant latency, the simulated
  detector's independent misses). Its metrics are bit-identical to those before the sensing models existed.
* ``realistic``: every model on with its hardware defaults.
* ``realistic-attitude``, ``realistic-timing``, ``realistic-detector``: one model alone (which one hurts).

A section's defaults are the hardware values documented in docs/simulation.md, "Sensing profiles (issue 15)";
a model is switched on by giving its section (``{}`` for the defaults), off by ``None``.
"""

from __future__ import annotations

from typing import Optional

from pydantic import Field, model_validator

from nova.config.base import ProfiledSection, Section, vector

__all__ = ["DetectorFailureConfig", "FcAttitudeConfig", "SensingConfig", "TimingConfig"]


def _ordered_range(name: str, lo_hi, lo_min: float = 0.0) -> None:
    lo, hi = lo_hi
    if not lo_min <= lo <= hi:
        raise ValueError(f"{name} must be [low, high] with {lo_min:g} ≤ low ≤ high, got {list(lo_hi)}")


class FcAttitudeConfig(Section):
    """The flight controller's attitude as PX4's EKF2 reports it without a magnetometer (EKF2_MAG_TYPE none) and
    without GPS: yaw integrated from a gyro whose z bias the filter cannot observe (a residual bias of fixed
    magnitude, random sign per seed, plus a random walk), roll/pitch errors that vary slowly (first-order
    Gauss-Markov per world axis: the tilt of the estimated gravity direction), a little white noise, published at
    ``rate_hz`` (each message holds the estimate of its publication time until the next one) and delivered
    ``latency_s`` later (uniform per message, in order), stamped with its publication time (MAVLink
    ``time_boot_ms`` through the companion's time sync)."""

    rate_hz: float = Field(100.0, ge=10, le=1000, description="publication rate of the attitude (Hz); MAVLink "
                           "ATTITUDE_QUATERNION is typically streamed at 50–250 Hz to a companion")
    latency_s: vector(2, "[min, max] delivery latency of a message (s), uniform per message") = [0.005, 0.020]
    yaw_drift_deg_per_min: float = Field(
        2.0, ge=0, le=600, description="magnitude of the residual gyro-z bias as a yaw drift (°/min); the sign is "
                                       "drawn per seed. 1–3 °/min: a calibrated MEMS gyro's residual bias")
    yaw_bias_walk_rps_per_sqrt_s: float = Field(
        1e-5, ge=0, le=1e-2, description="random walk of that bias (rad/s per √s); 1e-5 changes the drift by "
                                         "≈ 0.25 °/min (1σ) over a minute")
    tilt_error_deg: float = Field(0.7, ge=0, le=20, description="std of the roll and pitch errors (°, each)")
    tilt_error_tau_s: float = Field(5.0, gt=0, le=3600, description="correlation time of the roll/pitch errors (s)")
    white_noise_rad: float = Field(0.002, ge=0, le=1, description="white noise per message, per axis (rad)")

    @model_validator(mode="after")
    def _check(self):
        _ordered_range("attitude.latency_s", self.latency_s)
        if self.latency_s[1] > 1.0:
            raise ValueError(f"attitude.latency_s must stay ≤ 1 s, got {self.latency_s}")
        return self


class TimingConfig(Section):
    """Camera and IMU timing of a D455 on a companion computer: frame timestamps with jitter and a constant offset
    to the IMU's clock, frames lost in bursts (a two-state Markov chain over frames), a perception latency drawn
    per frame (triangular on [min, max] with its mode at ``latency_mode_s``; frames are processed in order, so a
    frame never arrives before its predecessor), and IMU samples lost independently."""

    camera_jitter_s: float = Field(0.002, ge=0, le=0.05, description="frame timestamp error, uniform in ± this (s)")
    camera_clock_offset_s: float = Field(
        0.003, ge=-0.1, le=0.1, description="camera timestamps − IMU clock (s), constant over a run")
    frame_drop_rate: float = Field(0.02, ge=0, lt=1, description="long-run fraction of camera frames lost")
    frame_drop_burst_frames: float = Field(
        2.0, ge=1, le=100, description="mean number of consecutive frames in a loss (1: independent losses)")
    latency_s: vector(2, "[min, max] capture → pipeline delay of a frame (s)") = [0.030, 0.070]
    latency_mode_s: float = Field(0.040, ge=0, le=1, description="most likely latency (s), inside latency_s")
    imu_loss_rate: float = Field(0.002, ge=0, lt=1, description="fraction of IMU samples lost (independently)")

    @model_validator(mode="after")
    def _check(self):
        _ordered_range("timing.latency_s", self.latency_s)
        lo, hi = self.latency_s
        if hi > 1.0:
            raise ValueError(f"timing.latency_s must stay ≤ 1 s, got {self.latency_s}")
        if not lo <= self.latency_mode_s <= hi:
            raise ValueError(f"timing.latency_mode_s ({self.latency_mode_s}) must lie in latency_s {self.latency_s}")
        p_enter = self.frame_drop_rate / (self.frame_drop_burst_frames * (1.0 - self.frame_drop_rate))
        if p_enter > 1.0:
            raise ValueError(f"timing.frame_drop_rate {self.frame_drop_rate} cannot be reached with bursts of "
                             f"{self.frame_drop_burst_frames} frames (needs rate ≤ burst / (burst + 1))")
        return self


class DetectorFailureConfig(Section):
    """What a small detector (a YOLO-n class network on the zoom crop) gets wrong, added to the simulated
    detector (:class:`nova.detection.SimulatedDetector`): misses correlated in time (a two-state Markov chain per
    object in continuous time: occlusion / blur / turn episodes), misses that grow with distance (the object's
    height in *source* pixels: the zoom enlarges, it adds no detail), false positives on non-target pixels
    (obstacles or background) at a per-frame rate, sometimes persisting for a few frames, duplicate and split
    boxes, confidences that overlap between true and false boxes, and box errors correlated frame to frame."""

    miss_episode_fraction: float = Field(
        0.05, ge=0, lt=1, description="long-run fraction of time an object spends in a miss episode")
    miss_episode_mean_s: float = Field(0.4, gt=0, le=60, description="mean length of a miss episode (s)")
    episode_detect_prob: float = Field(
        0.1, ge=0, le=1, description="probability of still detecting an object during a miss episode")
    miss_floor: float = Field(0.02, ge=0, le=1, description="miss probability outside episodes, large object")
    source_h50_px: float = Field(
        24.0, ge=0, le=480, description="object height in source (full-image) pixels at which half are missed; "
                                        "24 px: 5 % more misses at 25 m for the 2.75 m target (47 px)")
    source_h_width_px: float = Field(8.0, gt=0, le=200, description="softness of that transition (px)")
    false_positives_per_frame: float = Field(
        0.02, ge=0, le=10, description="mean number of new false boxes per frame (Poisson)")
    fp_on_structure: float = Field(
        0.7, ge=0, le=1, description="fraction of false boxes centred on a structure (finite depth, unlabelled); "
                                     "the rest anywhere off the labelled objects (sky, far background)")
    fp_height_frac: vector(2, "false box height as a fraction [min, max] of the crop height") = [0.1, 0.5]
    fp_persist_prob: float = Field(
        0.5, ge=0, lt=1, description="probability that a false box recurs in the next frame (near where it was); "
                                     "false boxes per frame = false_positives_per_frame / (1 − this)")
    duplicate_prob: float = Field(0.03, ge=0, le=1, description="probability of a second, offset box on an object")
    split_prob: float = Field(0.02, ge=0, le=1, description="probability that an object comes as two part boxes")
    box_error_frac: float = Field(0.05, ge=0, le=1, description="std of the box error as a fraction of its size")
    box_error_tau_s: float = Field(0.3, gt=0, le=60, description="correlation time of the box error (s)")
    true_confidence: vector(2, "mean and std of a true box's confidence before size/light factors") = [0.75, 0.12]
    false_confidence: vector(2, "mean and std of a false box's confidence") = [0.45, 0.15]

    @model_validator(mode="after")
    def _check(self):
        lo, hi = self.fp_height_frac
        if not 0.0 < lo <= hi <= 1.0:
            raise ValueError(f"detector.fp_height_frac must be [min, max] with 0 < min ≤ max ≤ 1, got "
                             f"{self.fp_height_frac}")
        for name in ("true_confidence", "false_confidence"):
            mean, std = getattr(self, name)
            if not (0.0 <= mean <= 1.0 and 0.0 <= std <= 1.0):
                raise ValueError(f"detector.{name} must be [mean, std] with both in [0, 1], got "
                                 f"{getattr(self, name)}")
        return self


class SensingConfig(ProfiledSection):
    """The simulator's sensing models; ``None`` = today's ideal behaviour for that sensor (module docstring)."""

    PROFILE_KIND = "sensing"
    PROFILES = {
        "ideal": {},
        "realistic": {"attitude": {}, "timing": {}, "detector": {}},
        "realistic-attitude": {"attitude": {}},
        "realistic-timing": {"timing": {}},
        "realistic-detector": {"detector": {}},
    }

    attitude: Optional[FcAttitudeConfig] = Field(
        None, description="flight-controller attitude model; None: the true attitude + ImuNoiseConfig's white "
                          "noise at rates.attitude_hz, no latency")
    timing: Optional[TimingConfig] = Field(
        None, description="camera/IMU timing model; None: one exact clock, SimConfig.perception_latency_s, no loss")
    detector: Optional[DetectorFailureConfig] = Field(
        None, description="detector failure model; None: the simulated detector's independent misses only")

    @property
    def is_ideal(self) -> bool:
        return self.attitude is None and self.timing is None and self.detector is None
