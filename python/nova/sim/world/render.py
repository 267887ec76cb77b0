"""MuJoCo offscreen rendering of a world through a bounded pool of mocap bodies.

The model holds a fixed number of cylinder and box bodies (the pool); every frame the obstacles nearest the camera
and in its view are assigned to pool slots (position, yaw, size and colour written into the model), the rest are
parked below the ground. So a 1 km forest of thousands of trees renders at the cost of the pool, not of the forest.
The camera uses the seed's intrinsics exactly (MuJoCo's focalpixel/principalpixel/sensorsize camera model gives
fx ≠ fy and an off-centre principal point).
"""

from __future__ import annotations

import os
import time
from typing import TYPE_CHECKING, Tuple

import numpy as np

from nova.sensors import CameraFrame, SimTruth
from nova.sim.world.primitives import CYLINDER

if TYPE_CHECKING:  # pragma: no cover
    from nova.sim.world.world import World

__all__ = ["PoolRenderer", "egl_available"]

PARK_Z = -100.0
HIDDEN_GROUP = 5
Z_NEAR = 0.05
Z_FAR = 400.0


def _import_mujoco():
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise RuntimeError("render=True needs the 'sim' extra (pip install 'nova-autonomy[sim]'): " + str(exc))
    return mujoco


def egl_available() -> tuple:
    """(True, "") if a MuJoCo offscreen context can be made here, else (False, reason)."""
    try:
        mujoco = _import_mujoco()
        m = mujoco.MjModel.from_xml_string(
            '<mujoco><visual><global offwidth="16" offheight="16"/></visual><worldbody>'
            '<geom type="sphere" size="1"/></worldbody></mujoco>')
        r = mujoco.Renderer(m, 16, 16)
        r.close()
        return True, ""
    except Exception as exc:  # noqa: BLE001 - any GL failure means "no rendering here"
        return False, f"MuJoCo offscreen rendering unavailable (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {exc}"


def _yaw_quat(yaw: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(0.5 * yaw), np.zeros_like(yaw), np.zeros_like(yaw), np.sin(0.5 * yaw)], axis=-1)


def _mat_to_quat(R: np.ndarray) -> np.ndarray:
    """[w, x, y, z] of a rotation matrix (Shepperd)."""
    tr = np.trace(R)
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    return q / np.linalg.norm(q)


def _geom_xml(kind: int, centre, half, yaw: float, rgba, name: str) -> str:
    c = " ".join(f"{v:.4f}" for v in centre)
    col = " ".join(f"{v:.3f}" for v in rgba)
    q = " ".join(f"{v:.6f}" for v in _yaw_quat(np.array(yaw)))
    if kind == CYLINDER:
        size = f"{half[0]:.4f} {half[2]:.4f}"
        return f'<geom name="{name}" type="cylinder" pos="{c}" size="{size}" rgba="{col}" contype="0" conaffinity="0"/>'
    size = " ".join(f"{v:.4f}" for v in half)
    return (f'<geom name="{name}" type="box" pos="{c}" quat="{q}" size="{size}" rgba="{col}" contype="0" '
            'conaffinity="0"/>')


def _decoy_walks(world: "World") -> list:
    """Per decoy of ``world.decoy_parts``, its walk or None (static): a world whose decoys were set after its
    construction (the detector dataset's scenes) has static ones only."""
    walks = list(getattr(world, "decoy_walks", []))[:len(world.decoy_parts)]
    return walks + [None] * (len(world.decoy_parts) - len(walks))


