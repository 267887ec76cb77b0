#pragma once
/// Decoding of one MuJoCo segmentation-flag render (the depth buffer and the id-colour buffer read together) into
/// the world's true depth, labels and surface attributes — the kernel of python/nova/sim/world/render.py, whose
/// numpy path (mujoco.Renderer's depth and segmentation passes) stays the reference; same bits.
///
/// Per pixel (rows flipped: OpenGL's origin is bottom-left): depth z = (float)(d / ((double)buf + c)) with the
/// renderer's reverse-Z coefficients; seg id s = r + 256 g + 65536 b → (objid, objtype) = segid_table[s]; model
/// geom = objid if objtype is a geom else "nothing" (index ngeom); label = geom_label[geom], obstacle
/// prim = geom_prim[geom]; low_texture / thin_m of that obstacle (false / 0 when none); z = +inf where z ≥ far_thr
/// or nothing was hit.

#include <cstdint>

namespace nova {
namespace sim {

struct RenderDecodeTables {
  const std::int32_t* segid_table = nullptr;  ///< (n_segid, 2): objid, objtype per seg id (row 0: background)
  long n_segid = 0;
  const std::int32_t* geom_label = nullptr;   ///< (ngeom + 1): label per model geom, last entry = nothing
  const std::int64_t* geom_prim = nullptr;    ///< (ngeom + 1): obstacle index per model geom, −1 = none
  long ngeom = 0;
  const std::uint8_t* low_texture = nullptr;  ///< (n_prims): per obstacle
  const float* thin_m = nullptr;              ///< (n_prims): per obstacle (m, 0 = not thin)
  long n_prims = 0;
  std::int32_t geom_objtype = 5;              ///< mjOBJ_GEOM
  double c_coef = 0.0, d_coef = 0.0;          ///< depth = d / (buffer + c) (float32 coefficients, as doubles)
  float far_thr = 0.0f;                       ///< depths ≥ this are the far plane (+inf)
};

/// id_rgb (h, w, 3) and depth_buf (h, w) as read by mjr_readPixels (bottom row first); writes row-major top row
/// first z, seg, low (0/1), thin. Throws std::out_of_range for a seg id, objid or prim outside the tables.
void decode_render(const RenderDecodeTables& t, const std::uint8_t* id_rgb, const float* depth_buf, int h, int w,
                   float* z, std::int32_t* seg, std::uint8_t* low, float* thin);

}  // namespace sim
}  // namespace nova
