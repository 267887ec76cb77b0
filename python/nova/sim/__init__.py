"""NOVA's closed-loop simulator: `nova sim` flies the onboard pipeline (:mod:`nova.pipeline`) in a simulated world.

Modules: :mod:`nova.sim.vehicle` (plant + PX4-like inner loop), :mod:`nova.sim.imu`, :mod:`nova.sim.runner`,
:mod:`nova.sim.metrics`, :mod:`nova.sim.plots`, :mod:`nova.sim.postmortem` (a collision explains itself),
:mod:`nova.sim.cli`, :mod:`nova.sim.config`, and :mod:`nova.sim.world` (worlds, rendering, missions). See
docs/simulation.md.
"""