def _scene_xml(world: "World", n_cyl: int, n_box: int, size: Tuple[int, int],
               intrinsics: Tuple[float, float, float, float]) -> str:
    """The MJCF of the world's fixed scene: ground, lights, the camera with the (reduced) image's intrinsics, the
    target's and the decoys' geoms, and the pool of n_cyl cylinder and n_box box slots (parked)."""
    W, H = size
    fx, fy, cx, cy = intrinsics
    parts = [
        '<mujoco model="nova-world"><compiler angle="radian"/><statistic extent="1" center="0 0 0"/>',
        f'<visual><global offwidth="{W}" offheight="{H}"/><map znear="{Z_NEAR}" zfar="{Z_FAR}"/>',
        '<quality shadowsize="0" offsamples="0" numslices="16"/>',
        '<headlight ambient="0.3 0.3 0.3" diffuse="0.3 0.3 0.3" specular="0 0 0"/>',
        '</visual><asset>',
        '<texture name="grid" type="2d" builtin="checker" rgb1="{0} {1} {2}" rgb2="{3} {4} {5}" width="256" '
        'height="256" mark="random" random="0.3" markrgb="0.2 0.2 0.2"/>'.format(
            *world.mission.ground_rgba[:3], *[0.8 * c for c in world.mission.ground_rgba[:3]]),
        '<material name="ground" texture="grid" texrepeat="400 400" reflectance="0"/></asset><worldbody>',
        '<light name="sun" directional="true" pos="0 0 100" dir="-0.3 -0.2 -1" diffuse="0.7 0.7 0.7" '
        'ambient="0.25 0.25 0.25" specular="0 0 0" castshadow="false"/>',
        '<geom name="ground" type="plane" size="0 0 1" material="ground" contype="0" conaffinity="0"/>',
        # MuJoCo's principal point offset is measured from the image centre, with both signs flipped w.r.t.
        # (cx − W/2, cy − H/2) (checked by the test of the target's projected box).
        f'<body name="camera" mocap="true"><camera name="cam" focalpixel="{fx} {fy}" '
        f'principalpixel="{W / 2 - cx} {H / 2 - cy}" resolution="{W} {H}" '
        f'sensorsize="{W * 1e-5} {H * 1e-5}"/></body>',
        '<body name="target" mocap="true">',
    ]
    tgt = world.target_parts
    for i in range(len(tgt)):
        parts.append(_geom_xml(tgt.kind[i], tgt.centre[i], tgt.half[i], tgt.yaw[i], tgt.rgba[i], f"target{i}"))
    parts.append("</body>")
    walks = _decoy_walks(world)
    for k, dec in enumerate(world.decoy_parts):
        # a walking decoy is a mocap body moved by its offset each frame (its geoms placed at its start)
        mocap = ' mocap="true"' if walks[k] is not None else ""
        parts.append(f'<body name="decoy{k}"{mocap}>')
        for i in range(len(dec)):
            parts.append(_geom_xml(dec.kind[i], dec.centre[i], dec.half[i], dec.yaw[i], dec.rgba[i],
                                   f"decoy{k}_{i}"))
        parts.append("</body>")
    for i in range(n_cyl):
        parts.append(f'<body name="pc{i}" mocap="true" pos="0 0 {PARK_Z}"><geom name="pc{i}" type="cylinder" '
                     'size="0.1 0.1" contype="0" conaffinity="0"/></body>')
    for i in range(n_box):
        parts.append(f'<body name="pb{i}" mocap="true" pos="0 0 {PARK_Z}"><geom name="pb{i}" type="box" '
                     'size="0.1 0.1 0.1" contype="0" conaffinity="0"/></body>')
    parts.append("</worldbody></mujoco>")
    return "".join(parts)


