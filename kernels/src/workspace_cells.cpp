#include "dangermap/kernels/workspace_cells.hpp"

#include <cmath>

#include "cpu_features.hpp"

namespace dangermap::kernels {
namespace {

// floor for |v| < 2^31 without a libm call; exact.
inline std::int32_t floorToInt(double v) {
  const auto i = static_cast<std::int32_t>(v);
  return i - (v < static_cast<double>(i) ? 1 : 0);
}

// Branch-free so that the loop vectorises; instantiated twice below (AVX2 and baseline) and
// chosen at run time. A manual dispatch rather than target_clones: ifunc resolvers run
// before the sanitizer runtimes initialise.
template <int kVariant>
inline __attribute__((always_inline)) void cellsLoop(const float* x, const float* y, const float* z,
                                                     std::size_t n, const WorkspaceCellParams& p,
                                                     std::uint32_t* cell) noexcept {
  const float cx = p.center[0], cy = p.center[1], cz = p.center[2];
  const float r2 = p.radius2;
  const bool sphere = r2 > 0.0f;
  const bool box = p.use_box;
  const float bx0 = p.box_min[0], by0 = p.box_min[1], bz0 = p.box_min[2];
  const float bx1 = p.box_max[0], by1 = p.box_max[1], bz1 = p.box_max[2];
  const double inv = p.inv_resolution;
  const std::int32_t lx = p.lo[0], ly = p.lo[1], lz = p.lo[2];
  const std::uint32_t nx = p.n[0], ny = p.n[1], nz = p.n[2];
  for (std::size_t i = 0; i < n; ++i) {
    const float px = x[i], py = y[i], pz = z[i];
    const float dx = px - cx, dy = py - cy, dz = pz - cz;
    const bool in_sphere = (!sphere) | (dx * dx + dy * dy + dz * dz <= r2);
    const bool in_box = (!box) | ((px >= bx0) & (px <= bx1) & (py >= by0) & (py <= by1) &
                                  (pz >= bz0) & (pz <= bz1));
    const auto ux = static_cast<std::uint32_t>(floorToInt(inv * static_cast<double>(px)) - lx);
    const auto uy = static_cast<std::uint32_t>(floorToInt(inv * static_cast<double>(py)) - ly);
    const auto uz = static_cast<std::uint32_t>(floorToInt(inv * static_cast<double>(pz)) - lz);
    const bool in_cube = (ux < nx) & (uy < ny) & (uz < nz);
    cell[i] = (in_sphere & in_box & in_cube) ? ux + nx * (uy + ny * uz) : kNoCell;
  }
}

__attribute__((target("avx2"))) void cellsAvx2(const float* x, const float* y, const float* z,
                                               std::size_t n, const WorkspaceCellParams& p,
                                               std::uint32_t* cell) noexcept {
  cellsLoop<1>(x, y, z, n, p, cell);
}

__attribute__((target("avx512f,avx512dq,avx512bw,avx512vl,prefer-vector-width=512"))) void
cellsAvx512(const float* x, const float* y, const float* z, std::size_t n,
            const WorkspaceCellParams& p, std::uint32_t* cell) noexcept {
  cellsLoop<2>(x, y, z, n, p, cell);
}

void cellsBaseline(const float* x, const float* y, const float* z, std::size_t n,
                   const WorkspaceCellParams& p, std::uint32_t* cell) noexcept {
  cellsLoop<0>(x, y, z, n, p, cell);
}

}  // namespace

void workspaceCells(const float* x, const float* y, const float* z, std::size_t n,
                    const WorkspaceCellParams& p, std::uint32_t* cell) noexcept {
  if (detail::haveAvx512()) {
    cellsAvx512(x, y, z, n, p, cell);
  } else if (detail::haveAvx2()) {
    cellsAvx2(x, y, z, n, p, cell);
  } else {
    cellsBaseline(x, y, z, n, p, cell);
  }
}

void workspaceCellsReference(const float* x, const float* y, const float* z, std::size_t n,
                             const WorkspaceCellParams& p, std::uint32_t* cell) noexcept {
  for (std::size_t i = 0; i < n; ++i) {
    cell[i] = kNoCell;
    if (p.radius2 > 0.0f) {
      const float dx = x[i] - p.center[0], dy = y[i] - p.center[1], dz = z[i] - p.center[2];
      if (!(dx * dx + dy * dy + dz * dz <= p.radius2)) continue;
    }
    if (p.use_box && !(x[i] >= p.box_min[0] && x[i] <= p.box_max[0] && y[i] >= p.box_min[1] &&
                       y[i] <= p.box_max[1] && z[i] >= p.box_min[2] && z[i] <= p.box_max[2])) {
      continue;
    }
    const double c[3] = {x[i], y[i], z[i]};
    std::int64_t u[3];
    bool inside = true;
    for (int a = 0; a < 3; ++a) {
      u[a] = static_cast<std::int64_t>(std::floor(p.inv_resolution * c[a])) - p.lo[a];
      inside = inside && u[a] >= 0 && u[a] < static_cast<std::int64_t>(p.n[a]);
    }
    if (inside) cell[i] = static_cast<std::uint32_t>(u[0] + p.n[0] * (u[1] + p.n[1] * u[2]));
  }
}

}  // namespace dangermap::kernels
