"""The simulated world: the seed's four missions, the moving target, and the simulated stereo camera.

`make_world(name, seed, render)` builds a mission deterministically from the seed. `World.observe` renders the
camera with MuJoCo (render=True) or ray-casts the true primitives in numpy (fast mode) and applies the D455 stereo
model. See docs/simulation-world.md.
"""

from __future__ import annotations

from nova.config import CameraConfig, ExtrinsicsConfig
from nova.sim.world.missions import MISSIONS, DecoyWalk
from nova.sim.world.path import TargetState
from nova.sim.world.render import egl_available
from nova.sim.world.world import World, make_mission, mission_duration_s

__all__ = ["SCENARIOS", "DecoyWalk", "TargetState", "World", "egl_available", "make_world", "mission_duration_s"]

SCENARIOS = ("urban-maze", "forest-trail", "building-transition", "elevated-tracking")
assert tuple(MISSIONS) == SCENARIOS


def make_world(name: str, seed: int = 0, render: bool = True, camera: CameraConfig = CameraConfig(),
               extrinsics: ExtrinsicsConfig = ExtrinsicsConfig(), *, fast_stride: int = 8,
               pool_cylinders: int = 160, pool_boxes: int = 160, render_scale: float = 1.0,
               render_rgb: bool = True, fast_window_px: int = 128, walking_decoys=None) -> World:
    """Build mission `name` from `seed` (same seed ⇒ same world).

    render=True draws with MuJoCo offscreen (needs EGL or OSMesa, MUJOCO_GL defaults to egl); render=False is the
    fast mode (numpy ray casting, rgb is None). fast_stride: pixel spacing of the fast mode's coarse depth grid;
    fast_window_px: the target's / decoys' window is ray-cast at full resolution up to this many pixels of
    extent, and at every 2nd (3rd, …) pixel beyond, so a near target costs no more than a far one.
    pool_cylinders / pool_boxes: MuJoCo bodies re-placed around the camera each frame. render_scale ∈ {1, 0.5,
    0.25}: MuJoCo draws at that fraction of the resolution (intrinsics scaled) and the images are upsampled back to
    full size (4× / 16× less fill cost). render_rgb=False skips the RGB pass (frame.rgb is then None).
    walking_decoys: decoys that move (:class:`~nova.sim.world.missions.DecoyWalk`), a list or a function of the
    generated :class:`~nova.sim.world.missions.Mission` giving one (a campaign's crossing decoy is placed on the
    target's path).
    """
    if not isinstance(name, str):
        raise TypeError(f"scenario name must be a str, got {type(name).__name__}")
    if isinstance(seed, bool) or not isinstance(seed, (int,)) and not hasattr(seed, "__index__"):
        raise TypeError(f"seed must be an int, got {type(seed).__name__}")
    seed = int(seed)
    if seed < 0:
        raise ValueError(f"seed must be ≥ 0, got {seed}")
    mission = make_mission(name, seed)
    if walking_decoys is not None:
        walks = list(walking_decoys(mission) if callable(walking_decoys) else walking_decoys)
        if not all(isinstance(w, DecoyWalk) for w in walks):
            raise TypeError(f"walking_decoys must be DecoyWalk objects, got {[type(w).__name__ for w in walks]}")
        mission.walking_decoys = list(mission.walking_decoys) + walks
    return World(mission, seed, render, camera, extrinsics, fast_stride=fast_stride,
                 pool_cylinders=pool_cylinders, pool_boxes=pool_boxes, render_scale=render_scale,
                 render_rgb=render_rgb, fast_window_px=fast_window_px)
