"""Runtime section: what ``nova run`` adds around the pipeline on a drone — the failsafes (docs/runtime.md,
"Failsafes") and the flight-controller link's rates."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from nova.config.base import Section


class FailsafeConfig(Section):
    """When the runtime stops following NOVA's own commands, and what it does instead
    (:class:`nova.runtime.failsafe.FailsafeSupervisor`). Every time is measured on the onboard computer's monotonic
    clock, from the moment the runtime saw the event."""

    hold_s: float = Field(
        1.0, gt=0, le=60,
        description="target lost (no accepted measurement) this long → level hover: PX4 attitude setpoint, level at "
                    "the current yaw, hover thrust (s)")
    land_s: float = Field(
        5.0, gt=0, le=600,
        description="target lost this long → the lost action (s); longer than hold_s")
    lost_action: Literal["land", "mode"] = Field(
        "land", description="'land': MAV_CMD_NAV_LAND (PX4's Land mode); 'mode': hand back to handback_mode")
    handback_mode: Literal["LOITER", "RTL", "POSCTL", "ALTCTL"] = Field(
        "LOITER", description="the PX4 mode of lost_action 'mode' (LOITER is PX4's Hold)")
    camera_timeout_s: float = Field(
        0.5, gt=0, le=10, description="no camera frame this long: the camera is stalled (s)")
    imu_timeout_s: float = Field(
        0.25, gt=0, le=10,
        description="no IMU sample this long: the IMU is stalled (s); 50 samples at 200 Hz (gaps of 0.11-0.18 s "
                    "were seen through nova sitl on the loaded 2-core machine, docs/runtime.md)")
    heartbeat_timeout_s: float = Field(
        2.5, gt=0, le=60,
        description="the flight controller's HEARTBEAT (1 Hz from PX4) counts as lost after this long (s)")
    fault_clear_s: float = Field(
        0.5, ge=0, le=60,
        description="a fault (a stall, a lost heartbeat, a failed or non-finite NMPC result, an exception) keeps the "
                    "hover this long after its last occurrence before NOVA's commands resume (s)")
    fault_land_s: float = Field(
        3.0, gt=0, le=600,
        description="a fault that lasts this long (occurrences closer than fault_clear_s) → the lost action (s)")

    brake_accel_mps2: float = Field(
        3.0, ge=0, le=15,
        description="the link's hold brakes the drone's horizontal velocity over the ground at most this hard "
                    "(m/s²; 3 is PX4's MPC_ACC_HOR, a tilt of 17°): on the pipeline's estimate while IMU samples "
                    "arrive, then on the last one carried forward by the flight controller's attitude "
                    "(nova.runtime.brake, docs/runtime.md 'Failsafes'); 0: level, the drone keeps its way (before "
                    "2026-12-25)")
    brake_gain: float = Field(
        1.0, gt=0, le=20, description="the brake's acceleration per unit velocity (1/s), below brake_accel_mps2")
    brake_sigmas: float = Field(
        2.0, ge=0, le=10,
        description="the brake slows the drone down to this many std of the velocity estimate along it, and no "
                    "further (below that the estimate does not say which way the drone moves)")
    brake_dead_reckoning_s: float = Field(
        4.0, ge=0, le=60,
        description="without IMU samples the last estimate is carried forward at most this long, then level (s)")

    descent_speed_mps: float = Field(
        0.7, ge=0, le=3,
        description="under the lost action while PX4 stays in OFFBOARD (it refused Land: no local position "
                    "estimate), NOVA descends itself at this speed (m/s; PX4's MPC_LAND_SPEED) on PX4's barometric "
                    "climb rate (VFR_HUD), then idles and disarms on the ground; 0: hold the height (before "
                    "2026-12-25)")

    @model_validator(mode="after")
    def _ordered(self) -> "FailsafeConfig":
        if not self.land_s > self.hold_s:
            raise ValueError(f"land_s ({self.land_s} s) must be longer than hold_s ({self.hold_s} s): the hover "
                             "comes first, then the lost action")
        return self


class LogConfig(Section):
    """What ``nova run --log DIR`` writes to ``DIR/run.mcap`` (:class:`nova.runtime.mcap_log.RunLog`, docs/runtime.md,
    "Logs"). The writer is a thread behind a bounded queue: the control tick only enqueues, and what does not fit is
    dropped and counted."""

    depth: bool = Field(
        True, description="log every processed frame's depth (foxglove.RawImage 32FC1, lossless; zstd chunks); "
                          "nova replay needs it")
    rgb: Literal["jpeg", "raw", "off"] = Field(
        "jpeg", description="the colour image: 'jpeg' (foxglove.CompressedImage, lossy: a replayed RGB detector "
                            "sees the JPEG), 'raw' (foxglove.RawImage rgb8, lossless, ~3x larger), 'off'")
    jpeg_quality: int = Field(85, ge=10, le=100, description="JPEG quality of rgb 'jpeg'")
    sim_truth: bool = Field(
        True, description="a simulator's frames: log their ground truth (depth 32FC1, segmentation 16UC1), the "
                          "input of the simulated detector and mono-depth, which nova replay needs for a sitl log")
    covariance: bool = Field(True, description="log the UKF's full 18x18 covariance each control tick")
    queue_mb: float = Field(
        256.0, gt=1, le=8192,
        description="bound of the writer's queue (MB of images); a frame that does not fit is dropped and counted")
    compression: Literal["zstd", "lz4", "none"] = Field("zstd", description="MCAP chunk compression")
    compression_level: int = Field(1, ge=0, le=19, description="zstd level (0: the library's default)")


class RealSenseConfig(Section):
    """``nova run --camera realsense`` (:class:`nova.runtime.realsense.RealSenseSource`, docs/runtime.md,
    "RealSense"). Image size and frame rate are ``camera.width`` / ``height`` / ``rate_hz`` (640×480 at 30 or 60 Hz);
    the IMU rate is ``imu.rate_hz``."""

    serial: str = Field("", description="the device's serial number; '' takes the only one connected")
    preset: Literal["high_accuracy", "default", "keep"] = Field(
        "high_accuracy", description="the depth sensor's visual preset on a live device ('keep': as it is)")
    intrinsics_tolerance_px: float = Field(
        0.5, gt=0, le=100,
        description="the device's colour intrinsics replace camera.fx/fy/cx/cy; a warning when they differ from the "
                    "configured ones by more than this (px)")
    extrinsics_tolerance_deg: float = Field(
        2.0, gt=0, le=45,
        description="the device's rotations depth → colour and IMU → colour must be the identity within this (deg): "
                    "NOVA takes the IMU's axes to be the camera's optical axes (D435i / D455); else an error")
    pair_tolerance_s: float = Field(
        0.005, gt=0, le=0.1, description="a depth and a colour frame are one capture when their timestamps differ "
                                         "by less than this (s)")


class RuntimeConfig(Section):
    """The onboard runtime (``nova run``)."""

    failsafe: FailsafeConfig = FailsafeConfig()
    log: LogConfig = LogConfig()
    realsense: RealSenseConfig = RealSenseConfig()
    setpoint_stream_hz: float = Field(
        20.0, gt=2, le=500,
        description="least SET_ATTITUDE_TARGET rate of the link between control ticks (Hz; PX4 needs > 2 Hz)")
    tick_on_frame: bool = Field(
        True,
        description="A processed frame also starts a control tick at once (when the last tick is at least half a "
                    "control period old; else half a period after it), and the timer's next deadline follows from "
                    "it: the command carries the frame without waiting up to a period for the next tick "
                    "(docs/runtime.md, 'A tick on each frame'). False: the timer alone.")
    arm_wait_s: float = Field(
        10.0, gt=0, le=600,
        description="nova run --arm waits at most this long for the flight controller's heartbeat and the "
                    "setpoint prestream before it asks for the confirmation (s)")
    imu_source: Literal["camera", "flight_controller"] = Field(
        "camera",
        description="where the pipeline's IMU samples come from: 'camera' (the camera source's own IMU: the "
                    "D455's gyro and accelerometer, nova sitl's camera stream) or 'flight_controller' (PX4's "
                    "HIGHRES_IMU, which nova run asks for at imu.rate_hz; FRD → FLU, placed on the sensor clock "
                    "through TIMESYNC and the camera frames' arrival; docs/runtime.md, 'The flight controller's "
                    "IMU'). nova run --imu camera|fc sets it")
    attitude_rate_hz: float = Field(
        50.0, ge=0, le=500,
        description="nova run asks the flight controller for ATTITUDE_QUATERNION at this rate once its heartbeat is "
                    "heard (MAV_CMD_SET_MESSAGE_INTERVAL; Hz; 0: not asked, the flight controller's own rate). A "
                    "refusal is a warning: PX4 streams the attitude to a companion by default")