class PoolRenderer:
    def __init__(self, world: "World", n_cyl: int, n_box: int, scale: float = 1.0, rgb: bool = True) -> None:
        mujoco = _import_mujoco()
        self.mj = mujoco
        self.world = world
        cam = world.camera
        self.factor = int(round(1.0 / scale))
        self.full = (cam.height, cam.width)
        self.draw_rgb = rgb
        W, H = -(-cam.width // self.factor), -(-cam.height // self.factor)
        # Intrinsics of the reduced image: pixel centres map as u_r = (u + 0.5)/f − 0.5.
        fx, fy = cam.fx / self.factor, cam.fy / self.factor
        cx, cy = (cam.cx + 0.5) / self.factor - 0.5, (cam.cy + 0.5) / self.factor - 0.5
        tgt = world.target_parts
        self.model = mujoco.MjModel.from_xml_string(_scene_xml(world, n_cyl, n_box, (W, H), (fx, fy, cx, cy)))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.n_slots = n_cyl + n_box
        self.n_cyl, self.n_box = n_cyl, n_box
        bid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)  # noqa: E731
        gid = lambda n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n)  # noqa: E731
        self.cam_mocap = m.body_mocapid[bid("camera")]
        self.target_mocap = m.body_mocapid[bid("target")]
        self.cyl_mocap = np.array([m.body_mocapid[bid(f"pc{i}")] for i in range(n_cyl)], int)
        self.box_mocap = np.array([m.body_mocapid[bid(f"pb{i}")] for i in range(n_box)], int)
        self.cyl_geom = np.array([gid(f"pc{i}") for i in range(n_cyl)], int)
        self.box_geom = np.array([gid(f"pb{i}") for i in range(n_box)], int)
        # Per geom: seg label (0 obstacle, 1 target, 2.. decoys) and, for pool geoms, the obstacle it shows.
        self.geom_label = np.zeros(m.ngeom + 1, np.int32)  # last entry: sky / nothing
        for i in range(len(tgt)):
            self.geom_label[gid(f"target{i}")] = 1
        for k, dec in enumerate(world.decoy_parts):
            for i in range(len(dec)):
                self.geom_label[gid(f"decoy{k}_{i}")] = k + 2
        self.geom_prim = np.full(m.ngeom + 1, -1, np.int64)
        self.walker_mocap = [(m.body_mocapid[bid(f"decoy{k}")], walk) for k, walk in enumerate(_decoy_walks(world))
                             if walk is not None]
        self.renderer = mujoco.Renderer(m, H, W)
        r = self.renderer
        # The native decode reads the renderer's scene, context and rectangle (private in mujoco 3.1-4.1, the range
        # pyproject.toml admits); without them, or for an orthographic camera, the renderer's own depth and
        # segmentation passes are used.
        self.native_decode = all(hasattr(r, a) for a in ("_scene", "_rect", "_mjr_context", "_gl_context"))
        self._id_buf = np.empty((H, W, 3), np.uint8)
        self._depth_buf = np.empty((H, W), np.float32)
        # Reverse-Z coefficients in float32, as mujoco.Renderer computes them: depth = d / (buffer + c).
        extent = m.stat.extent
        zfar, znear = np.float32(m.vis.map.zfar * extent), np.float32(m.vis.map.znear * extent)
        c_coef = -(zfar + znear) / (zfar - znear)
        d_coef = -(np.float32(2) * zfar * znear) / (zfar - znear)
        self._c_coef = float(np.float32(-0.5) * c_coef - np.float32(0.5))
        self._d_coef = float(np.float32(-0.5) * d_coef)
        self._low_texture = np.ascontiguousarray(world.obstacles.low_texture, dtype=bool)
        self._thin_m32 = np.ascontiguousarray(world.obstacles.thin_m, dtype=np.float32)
        self.scene_option = mujoco.MjvOption()
        self.scene_option.geomgroup[:] = 1
        self.scene_option.geomgroup[HIDDEN_GROUP] = 0
        self.sun = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_LIGHT, "sun")
        self._sun_diffuse = m.light_diffuse[self.sun].copy()
        self._sun_ambient = m.light_ambient[self.sun].copy()
        self._head_diffuse = m.vis.headlight.diffuse.copy()
        self._head_ambient = m.vis.headlight.ambient.copy()

    def _assign_pool(self, p_WC: np.ndarray, R_WC: np.ndarray) -> None:
        w = self.world
        obs = w.obstacles
        m, d = self.model, self.data
        idx, _, dist = w.visible_obstacles(p_WC, R_WC)
        order = idx[np.argsort(dist, kind="stable")]
        cyl = order[obs.kind[order] == CYLINDER][: self.n_cyl]
        box = order[obs.kind[order] != CYLINDER][: self.n_box]
        w.record_stat("pool_wanted", int(idx.size))
        w.record_stat("pool_used", int(cyl.size + box.size))
        self.geom_prim[:] = -1
        for prims, mocap, geom in ((cyl, self.cyl_mocap, self.cyl_geom), (box, self.box_mocap, self.box_geom)):
            n = prims.size
            d.mocap_pos[mocap[n:]] = (0.0, 0.0, PARK_Z)
            m.geom_group[geom[n:]] = HIDDEN_GROUP  # parked slots are not even added to the scene
            m.geom_group[geom[:n]] = 0
            if n == 0:
                continue
            d.mocap_pos[mocap[:n]] = obs.centre[prims]
            d.mocap_quat[mocap[:n]] = _yaw_quat(obs.yaw[prims])
            g = geom[:n]
            if prims is cyl:
                m.geom_size[g, 0] = obs.half[prims, 0]
                m.geom_size[g, 1] = obs.half[prims, 2]
            else:
                m.geom_size[g] = obs.half[prims]
            m.geom_rbound[g] = np.linalg.norm(obs.half[prims], axis=1)
            m.geom_rgba[g] = obs.rgba[prims]
            self.geom_prim[g] = prims

    def observe(self, t: float, p_WC: np.ndarray, R_WC: np.ndarray) -> CameraFrame:
        mj = self.mj
        w = self.world
        m, d = self.model, self.data
        self._assign_pool(p_WC, R_WC)
        st = w.target_state(t)
        d.mocap_pos[self.target_mocap] = (st.p_W[0], st.p_W[1], 0.0)
        d.mocap_quat[self.target_mocap] = _yaw_quat(np.array(st.yaw))
        for mocap, walk in self.walker_mocap:
            d.mocap_pos[mocap] = (*walk.offset(t), 0.0)
        d.mocap_pos[self.cam_mocap] = p_WC
        # MuJoCo cameras look along −z with y up: R_W,mj = R_WC · diag(1, −1, −1).
        d.mocap_quat[self.cam_mocap] = _mat_to_quat(R_WC * np.array([1.0, -1.0, -1.0]))
        illum = w.illumination(p_WC)
        m.light_diffuse[self.sun] = self._sun_diffuse * illum
        m.light_ambient[self.sun] = self._sun_ambient * illum
        m.vis.headlight.diffuse[:] = self._head_diffuse * max(illum, 0.3)
        m.vis.headlight.ambient[:] = self._head_ambient * illum
        mj.mj_kinematics(m, d)
        mj.mj_camlight(m, d)
        r = self.renderer
        t0 = time.perf_counter()
        r.update_scene(d, camera="cam", scene_option=self.scene_option)
        rgb = r.render().copy() if self.draw_rgb else None
        if self.native_decode and not r._scene.camera[0].orthographic:
            z, seg, low, thin = self._depth_and_labels()
            w.record_stat("gl_ms", 1e3 * (time.perf_counter() - t0))
            if self.factor > 1:
                z, seg, low, thin = (self._up(a) for a in (z, seg, low, thin))
                rgb = self._up(rgb) if rgb is not None else None
            meas = w.stereo.apply(z, low, thin)
            return CameraFrame(t, rgb, meas, SimTruth(z, seg, illum))
        r.enable_depth_rendering()
        depth = r.render().copy()
        r.disable_depth_rendering()
        r.enable_segmentation_rendering()
        seg_raw = r.render()
        r.disable_segmentation_rendering()
        w.record_stat("gl_ms", 1e3 * (time.perf_counter() - t0))
        geom = np.where(seg_raw[..., 1] == int(mj.mjtObj.mjOBJ_GEOM), seg_raw[..., 0], -1)
        geom = np.where(geom < 0, m.ngeom, geom)
        seg = self.geom_label[geom]
        prim = self.geom_prim[geom]
        obs = w.obstacles
        ok = prim >= 0
        pi = np.maximum(prim, 0)
        low = ok & obs.low_texture[pi]
        thin = np.where(ok, obs.thin_m[pi], 0.0).astype(np.float32)
        z = depth.astype(np.float32)
        z[(depth >= 0.99 * Z_FAR) | (geom == m.ngeom)] = np.inf
        if self.factor > 1:
            z, seg, low, thin = (self._up(a) for a in (z, seg, low, thin))
            rgb = self._up(rgb) if rgb is not None else None
        meas = w.stereo.apply(z, low, thin)
        return CameraFrame(t, rgb, meas, SimTruth(z, seg.astype(np.int32), illum))

    def _depth_and_labels(self):
        """One segmentation-flag render read as depth + id colours together (mujoco.Renderer renders the scene
        twice for its depth and segmentation passes, with the same flags), decoded natively: the same bits as the
        numpy path below (``native_decode = False``)."""
        from nova._core import sim as _native

        mj, r = self.mj, self.renderer
        scn = r._scene
        flags = scn.flags.copy()
        try:
            scn.flags[mj.mjtRndFlag.mjRND_SEGMENT] = True
            scn.flags[mj.mjtRndFlag.mjRND_IDCOLOR] = True
            if r._gl_context:
                r._gl_context.make_current()
            mj.mjr_render(r._rect, scn, r._mjr_context)
            mj.mjr_readPixels(self._id_buf, self._depth_buf, r._rect, r._mjr_context)
        finally:
            np.copyto(scn.flags, flags)
        # Seg id → (objid, objtype), exactly as mujoco.Renderer builds it.
        ngeoms = scn.ngeom
        table = np.full((ngeoms + 1, 2), -1, dtype=np.int32)
        vis = [g for g in scn.geoms[:ngeoms] if g.segid != -1]
        ids = np.array([g.segid + 1 for g in vis], np.int32)
        table[ids, 0] = np.array([g.objid for g in vis], np.int32)
        table[ids, 1] = np.array([g.objtype for g in vis], np.int32)
        return _native.decode_render(self._id_buf, self._depth_buf, table, self.geom_label, self.geom_prim,
                                     self._low_texture, self._thin_m32, int(mj.mjtObj.mjOBJ_GEOM), self._c_coef,
                                     self._d_coef, float(np.float32(0.99 * Z_FAR)))

    def _up(self, a: np.ndarray) -> np.ndarray:
        f = self.factor
        H, W = self.full
        return np.repeat(np.repeat(a, f, axis=0), f, axis=1)[:H, :W]

    def close(self) -> None:
        self.renderer.close()
