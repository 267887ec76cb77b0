"""``nova sitl``: a simulated vehicle behind MAVLink (PX4's semantics) and a camera server (docs/runtime.md)."""

from nova.sitl.sitl import Sitl, SitlFaults, SitlResult

__all__ = ["Sitl", "SitlFaults", "SitlResult"]
