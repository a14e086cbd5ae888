#include "dangermap/kernels/tile_rays.hpp"

#include <algorithm>
#include <cstddef>

#include "cpu_features.hpp"

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define DANGERMAP_X86 1
#endif

namespace dangermap::kernels {
namespace {

#ifdef DANGERMAP_X86

// segmentCrossesBox in 16 lanes, one ray each, from o to (ex, ey, ez) against the lanes' boxes
// [lo, hi] (per axis), for the lanes of `alive`, with the same float operations: the slab
// bounds as min/max in the operand order that gives std::swap's and the ternaries' results
// (maxps and minps return their second operand when either is NaN), and the per-axis early
// exit replaced by one test at the end (t0 only grows and t1 only shrinks). The zero-masked
// forms with every lane set: GCC 12 warns of an uninitialised source in the unmasked ones.
__attribute__((target("avx512f,avx512dq,avx512bw,avx512vl"))) inline __mmask16 slabsAvx512(
    __mmask16 alive, const __m512 (&e)[3], const __m512 (&lo)[3], const __m512 (&hi)[3],
    const Eigen::Vector3f& o) {
  const __m512 zero = _mm512_setzero_ps();
  __m512 t0 = zero;
  __m512 t1 = _mm512_set1_ps(1.0f);
  for (int a = 0; a < 3; ++a) {
    const __m512 oa = _mm512_set1_ps(o[a]);
    const __m512 d = _mm512_sub_ps(e[a], oa);
    const __mmask16 flat = _mm512_cmp_ps_mask(d, zero, _CMP_EQ_OQ);
    // A lane that does not move along this axis passes it when o lies in [lo, hi).
    const __mmask16 outside = static_cast<__mmask16>(_mm512_cmp_ps_mask(oa, lo[a], _CMP_LT_OQ) |
                                                     _mm512_cmp_ps_mask(oa, hi[a], _CMP_GE_OQ));
    alive &= static_cast<__mmask16>(~(flat & outside));
    const __mmask16 moving = static_cast<__mmask16>(~flat);
    const __m512 inv = _mm512_div_ps(_mm512_set1_ps(1.0f), d);
    const __m512 ta = _mm512_mul_ps(_mm512_sub_ps(lo[a], oa), inv);
    const __m512 tb = _mm512_mul_ps(_mm512_sub_ps(hi[a], oa), inv);
    const __m512 low = _mm512_maskz_min_ps(0xFFFF, tb, ta);   // ta > tb ? tb : ta
    const __m512 high = _mm512_maskz_max_ps(0xFFFF, ta, tb);  // ta > tb ? ta : tb
    t0 = _mm512_mask_max_ps(t0, moving, low, t0);             // t0 < low ? low : t0
    t1 = _mm512_mask_min_ps(t1, moving, high, t1);            // high < t1 ? high : t1
  }
  return static_cast<__mmask16>(alive & _mm512_cmp_ps_mask(t0, t1, _CMP_LT_OQ));
}

// tileRaysCrossingBox: one pixel of the tile per lane, one box for all.
__attribute__((target("avx512f,avx512dq,avx512bw,avx512vl"))) std::uint32_t tileAvx512(
    const ImageRays& r, int u0, int v0, std::uint32_t lanes, float zcut, const Eigen::Vector3f& o,
    const Eigen::Vector3f& lo, const Eigen::Vector3f& hi) {
  const std::size_t p0 = static_cast<std::size_t>(v0) * r.width + u0;
  const std::size_t w = static_cast<std::size_t>(r.width);
  __m512 depth = _mm512_castps128_ps512(_mm_loadu_ps(r.depth + p0));
  depth = _mm512_insertf32x4(depth, _mm_loadu_ps(r.depth + p0 + w), 1);
  depth = _mm512_insertf32x4(depth, _mm_loadu_ps(r.depth + p0 + 2 * w), 2);
  depth = _mm512_insertf32x4(depth, _mm_loadu_ps(r.depth + p0 + 3 * w), 3);
  const __mmask16 near = _mm512_mask_cmp_ps_mask(static_cast<__mmask16>(lanes), depth,
                                                 _mm512_set1_ps(zcut), _CMP_GE_OQ);
  if (near == 0) return 0;
  const __m128i* ray = reinterpret_cast<const __m128i*>(r.ray + p0);
  __m512i index = _mm512_castsi128_si512(_mm_loadu_si128(ray));
  index = _mm512_inserti32x4(index,
                             _mm_loadu_si128(reinterpret_cast<const __m128i*>(r.ray + p0 + w)), 1);
  index = _mm512_inserti32x4(
      index, _mm_loadu_si128(reinterpret_cast<const __m128i*>(r.ray + p0 + 2 * w)), 2);
  index = _mm512_inserti32x4(
      index, _mm_loadu_si128(reinterpret_cast<const __m128i*>(r.ray + p0 + 3 * w)), 3);
  const __m512 zero = _mm512_setzero_ps();
  const __m512 e[3] = {_mm512_mask_i32gather_ps(zero, near, index, r.x, 4),
                       _mm512_mask_i32gather_ps(zero, near, index, r.y, 4),
                       _mm512_mask_i32gather_ps(zero, near, index, r.z, 4)};
  const __m512 box_lo[3] = {_mm512_set1_ps(lo.x()), _mm512_set1_ps(lo.y()), _mm512_set1_ps(lo.z())};
  const __m512 box_hi[3] = {_mm512_set1_ps(hi.x()), _mm512_set1_ps(hi.y()), _mm512_set1_ps(hi.z())};
  return slabsAvx512(near, e, box_lo, box_hi, o);
}

// pixelRaysCrossingBoxes: one box and its pixel per lane.
__attribute__((target("avx512f,avx512dq,avx512bw,avx512vl"))) std::uint32_t boxesAvx512(
    const ImageRays& r, std::uint32_t pixel_count, const BoxRays& b, int n, float size,
    const Eigen::Vector3f& o) {
  const __mmask16 lanes = static_cast<__mmask16>(n >= 16 ? 0xFFFFu : (1u << n) - 1u);
  const __m512i pixel = _mm512_maskz_loadu_epi32(lanes, b.pixel);
  const __mmask16 valid = _mm512_mask_cmplt_epu32_mask(
      lanes, pixel, _mm512_set1_epi32(static_cast<std::int32_t>(pixel_count)));
  if (valid == 0) return 0;
  const __m512 zero = _mm512_setzero_ps();
  const __m512 depth = _mm512_mask_i32gather_ps(zero, valid, pixel, r.depth, 4);
  const __mmask16 near =
      _mm512_mask_cmp_ps_mask(valid, depth, _mm512_maskz_loadu_ps(lanes, b.zcut), _CMP_GE_OQ);
  if (near == 0) return 0;
  const __m512i index = _mm512_mask_i32gather_epi32(_mm512_setzero_si512(), near, pixel, r.ray, 4);
  const __m512 e[3] = {_mm512_mask_i32gather_ps(zero, near, index, r.x, 4),
                       _mm512_mask_i32gather_ps(zero, near, index, r.y, 4),
                       _mm512_mask_i32gather_ps(zero, near, index, r.z, 4)};
  const __m512 box_lo[3] = {_mm512_maskz_loadu_ps(lanes, b.lo_x),
                            _mm512_maskz_loadu_ps(lanes, b.lo_y),
                            _mm512_maskz_loadu_ps(lanes, b.lo_z)};
  const __m512 edge = _mm512_set1_ps(size);
  const __m512 box_hi[3] = {_mm512_add_ps(box_lo[0], edge), _mm512_add_ps(box_lo[1], edge),
                            _mm512_add_ps(box_lo[2], edge)};
  return slabsAvx512(near, e, box_lo, box_hi, o);
}

__attribute__((target("avx512f,avx512dq,avx512bw,avx512vl"))) std::uint32_t blockAvx512(
    const float* values, int stride, int u0, int v0, float cut) {
  const float* row = values + static_cast<std::size_t>(v0) * stride + u0;
  const std::size_t w = static_cast<std::size_t>(stride);
  __m512 v = _mm512_castps128_ps512(_mm_loadu_ps(row));
  v = _mm512_insertf32x4(v, _mm_loadu_ps(row + w), 1);
  v = _mm512_insertf32x4(v, _mm_loadu_ps(row + 2 * w), 2);
  v = _mm512_insertf32x4(v, _mm_loadu_ps(row + 3 * w), 3);
  return _mm512_cmp_ps_mask(v, _mm512_set1_ps(cut), _CMP_GE_OQ);
}

__attribute__((target("avx512f,avx512dq,avx512bw,avx512vl"))) bool rectAvx512(
    const float* values, int stride, int u0, int v0, int cols, int rows, float cut,
    std::uint16_t* masks) {
  const __mmask16 in = static_cast<__mmask16>((1u << cols) - 1u);
  const __m512 c = _mm512_set1_ps(cut);
  const float* row = values + static_cast<std::size_t>(v0) * stride + u0;
  __mmask16 any = 0;
  for (int r = 0; r < rows; ++r, row += stride) {
    const __mmask16 m = _mm512_mask_cmp_ps_mask(in, _mm512_maskz_loadu_ps(in, row), c, _CMP_GE_OQ);
    masks[r] = static_cast<std::uint16_t>(m);
    any |= m;
  }
  return any != 0;
}

// Per tile row: the column maxima of 16 columns at a time over the tile's pixel rows (the
// columns past the image loaded as -1), the four tiles of those columns reduced within their
// 128-bit lanes (pairs, then quads), and their four maxima reduced for the coarse tile. With no
// NaN among the depths, max is exact and its order does not matter.
__attribute__((target("avx512f,avx512dq,avx512bw,avx512vl"))) void tileMaximaAvx512(
    const float* depth, int width, int height, int tv0, int tv1, float* tiles, float* coarse) {
  const int tiles_w = (width + 3) >> 2;
  const int coarse_w = (tiles_w + 3) >> 2;
  const __m512 none = _mm512_set1_ps(-1.0f);
  for (int cu = 0; cu < coarse_w; ++cu) coarse[cu] = -1.0f;
  for (int tv = tv0; tv < tv1; ++tv) {
    const int v_begin = tv << 2, v_end = std::min(height, v_begin + 4);
    float* row = tiles + static_cast<std::size_t>(tv) * tiles_w;
    for (int cu = 0; cu < coarse_w; ++cu) {
      const int u = cu << 4;
      const int left = width - u;  // columns of this coarse tile inside the image
      const __mmask16 cols =
          left >= 16 ? static_cast<__mmask16>(0xFFFF) : static_cast<__mmask16>((1u << left) - 1u);
      __m512 m = none;
      for (int v = v_begin; v < v_end; ++v) {
        const __m512 d =
            _mm512_mask_loadu_ps(none, cols, depth + static_cast<std::size_t>(v) * width + u);
        m = _mm512_maskz_max_ps(0xFFFF, d, m);
      }
      __m512 t = _mm512_maskz_max_ps(0xFFFF, m, _mm512_maskz_permute_ps(0xFFFF, m, 0xB1));
      t = _mm512_maskz_max_ps(0xFFFF, t, _mm512_maskz_permute_ps(0xFFFF, t, 0x4E));
      const int n_tiles = std::min(4, tiles_w - (cu << 2));
      const __m128 four = _mm512_maskz_extractf32x4_ps(0xF, _mm512_maskz_compress_ps(0x1111, t), 0);
      _mm_mask_storeu_ps(row + (cu << 2), static_cast<__mmask8>((1u << n_tiles) - 1u), four);
      __m128 c = _mm_max_ps(four, _mm_shuffle_ps(four, four, 0xB1));
      c = _mm_max_ps(c, _mm_shuffle_ps(c, c, 0x4E));
      coarse[cu] = std::max(coarse[cu], _mm_cvtss_f32(c));
    }
  }
}

__attribute__((target("avx512f,avx512dq,avx512bw,avx512vl"))) void fillAvx512(float* out,
                                                                              std::size_t n,
                                                                              float value) {
  const __m512 v = _mm512_set1_ps(value);
  std::size_t i = 0;
  for (; i + 16 <= n; i += 16) _mm512_storeu_ps(out + i, v);
  if (i < n) _mm512_mask_storeu_ps(out + i, static_cast<__mmask16>((1u << (n - i)) - 1u), v);
}

#endif  // DANGERMAP_X86

}  // namespace

std::uint32_t blockAtLeastReference(const float* values, int stride, int u0, int v0,
                                    float cut) noexcept {
  std::uint32_t out = 0;
  for (int lane = 0; lane < 16; ++lane) {
    const float v = values[static_cast<std::size_t>(v0 + (lane >> 2)) * stride + u0 + (lane & 3)];
    if (v >= cut) out |= 1u << lane;
  }
  return out;
}

bool rectAtLeastReference(const float* values, int stride, int u0, int v0, int cols, int rows,
                          float cut, std::uint16_t* masks) noexcept {
  bool any = false;
  for (int r = 0; r < rows; ++r) {
    std::uint16_t m = 0;
    for (int c = 0; c < cols; ++c) {
      if (values[static_cast<std::size_t>(v0 + r) * stride + u0 + c] >= cut) {
        m = static_cast<std::uint16_t>(m | (1u << c));
      }
    }
    masks[r] = m;
    any = any || m != 0;
  }
  return any;
}

bool rectAtLeast(const float* values, int stride, int u0, int v0, int cols, int rows, float cut,
                 std::uint16_t* masks) noexcept {
  if (cols <= 0 || rows <= 0) return false;  // an empty rectangle (outside the contract)
  cols = std::min(cols, 16);
  rows = std::min(rows, 16);
#ifdef DANGERMAP_X86
  if (detail::haveAvx512()) return rectAvx512(values, stride, u0, v0, cols, rows, cut, masks);
#endif
  return rectAtLeastReference(values, stride, u0, v0, cols, rows, cut, masks);
}

std::uint32_t blockAtLeast(const float* values, int stride, int u0, int v0, float cut) noexcept {
#ifdef DANGERMAP_X86
  if (detail::haveAvx512()) return blockAvx512(values, stride, u0, v0, cut);
#endif
  return blockAtLeastReference(values, stride, u0, v0, cut);
}

std::uint32_t tileRaysCrossingBoxReference(const ImageRays& r, int u0, int v0, std::uint32_t lanes,
                                           float zcut, const Eigen::Vector3f& o,
                                           const Eigen::Vector3f& lo,
                                           const Eigen::Vector3f& hi) noexcept {
  std::uint32_t out = 0;
  for (int lane = 0; lane < 16; ++lane) {
    if (!((lanes >> lane) & 1u)) continue;
    const std::size_t p = static_cast<std::size_t>(v0 + (lane >> 2)) * r.width + u0 + (lane & 3);
    if (!(r.depth[p] >= zcut)) continue;
    const std::uint32_t i = r.ray[p];
    if (segmentCrossesBox(o, Eigen::Vector3f(r.x[i], r.y[i], r.z[i]), lo, hi)) out |= 1u << lane;
  }
  return out;
}

std::uint32_t tileRaysCrossingBox(const ImageRays& rays, int u0, int v0, std::uint32_t lanes,
                                  float zcut, const Eigen::Vector3f& o, const Eigen::Vector3f& lo,
                                  const Eigen::Vector3f& hi) noexcept {
#ifdef DANGERMAP_X86
  if (detail::haveAvx512()) return tileAvx512(rays, u0, v0, lanes & 0xFFFFu, zcut, o, lo, hi);
#endif
  return tileRaysCrossingBoxReference(rays, u0, v0, lanes, zcut, o, lo, hi);
}

std::uint32_t pixelRaysCrossingBoxesReference(const ImageRays& r, std::uint32_t pixel_count,
                                              const BoxRays& b, int n, float size,
                                              const Eigen::Vector3f& o) noexcept {
  std::uint32_t out = 0;
  for (int i = 0; i < std::min(n, 16); ++i) {
    const std::uint32_t p = b.pixel[i];
    if (p >= pixel_count || !(r.depth[p] >= b.zcut[i])) continue;
    const std::uint32_t ray = r.ray[p];
    const Eigen::Vector3f lo(b.lo_x[i], b.lo_y[i], b.lo_z[i]);
    const Eigen::Vector3f hi = lo + Eigen::Vector3f::Constant(size);
    if (segmentCrossesBox(o, Eigen::Vector3f(r.x[ray], r.y[ray], r.z[ray]), lo, hi)) {
      out |= 1u << i;
    }
  }
  return out;
}

std::uint32_t pixelRaysCrossingBoxes(const ImageRays& rays, std::uint32_t pixel_count,
                                     const BoxRays& boxes, int n, float size,
                                     const Eigen::Vector3f& o) noexcept {
  if (n <= 0) return 0;
#ifdef DANGERMAP_X86
  if (detail::haveAvx512()) return boxesAvx512(rays, pixel_count, boxes, n, size, o);
#endif
  return pixelRaysCrossingBoxesReference(rays, pixel_count, boxes, n, size, o);
}

void tileMaximaReference(const float* depth, int width, int height, int tv0, int tv1, float* tiles,
                         float* coarse) noexcept {
  const int tiles_w = (width + 3) >> 2;
  const int coarse_w = (tiles_w + 3) >> 2;
  for (int cu = 0; cu < coarse_w; ++cu) coarse[cu] = -1.0f;
  for (int tv = tv0; tv < tv1; ++tv) {
    for (int tu = 0; tu < tiles_w; ++tu) {
      float m = -1.0f;
      for (int v = tv << 2; v < std::min(height, (tv << 2) + 4); ++v) {
        for (int u = tu << 2; u < std::min(width, (tu << 2) + 4); ++u) {
          const float d = depth[static_cast<std::size_t>(v) * width + u];
          m = d > m ? d : m;
        }
      }
      tiles[static_cast<std::size_t>(tv) * tiles_w + tu] = m;
      coarse[tu >> 2] = m > coarse[tu >> 2] ? m : coarse[tu >> 2];
    }
  }
}

void tileMaxima(const float* depth, int width, int height, int tv0, int tv1, float* tiles,
                float* coarse) noexcept {
#ifdef DANGERMAP_X86
  if (detail::haveAvx512()) {
    tileMaximaAvx512(depth, width, height, tv0, tv1, tiles, coarse);
    return;
  }
#endif
  tileMaximaReference(depth, width, height, tv0, tv1, tiles, coarse);
}

void fillFloats(float* out, std::size_t n, float value) noexcept {
#ifdef DANGERMAP_X86
  if (detail::haveAvx512()) {
    fillAvx512(out, n, value);
    return;
  }
#endif
  std::fill(out, out + n, value);
}

}  // namespace dangermap::kernels
