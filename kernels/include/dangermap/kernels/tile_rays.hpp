#pragma once
/// @file
/// The rays of a 4 × 4 tile of an organised depth image tested against one box: the inner
/// test of the projective free-space backend (which costed voxels did a pixel's ray cross?).

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>

namespace dangermap::kernels {

/// Segment o → e against the box [lo, hi]: true when they share more than a point. The slab
/// test in float, axis by axis (x, y, z), with 1/d per axis; an axis along which the segment
/// does not move (d == 0) passes when o lies in [lo, hi).
inline bool segmentCrossesBox(const Eigen::Vector3f& o, const Eigen::Vector3f& e,
                              const Eigen::Vector3f& lo, const Eigen::Vector3f& hi) noexcept {
  float t0 = 0.0f, t1 = 1.0f;
  for (int a = 0; a < 3; ++a) {
    const float d = e[a] - o[a];
    if (d == 0.0f) {
      if (o[a] < lo[a] || o[a] >= hi[a]) return false;
      continue;
    }
    const float inv = 1.0f / d;
    float ta = (lo[a] - o[a]) * inv;
    float tb = (hi[a] - o[a]) * inv;
    if (ta > tb) {
      const float swap = ta;
      ta = tb;
      tb = swap;
    }
    t0 = t0 < ta ? ta : t0;
    t1 = tb < t1 ? tb : t1;
    if (t0 >= t1) return false;
  }
  return true;
}

/// A depth image's rays: per pixel the depth of its ray's end (camera z; below any cut, e.g.
/// -1, when the pixel has no ray) and the index of the end point in x, y, z (base frame).
struct ImageRays {
  const float* depth = nullptr;        ///< width × height, row-major
  const std::uint32_t* ray = nullptr;  ///< width × height; read only where depth >= the cut
  const float* x = nullptr;            ///< ray ends
  const float* y = nullptr;
  const float* z = nullptr;
  int width = 0;
};

/// The pixels of the 4 × 4 tile whose top-left pixel is (u0, v0) — the whole tile inside the
/// image — among `lanes` (bit 4·row + column), whose depth is >= `zcut` and whose ray from `o`
/// to its end crosses [lo, hi] (segmentCrossesBox): a mask of the same layout. AVX-512 when
/// the CPU has it (kernels/simd.hpp); the same mask as tileRaysCrossingBoxReference.
std::uint32_t tileRaysCrossingBox(const ImageRays& rays, int u0, int v0, std::uint32_t lanes,
                                  float zcut, const Eigen::Vector3f& o, const Eigen::Vector3f& lo,
                                  const Eigen::Vector3f& hi) noexcept;

/// Plain scalar reference of tileRaysCrossingBox.
std::uint32_t tileRaysCrossingBoxReference(const ImageRays& rays, int u0, int v0,
                                           std::uint32_t lanes, float zcut,
                                           const Eigen::Vector3f& o, const Eigen::Vector3f& lo,
                                           const Eigen::Vector3f& hi) noexcept;

/// Up to 16 boxes, each with the one pixel whose ray is to be tested against it (structure of
/// arrays, entry i for box i): the box [lo_i, lo_i + size] per axis, the pixel, and the depth
/// below which that pixel's ray is not tested (the box's nearest depth, less a slack).
struct BoxRays {
  const float* lo_x = nullptr;
  const float* lo_y = nullptr;
  const float* lo_z = nullptr;
  const float* zcut = nullptr;
  const std::uint32_t* pixel = nullptr;  ///< an entry >= the pixel count: no ray for that box
};

/// Bit i (i < n ≤ 16) set when box i's pixel is below `pixel_count`, that pixel's depth is
/// >= its zcut, and its ray from `o` to its end crosses [lo_i, lo_i + size]
/// (segmentCrossesBox, with the upper corner lo_i + size in float). The entries past n are
/// not read. AVX-512 when the CPU has it (kernels/simd.hpp); the same mask as
/// pixelRaysCrossingBoxesReference.
std::uint32_t pixelRaysCrossingBoxes(const ImageRays& rays, std::uint32_t pixel_count,
                                     const BoxRays& boxes, int n, float size,
                                     const Eigen::Vector3f& o) noexcept;

/// Plain scalar reference of pixelRaysCrossingBoxes.
std::uint32_t pixelRaysCrossingBoxesReference(const ImageRays& rays, std::uint32_t pixel_count,
                                              const BoxRays& boxes, int n, float size,
                                              const Eigen::Vector3f& o) noexcept;

/// The entries of the 4 × 4 block at (u0, v0) of a row-major array of `stride` columns (the
/// whole block inside it) that are >= `cut` (ordered: NaN is not): bit 4·row + column.
/// AVX-512 when the CPU has it; the same mask as blockAtLeastReference.
std::uint32_t blockAtLeast(const float* values, int stride, int u0, int v0, float cut) noexcept;

/// Plain scalar reference of blockAtLeast.
std::uint32_t blockAtLeastReference(const float* values, int stride, int u0, int v0,
                                    float cut) noexcept;

/// The entries of the `cols` × `rows` rectangle (each 1 to 16) at (u0, v0) of a row-major
/// array of `stride` columns (the rectangle inside it) that are >= `cut` (ordered: NaN is
/// not): bit c of masks[r] for entry (u0 + c, v0 + r). True when any entry is. AVX-512 when
/// the CPU has it; the same masks as rectAtLeastReference.
bool rectAtLeast(const float* values, int stride, int u0, int v0, int cols, int rows, float cut,
                 std::uint16_t* masks) noexcept;

/// Plain scalar reference of rectAtLeast.
bool rectAtLeastReference(const float* values, int stride, int u0, int v0, int cols, int rows,
                          float cut, std::uint16_t* masks) noexcept;

/// The deepest value of every 4 × 4 tile of the tile rows [tv0, tv1) of a `width` × `height`
/// row-major depth image, and of every coarse tile (4 × 4 tiles) over those rows: tile (tu, tv)
/// into tiles[tv · tiles_w + tu] and coarse tile cu into coarse[cu], where
/// tiles_w = ⌈width / 4⌉ and the coarse row has ⌈tiles_w / 4⌉ entries. A tile's pixels outside
/// the image count as -1, and so does a coarse row's start: each entry is the larger of -1 and
/// its pixels. Depths are finite or -1 (no NaN). AVX-512 when the CPU has it; the same
/// values as tileMaximaReference.
void tileMaxima(const float* depth, int width, int height, int tv0, int tv1, float* tiles,
                float* coarse) noexcept;

/// Plain scalar reference of tileMaxima.
void tileMaximaReference(const float* depth, int width, int height, int tv0, int tv1, float* tiles,
                         float* coarse) noexcept;

/// Sets out[0, n) to `value` (AVX-512 stores when the CPU has it).
void fillFloats(float* out, std::size_t n, float value) noexcept;

}  // namespace dangermap::kernels
