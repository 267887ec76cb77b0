"""``nova sitl``: a simulated vehicle behind MAVLink (PX4's semantics) and a camera server (docs/runtime.md).

The names are imported on first use, so that ``nova --help`` (which registers ``nova sitl``) needs neither
pymavlink nor the simulator's extras."""

__all__ = ["Sitl", "SitlFaults", "SitlResult"]


def __getattr__(name: str):
    if name in __all__:
        from nova.sitl import sitl

        return getattr(sitl, name)
    raise AttributeError(f"module 'nova.sitl' has no attribute {name!r}")
