"""The MAVLink vocabulary NOVA and its PX4 stand-in share: pymavlink's MAVLink 2 codec (common dialect), PX4's
custom-mode encoding, the SET_ATTITUDE_TARGET type masks, landed states and command results.

PX4's ``custom_mode`` (``px4_custom_mode.h``) packs the main mode in bits 16–23 and the sub mode in bits 24–31 of
the HEARTBEAT's 32-bit field; MAV_CMD_DO_SET_MODE carries them as param2 / param3 with param1 =
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.
"""

from __future__ import annotations

from typing import Any, Dict, Optional, Tuple

try:
    from pymavlink.dialects.v20 import common as mavlink
except ImportError as exc:  # pragma: no cover - depends on the environment
    raise ImportError("nova.runtime's MAVLink link needs pymavlink: pip install 'nova-autonomy[flight]'") from exc

__all__ = [
    "FORCE_DISARM",
    "LANDED_STATES",
    "PX4_MODES",
    "STREAM_GAP_S",
    "TYPE_MASK_ATTITUDE",
    "TYPE_MASK_RATES",
    "codec",
    "landed_state_name",
    "mavlink",
    "px4_custom_mode",
    "px4_mode_name",
    "result_name",
]

PX4_MODES: Dict[str, Tuple[int, int]] = {
    "MANUAL": (1, 0),
    "ALTCTL": (2, 0),
    "POSCTL": (3, 0),
    "LOITER": (4, 3),  # AUTO / LOITER: PX4's Hold mode
    "MISSION": (4, 4),
    "RTL": (4, 5),
    "LAND": (4, 6),
    "ACRO": (5, 0),
    "OFFBOARD": (6, 0),
    "STABILIZED": (7, 0),
}
"""PX4 mode name → (main mode, sub mode)."""

STREAM_GAP_S = 0.5
"""PX4's "setpoints at > 2 Hz": a gap longer than this between two setpoints ends a stream."""
FORCE_DISARM = 21196.0
"""MAV_CMD_COMPONENT_ARM_DISARM param2 that disarms in the air (MAVLink common.xml)."""

TYPE_MASK_RATES = mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
"""SET_ATTITUDE_TARGET: body rates + thrust, the attitude field ignored."""
TYPE_MASK_ATTITUDE = (mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                      | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
                      | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)
"""SET_ATTITUDE_TARGET: attitude + thrust, the body rates ignored."""

LANDED_STATES = {
    mavlink.MAV_LANDED_STATE_UNDEFINED: "undefined",
    mavlink.MAV_LANDED_STATE_ON_GROUND: "on_ground",
    mavlink.MAV_LANDED_STATE_IN_AIR: "in_air",
    mavlink.MAV_LANDED_STATE_TAKEOFF: "takeoff",
    mavlink.MAV_LANDED_STATE_LANDING: "landing",
}


def codec(system_id: int, component_id: int, file: Optional[Any] = None) -> "mavlink.MAVLink":
    """A MAVLink 2 encoder / parser for (system_id, component_id); `file` has ``write(bytes)`` (None: parse only)."""
    m = mavlink.MAVLink(file, srcSystem=system_id, srcComponent=component_id)
    m.robust_parsing = True  # a corrupted datagram becomes BAD_DATA, not an exception in the receive loop
    return m


def px4_custom_mode(name: str) -> int:
    """HEARTBEAT.custom_mode of a PX4 mode name (a key of PX4_MODES)."""
    if name not in PX4_MODES:
        raise ValueError(f"unknown PX4 mode {name!r}; expected one of {sorted(PX4_MODES)}")
    main, sub = PX4_MODES[name]
    return (main << 16) | (sub << 24)


def px4_mode_name(custom_mode: int) -> str:
    """The PX4 mode name of a HEARTBEAT.custom_mode ("MAIN:SUB" numbers when not in PX4_MODES)."""
    main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
    key = (main, sub if main == 4 else 0)  # only AUTO's sub modes name a different mode
    for name, ms in PX4_MODES.items():
        if ms == key:
            return name
    return f"{main}:{sub}"


def landed_state_name(state: int) -> str:
    return LANDED_STATES.get(int(state), f"unknown({int(state)})")


def result_name(result: int) -> str:
    """MAV_RESULT name without its prefix, e.g. "TEMPORARILY_REJECTED"."""
    entry = mavlink.enums["MAV_RESULT"].get(int(result))
    return entry.name.replace("MAV_RESULT_", "") if entry is not None else f"MAV_RESULT({int(result)})"
