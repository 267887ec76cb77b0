"""The onboard orchestration of NOVA, shared verbatim by the simulator (``nova sim``) and the onboard runtime (``nova run``).

Only the sources (camera, IMU, flight-controller attitude) and the sink (the thrust + body-rate command) differ
between the two; :class:`Pipeline` wires the stages between them, one module per concept:

=====================  ==============================================================================
``messages``           the typed messages: FramePerception, FrameReport, Command, Candidate, TrackStatus
``camera``             pixels + depth ↔ the drone's position in T
``attitude``           the attitude at a frame's capture time
``association``        candidates, seeding, gates, size consistency, box completion
``track``              acquisition, fresh / stale
``ground``             the ground's height under the target
``odometry_schedule``  depth-odometry frame pairs → the world-velocity filter
``obstacles``          obstacle-point filters, latency shift, memory
``trail_goal``         the goal's bearing on the target's trail
``hold``               the hold behaviour
``native``             adapters to the native kernels, depth odometry and UKF
``ports``              the interfaces of the pluggable parts (for fakes)
=====================  ==============================================================================

Safe behaviour (see docs/simulation.md): before the first acquisition the vehicle stays disarmed on the ground
(``mode="idle"``); with an estimate older than ``stale_after_s`` it holds level attitude, damps its vertical
speed and, from ``hold_brake_after_s`` into the hold, brakes its velocity over the ground (``mode="hold"``) while the
zoom window grows back to the full frame to re-acquire.

Frames: W world ENU; T the target frame (gravity aligned, at the target); B body FLU; C camera optical.
Quaternions [w, x, y, z].
"""

from nova.pipeline.messages import Command, FramePerception, FrameReport
from nova.pipeline.native import NativeKernels, NativeOdometry, UkfEstimator
from nova.pipeline.pipeline import Pipeline, PipelineSettings

__all__ = [
    "Command",
    "FramePerception",
    "FrameReport",
    "NativeKernels",
    "NativeOdometry",
    "Pipeline",
    "PipelineSettings",
    "UkfEstimator",
]
