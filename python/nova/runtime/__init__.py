"""NOVA's onboard runtime (issue 18), first step: the flight-controller link.

==================  ========================================================================================
``frames``          PX4's NED / FRD ↔ NOVA's ENU / FLU (attitude, body rates, world vectors)
``thrust``          newtons ↔ PX4's normalised thrust (:class:`ThrustModel`)
==================  ========================================================================================
"""

from nova.runtime.frames import q_NF_from_q_WB, q_WB_from_q_NF
from nova.runtime.thrust import ThrustModel

__all__ = ["ThrustModel", "q_NF_from_q_WB", "q_WB_from_q_NF"]
