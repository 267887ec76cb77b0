"""NOVA's onboard runtime (issue 18), first step: the flight-controller link.

==================  ========================================================================================
``frames``          PX4's NED / FRD ↔ NOVA's ENU / FLU (attitude, body rates, world vectors)
``thrust``          newtons ↔ PX4's normalised thrust (:class:`ThrustModel`)
``transport``       ``udp:`` / ``udpout:`` / ``serial:`` addresses and their byte links
``px4_protocol``    the MAVLink vocabulary shared by the link and the stand-in (pymavlink, MAVLink 2)
``px4_offboard``    :class:`Px4Offboard`: heartbeats, the setpoint stream, arming, land, attitude, landed state
``px4_standin``     :class:`Px4StandIn`: a MAVLink endpoint with PX4's offboard rules, for tests and ``nova sitl``
``failsafe``        :class:`FailsafeSupervisor`: which command reaches PX4 each tick (hold, land, hand back)
``brake``           :class:`Brake`: the hold's brake on the last velocity over the ground (numpy only)
==================  ========================================================================================

``frames`` and ``thrust`` need only numpy; the MAVLink modules need the ``[flight]`` extra (pymavlink) and are
imported on first use of their names here.
"""

from nova.runtime.frames import q_NF_from_q_WB, q_WB_from_q_NF
from nova.runtime.thrust import ThrustModel

__all__ = [
    "Brake",
    "FailsafeSupervisor",
    "FlightControllerRefused",
    "OffboardSettings",
    "Px4Offboard",
    "Px4StandIn",
    "StandInSettings",
    "ThrustModel",
    "parse_fc_address",
    "q_NF_from_q_WB",
    "q_WB_from_q_NF",
]

_LAZY = {
    "Brake": "nova.runtime.brake",
    "FailsafeSupervisor": "nova.runtime.failsafe",
    "FlightControllerRefused": "nova.runtime.px4_offboard",
    "OffboardSettings": "nova.runtime.px4_offboard",
    "Px4Offboard": "nova.runtime.px4_offboard",
    "Px4StandIn": "nova.runtime.px4_standin",
    "StandInSettings": "nova.runtime.px4_standin",
    "parse_fc_address": "nova.runtime.transport",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'nova.runtime' has no attribute {name!r}")
