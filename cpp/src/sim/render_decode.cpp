#include "nova/sim/render_decode.hpp"

#include <limits>
#include <stdexcept>
#include <string>

namespace nova {
namespace sim {

void decode_render(const RenderDecodeTables& t, const std::uint8_t* id_rgb, const float* depth_buf, int h, int w,
                   float* z, std::int32_t* seg, std::uint8_t* low, float* thin) {
  constexpr float kInf = std::numeric_limits<float>::infinity();
  for (int y = 0; y < h; ++y) {
    const long src = static_cast<long>(h - 1 - y) * w;  // OpenGL rows are bottom-up
    const long dst = static_cast<long>(y) * w;
    for (int x = 0; x < w; ++x) {
      const std::uint8_t* px = id_rgb + 3 * (src + x);
      const long s = static_cast<long>(px[0]) + 256L * px[1] + 65536L * px[2];
      if (s >= t.n_segid) throw std::out_of_range("segmentation id " + std::to_string(s) + " outside the scene");
      const std::int32_t objid = t.segid_table[2 * s], objtype = t.segid_table[2 * s + 1];
      long geom = objtype == t.geom_objtype ? static_cast<long>(objid) : -1;
      if (geom < 0) geom = t.ngeom;
      if (geom > t.ngeom) throw std::out_of_range("geom id " + std::to_string(geom) + " outside the model");
      const std::int64_t prim = t.geom_prim[geom];
      if (prim >= t.n_prims) throw std::out_of_range("obstacle index " + std::to_string(prim) + " out of range");
      const float depth = static_cast<float>(t.d_coef / (static_cast<double>(depth_buf[src + x]) + t.c_coef));
      const long i = dst + x;
      seg[i] = t.geom_label[geom];
      low[i] = prim >= 0 ? (t.low_texture[prim] ? 1 : 0) : 0;
      thin[i] = prim >= 0 ? t.thin_m[prim] : 0.0f;
      z[i] = (depth >= t.far_thr || geom == t.ngeom) ? kInf : depth;
    }
  }
}

}  // namespace sim
}  // namespace nova
