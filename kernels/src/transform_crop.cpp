#include "dangermap/kernels/transform_crop.hpp"

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <cstdint>
#include <limits>

#include "compaction_table.hpp"
#include "cpu_features.hpp"

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define DANGERMAP_X86 1
#endif

namespace dangermap::kernels {
namespace {

// Everything the classification needs, in float, precomputed once per call so that the
// scalar reference and the SIMD path read the very same constants.
struct CropConstants {
  float r[3][3];  // rotation, r[row][col]
  float t[3];
  float center[3];
  bool use_sphere;
  float radius2;
  bool use_box;
  float box_min[3];
  float box_max[3];
  float min_range2;
  float max_range2;
};

CropConstants makeConstants(const Eigen::Isometry3f& T, const CropParams& p) {
  CropConstants k{};
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) k.r[i][j] = T.linear()(i, j);
    k.t[i] = T.translation()(i);
    k.center[i] = p.center_base(i);
    k.box_min[i] = p.box_min(i);
    k.box_max[i] = p.box_max(i);
  }
  k.use_sphere = p.radius_m > 0.0f;
  k.radius2 = p.radius_m * p.radius_m;
  k.use_box = p.use_box;
  // A negative lower limit means no lower limit; a negative upper limit keeps nothing.
  k.min_range2 = p.min_range_m > 0.0f ? p.min_range_m * p.min_range_m : 0.0f;
  k.max_range2 = p.max_range_m >= 0.0f ? p.max_range_m * p.max_range_m : -1.0f;
  return k;
}

enum class Verdict : std::uint8_t { kKept, kNonFinite, kOutOfRange, kMasked, kCropped };

// One point, scalar. The association of every sum is fixed and shared with the SIMD path:
// the transform is R·p + t summed as r0·x + (r1·y + (r2·z + t)), which is how PCL's
// transformPoint (SSE2) associates it, so that a CropBox with the same pose agrees bit for
// bit. No FMA is used anywhere (the AVX2 target does not enable it).
inline Verdict classify(const CropConstants& k, float x, float y, float z, bool dropped,
                        float q[3]) {
  if (!std::isfinite(x) || !std::isfinite(y) || !std::isfinite(z)) return Verdict::kNonFinite;
  const float range2 = (x * x + y * y) + z * z;
  if (!(range2 >= k.min_range2 && range2 <= k.max_range2)) return Verdict::kOutOfRange;
  if (dropped) return Verdict::kMasked;
  for (int i = 0; i < 3; ++i) q[i] = k.r[i][0] * x + (k.r[i][1] * y + (k.r[i][2] * z + k.t[i]));
  if (k.use_sphere) {
    const float dx = q[0] - k.center[0];
    const float dy = q[1] - k.center[1];
    const float dz = q[2] - k.center[2];
    if (!((dx * dx + dy * dy) + dz * dz <= k.radius2)) return Verdict::kCropped;
  }
  if (k.use_box) {
    for (int i = 0; i < 3; ++i) {
      if (!(q[i] >= k.box_min[i] && q[i] <= k.box_max[i])) return Verdict::kCropped;
    }
  }
  return Verdict::kKept;
}

inline void count(Verdict v, CropStats& s) {
  switch (v) {
    case Verdict::kKept:
      ++s.kept;
      break;
    case Verdict::kNonFinite:
      ++s.non_finite;
      break;
    case Verdict::kOutOfRange:
      ++s.out_of_range;
      break;
    case Verdict::kMasked:
      ++s.masked;
      break;
    case Verdict::kCropped:
      ++s.cropped;
      break;
  }
}

// Points per block: the block's survivors are compacted into stack buffers and then
// appended to the output vectors, which avoids zero-filling the output.
constexpr std::size_t kBlock = 1024;

// One spare vector (16 lanes) past the block: the SIMD kernels store whole vectors.
struct BlockBuffers {
  float x[kBlock + 16];
  float y[kBlock + 16];
  float z[kBlock + 16];
  std::uint32_t index[kBlock + 16];
};

// Scalar block kernel: the generic fallback and the tail of the SIMD kernel. Survivors are
// written to buf from position `kept` on; returns the new survivor count.
// `drop` (null: none) is the drop mask of these n points.
std::size_t cropBlockScalar(const CropConstants& k, const float* x, const float* y, const float* z,
                            const std::uint8_t* drop, std::size_t n, std::uint32_t first_index,
                            BlockBuffers& buf, std::size_t kept, CropStats& stats) {
  for (std::size_t i = 0; i < n; ++i) {
    float q[3];
    const Verdict v = classify(k, x[i], y[i], z[i], drop != nullptr && drop[i] != 0, q);
    count(v, stats);
    if (v == Verdict::kKept) {
      buf.x[kept] = q[0];
      buf.y[kept] = q[1];
      buf.z[kept] = q[2];
      buf.index[kept] = first_index + static_cast<std::uint32_t>(i);
      ++kept;
    }
  }
  return kept;
}

// The verdicts of one vector's lanes, as classify() gives them, from the lane masks of its
// tests (`lanes`: the vector's lanes, `dropped`: 0 without a drop mask): the non-finite,
// out-of-range, masked and cropped lanes are counted and the kept ones returned. Shared by
// the SIMD kernels of every width.
struct LaneCounts {
  std::size_t non_finite = 0;
  std::size_t out_of_range = 0;
  std::size_t masked = 0;
  std::size_t cropped = 0;
};

inline unsigned keptLanes(unsigned lanes, unsigned finite, unsigned in_range, unsigned dropped,
                          unsigned inside, LaneCounts& c) {
  unsigned pass = finite & in_range;
  c.non_finite += static_cast<std::size_t>(__builtin_popcount(~finite & lanes));
  c.out_of_range += static_cast<std::size_t>(__builtin_popcount(finite & ~in_range & lanes));
  c.masked += static_cast<std::size_t>(__builtin_popcount(pass & dropped));
  pass &= ~dropped;
  c.cropped += static_cast<std::size_t>(__builtin_popcount(pass & ~inside & lanes));
  return pass & inside;
}

inline void addCounts(const LaneCounts& c, std::size_t kept, CropStats& stats) {
  stats.kept += kept;
  stats.non_finite += c.non_finite;
  stats.out_of_range += c.out_of_range;
  stats.masked += c.masked;
  stats.cropped += c.cropped;
}

#ifdef DANGERMAP_X86

using detail::kPermute;

__attribute__((target("avx2"))) std::size_t cropBlockAvx2(const CropConstants& k, const float* x,
                                                          const float* y, const float* z,
                                                          const std::uint8_t* drop, std::size_t n,
                                                          std::uint32_t first_index,
                                                          BlockBuffers& buf, CropStats& stats) {
  const __m256 abs_mask = _mm256_castsi256_ps(_mm256_set1_epi32(0x7FFFFFFF));
  const __m256 flt_max = _mm256_set1_ps(FLT_MAX);
  const __m256 min_range2 = _mm256_set1_ps(k.min_range2);
  const __m256 max_range2 = _mm256_set1_ps(k.max_range2);
  __m256 r[3][3];
  __m256 t[3];
  __m256 c[3];
  __m256 bmin[3];
  __m256 bmax[3];
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) r[i][j] = _mm256_set1_ps(k.r[i][j]);
    t[i] = _mm256_set1_ps(k.t[i]);
    c[i] = _mm256_set1_ps(k.center[i]);
    bmin[i] = _mm256_set1_ps(k.box_min[i]);
    bmax[i] = _mm256_set1_ps(k.box_max[i]);
  }
  const __m256 radius2 = _mm256_set1_ps(k.radius2);
  const __m256 all = _mm256_castsi256_ps(_mm256_set1_epi32(-1));
  const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);

  std::size_t kept = 0;
  LaneCounts counts;
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m256 px = _mm256_loadu_ps(x + i);
    const __m256 py = _mm256_loadu_ps(y + i);
    const __m256 pz = _mm256_loadu_ps(z + i);
    // |v| <= FLT_MAX is false for NaN and inf (ordered compare).
    const __m256 finite = _mm256_and_ps(
        _mm256_and_ps(_mm256_cmp_ps(_mm256_and_ps(px, abs_mask), flt_max, _CMP_LE_OQ),
                      _mm256_cmp_ps(_mm256_and_ps(py, abs_mask), flt_max, _CMP_LE_OQ)),
        _mm256_cmp_ps(_mm256_and_ps(pz, abs_mask), flt_max, _CMP_LE_OQ));
    const unsigned finite_bits = static_cast<unsigned>(_mm256_movemask_ps(finite));
    if (finite_bits == 0) {  // eight invalid pixels (depth images hold them in runs)
      counts.non_finite += 8;
      continue;
    }
    const __m256 range2 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(px, px), _mm256_mul_ps(py, py)),
                                        _mm256_mul_ps(pz, pz));
    const __m256 in_range = _mm256_and_ps(_mm256_cmp_ps(range2, min_range2, _CMP_GE_OQ),
                                          _mm256_cmp_ps(range2, max_range2, _CMP_LE_OQ));
    __m256 q[3];
    for (int a = 0; a < 3; ++a) {
      q[a] = _mm256_add_ps(_mm256_mul_ps(r[a][0], px),
                           _mm256_add_ps(_mm256_mul_ps(r[a][1], py),
                                         _mm256_add_ps(_mm256_mul_ps(r[a][2], pz), t[a])));
    }
    __m256 inside = all;
    if (k.use_sphere) {
      const __m256 dx = _mm256_sub_ps(q[0], c[0]);
      const __m256 dy = _mm256_sub_ps(q[1], c[1]);
      const __m256 dz = _mm256_sub_ps(q[2], c[2]);
      const __m256 d2 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)),
                                      _mm256_mul_ps(dz, dz));
      inside = _mm256_cmp_ps(d2, radius2, _CMP_LE_OQ);
    }
    if (k.use_box) {
      for (int a = 0; a < 3; ++a) {
        inside = _mm256_and_ps(inside, _mm256_cmp_ps(q[a], bmin[a], _CMP_GE_OQ));
        inside = _mm256_and_ps(inside, _mm256_cmp_ps(q[a], bmax[a], _CMP_LE_OQ));
      }
    }
    const unsigned range_bits = static_cast<unsigned>(_mm256_movemask_ps(in_range));
    const unsigned inside_bits = static_cast<unsigned>(_mm256_movemask_ps(inside));
    unsigned drop_bits = 0;
    if (drop != nullptr) {  // eight mask bytes → one bit per lane
      const __m256i m =
          _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(drop + i)));
      drop_bits = static_cast<unsigned>(
          _mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpgt_epi32(m, _mm256_setzero_si256()))));
    }
    const unsigned keep_bits =
        keptLanes(0xFFu, finite_bits, range_bits, drop_bits, inside_bits, counts);

    const __m256i perm =
        _mm256_load_si256(reinterpret_cast<const __m256i*>(kPermute.lanes[keep_bits]));
    _mm256_storeu_ps(buf.x + kept, _mm256_permutevar8x32_ps(q[0], perm));
    _mm256_storeu_ps(buf.y + kept, _mm256_permutevar8x32_ps(q[1], perm));
    _mm256_storeu_ps(buf.z + kept, _mm256_permutevar8x32_ps(q[2], perm));
    const __m256i index = _mm256_add_epi32(
        _mm256_set1_epi32(static_cast<int>(first_index + static_cast<std::uint32_t>(i))), lane);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(buf.index + kept),
                        _mm256_permutevar8x32_epi32(index, perm));
    kept += static_cast<std::size_t>(__builtin_popcount(keep_bits));
  }
  addCounts(counts, kept, stats);
  return cropBlockScalar(k, x + i, y + i, z + i, drop != nullptr ? drop + i : nullptr, n - i,
                         first_index + static_cast<std::uint32_t>(i), buf, kept, stats);
}

// The AVX2 kernel's arithmetic, 16 lanes at a time: the same operations in the same
// association (no FMA: the kernels build with -ffp-contract=off, so the separate product and
// sum intrinsics stay separate), with the survivors compressed by mask instead of a
// permutation table.
__attribute__((target("avx512f,avx512dq,avx512bw,avx512vl"))) std::size_t cropBlockAvx512(
    const CropConstants& k, const float* x, const float* y, const float* z,
    const std::uint8_t* drop, std::size_t n, std::uint32_t first_index, BlockBuffers& buf,
    CropStats& stats) {
  const __m512 abs_mask = _mm512_castsi512_ps(_mm512_set1_epi32(0x7FFFFFFF));
  const __m512 flt_max = _mm512_set1_ps(FLT_MAX);
  const __m512 min_range2 = _mm512_set1_ps(k.min_range2);
  const __m512 max_range2 = _mm512_set1_ps(k.max_range2);
  __m512 r[3][3];
  __m512 t[3];
  __m512 c[3];
  __m512 bmin[3];
  __m512 bmax[3];
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) r[i][j] = _mm512_set1_ps(k.r[i][j]);
    t[i] = _mm512_set1_ps(k.t[i]);
    c[i] = _mm512_set1_ps(k.center[i]);
    bmin[i] = _mm512_set1_ps(k.box_min[i]);
    bmax[i] = _mm512_set1_ps(k.box_max[i]);
  }
  const __m512 radius2 = _mm512_set1_ps(k.radius2);
  const __m512i lane = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);

  std::size_t kept = 0;
  LaneCounts counts;
  std::size_t i = 0;
  for (; i + 16 <= n; i += 16) {
    // z first: sixteen pixels without a finite z (depth images hold invalid pixels in runs)
    // are dropped without loading their x and y.
    // |v| <= FLT_MAX is false for NaN and inf (ordered compare).
    const __m512 pz = _mm512_loadu_ps(z + i);
    const __mmask16 finite_z = _mm512_cmp_ps_mask(_mm512_and_ps(pz, abs_mask), flt_max, _CMP_LE_OQ);
    if (finite_z == 0) {
      counts.non_finite += 16;
      continue;
    }
    const __m512 px = _mm512_loadu_ps(x + i);
    const __m512 py = _mm512_loadu_ps(y + i);
    const __mmask16 finite = finite_z &
                             _mm512_cmp_ps_mask(_mm512_and_ps(px, abs_mask), flt_max, _CMP_LE_OQ) &
                             _mm512_cmp_ps_mask(_mm512_and_ps(py, abs_mask), flt_max, _CMP_LE_OQ);
    if (finite == 0) {
      counts.non_finite += 16;
      continue;
    }
    const __m512 range2 = _mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(px, px), _mm512_mul_ps(py, py)),
                                        _mm512_mul_ps(pz, pz));
    const __mmask16 in_range = _mm512_cmp_ps_mask(range2, min_range2, _CMP_GE_OQ) &
                               _mm512_cmp_ps_mask(range2, max_range2, _CMP_LE_OQ);
    __m512 q[3];
    for (int a = 0; a < 3; ++a) {
      q[a] = _mm512_add_ps(_mm512_mul_ps(r[a][0], px),
                           _mm512_add_ps(_mm512_mul_ps(r[a][1], py),
                                         _mm512_add_ps(_mm512_mul_ps(r[a][2], pz), t[a])));
    }
    __mmask16 inside = 0xFFFF;
    if (k.use_sphere) {
      const __m512 dx = _mm512_sub_ps(q[0], c[0]);
      const __m512 dy = _mm512_sub_ps(q[1], c[1]);
      const __m512 dz = _mm512_sub_ps(q[2], c[2]);
      const __m512 d2 = _mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy)),
                                      _mm512_mul_ps(dz, dz));
      inside = _mm512_cmp_ps_mask(d2, radius2, _CMP_LE_OQ);
    }
    if (k.use_box) {
      for (int a = 0; a < 3; ++a) {
        inside &= _mm512_cmp_ps_mask(q[a], bmin[a], _CMP_GE_OQ);
        inside &= _mm512_cmp_ps_mask(q[a], bmax[a], _CMP_LE_OQ);
      }
    }
    unsigned drop_bits = 0;
    if (drop != nullptr) {  // sixteen mask bytes → one bit per lane
      const __m128i m = _mm_loadu_si128(reinterpret_cast<const __m128i*>(drop + i));
      drop_bits = _mm_test_epi8_mask(m, m);
    }
    const auto keep =
        static_cast<__mmask16>(keptLanes(0xFFFFu, finite, in_range, drop_bits, inside, counts));

    _mm512_storeu_ps(buf.x + kept, _mm512_maskz_compress_ps(keep, q[0]));
    _mm512_storeu_ps(buf.y + kept, _mm512_maskz_compress_ps(keep, q[1]));
    _mm512_storeu_ps(buf.z + kept, _mm512_maskz_compress_ps(keep, q[2]));
    const __m512i index = _mm512_add_epi32(
        _mm512_set1_epi32(static_cast<int>(first_index + static_cast<std::uint32_t>(i))), lane);
    _mm512_storeu_si512(buf.index + kept, _mm512_maskz_compress_epi32(keep, index));
    kept += static_cast<std::size_t>(__builtin_popcount(keep));
  }
  addCounts(counts, kept, stats);
  return cropBlockScalar(k, x + i, y + i, z + i, drop != nullptr ? drop + i : nullptr, n - i,
                         first_index + static_cast<std::uint32_t>(i), buf, kept, stats);
}

__attribute__((target("avx512f,avx512dq,avx512bw,avx512vl"))) void computeKeysAvx512(
    const float* c, std::size_t n, double inv_resolution, std::int32_t* k) {
  const __m512d inv = _mm512_set1_pd(inv_resolution);
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m512d v = _mm512_mul_pd(inv, _mm512_maskz_cvtps_pd(0xFF, _mm256_loadu_ps(c + i)));
    // As the AVX2 kernel: NaN and out-of-range values give INT32_MIN. (The zero-masked forms
    // with every lane set: GCC 12 warns of an uninitialised source in the unmasked ones.)
    const __m512d f =
        _mm512_maskz_roundscale_pd(0xFF, v, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(k + i), _mm512_maskz_cvttpd_epi32(0xFF, f));
  }
  for (; i < n; ++i) {
    const double v = std::floor(inv_resolution * static_cast<double>(c[i]));
    k[i] = (v >= -2147483648.0 && v < 2147483648.0) ? static_cast<std::int32_t>(v)
                                                    : std::numeric_limits<std::int32_t>::min();
  }
}

__attribute__((target("avx2"))) void computeKeysAvx2(const float* c, std::size_t n,
                                                     double inv_resolution, std::int32_t* k) {
  const __m256d inv = _mm256_set1_pd(inv_resolution);
  std::size_t i = 0;
  for (; i + 4 <= n; i += 4) {
    const __m256d v = _mm256_mul_pd(inv, _mm256_cvtps_pd(_mm_loadu_ps(c + i)));
    // cvttpd2dq yields INT32_MIN for NaN and out-of-range values, as keyOf() below does.
    _mm_storeu_si128(reinterpret_cast<__m128i*>(k + i), _mm256_cvttpd_epi32(_mm256_floor_pd(v)));
  }
  for (; i < n; ++i) {
    const double v = std::floor(inv_resolution * static_cast<double>(c[i]));
    k[i] = (v >= -2147483648.0 && v < 2147483648.0) ? static_cast<std::int32_t>(v)
                                                    : std::numeric_limits<std::int32_t>::min();
  }
}

#endif  // DANGERMAP_X86

// floor(inv · c) in double; NaN and values outside the int32 range map to INT32_MIN (what
// the x86 conversion instructions return), so that the result is defined for every input.
inline std::int32_t keyOf(float c, double inv_resolution) {
  const double v = std::floor(inv_resolution * static_cast<double>(c));
  return (v >= -2147483648.0 && v < 2147483648.0) ? static_cast<std::int32_t>(v)
                                                  : std::numeric_limits<std::int32_t>::min();
}

CropStats transformCropBlocks(const PointsSoA& in, std::size_t begin, std::size_t end,
                              const Eigen::Isometry3f& T_base_cam, const CropParams& params,
                              PointsSoA& out, std::vector<std::uint32_t>* kept_index,
                              const std::uint8_t* drop, SimdLevel simd) {
  const CropConstants k = makeConstants(T_base_cam, params);
  end = std::min(end, in.size());
  begin = std::min(begin, end);
  const std::size_t n = end - begin;
  CropStats stats;
  stats.input = n;
  if (n == 0) return stats;
  // Room for the worst case, so that appending never reallocates inside the loop; growth
  // stays geometric for callers that append many frames to one output.
  const auto reserveFor = [n](auto& v) {
    if (v.capacity() < v.size() + n) v.reserve(std::max(v.size() + n, 2 * v.capacity()));
  };
  reserveFor(out.x);
  reserveFor(out.y);
  reserveFor(out.z);
  if (kept_index != nullptr) reserveFor(*kept_index);
  BlockBuffers buf;
  for (std::size_t first = begin; first < end; first += kBlock) {
    const std::size_t m = std::min(kBlock, end - first);
    const std::uint32_t first_index = static_cast<std::uint32_t>(first);
    const float* x = in.x.data() + first;
    const float* y = in.y.data() + first;
    const float* z = in.z.data() + first;
    const std::uint8_t* d = drop != nullptr ? drop + first : nullptr;
    std::size_t kept;
#ifdef DANGERMAP_X86
    if (simd == SimdLevel::kAvx512) {
      kept = cropBlockAvx512(k, x, y, z, d, m, first_index, buf, stats);
    } else if (simd == SimdLevel::kAvx2) {
      kept = cropBlockAvx2(k, x, y, z, d, m, first_index, buf, stats);
    } else {
      kept = cropBlockScalar(k, x, y, z, d, m, first_index, buf, 0, stats);
    }
#else
    (void)simd;
    kept = cropBlockScalar(k, x, y, z, d, m, first_index, buf, 0, stats);
#endif
    out.x.insert(out.x.end(), buf.x, buf.x + kept);
    out.y.insert(out.y.end(), buf.y, buf.y + kept);
    out.z.insert(out.z.end(), buf.z, buf.z + kept);
    if (kept_index != nullptr) kept_index->insert(kept_index->end(), buf.index, buf.index + kept);
  }
  return stats;
}

void computeKeysBlocks(const PointsSoA& points, double inv_resolution,
                       std::vector<std::int32_t>& kx, std::vector<std::int32_t>& ky,
                       std::vector<std::int32_t>& kz, SimdLevel simd) {
  const std::size_t n = points.size();
  kx.resize(n);
  ky.resize(n);
  kz.resize(n);
#ifdef DANGERMAP_X86
  if (simd == SimdLevel::kAvx512) {
    computeKeysAvx512(points.x.data(), n, inv_resolution, kx.data());
    computeKeysAvx512(points.y.data(), n, inv_resolution, ky.data());
    computeKeysAvx512(points.z.data(), n, inv_resolution, kz.data());
    return;
  }
  if (simd == SimdLevel::kAvx2) {
    computeKeysAvx2(points.x.data(), n, inv_resolution, kx.data());
    computeKeysAvx2(points.y.data(), n, inv_resolution, ky.data());
    computeKeysAvx2(points.z.data(), n, inv_resolution, kz.data());
    return;
  }
#else
  (void)simd;
#endif
  for (std::size_t i = 0; i < n; ++i) {
    kx[i] = keyOf(points.x[i], inv_resolution);
    ky[i] = keyOf(points.y[i], inv_resolution);
    kz[i] = keyOf(points.z[i], inv_resolution);
  }
}

}  // namespace

CropStats transformCrop(const PointsSoA& in, const Eigen::Isometry3f& T_base_cam,
                        const CropParams& params, PointsSoA& out,
                        std::vector<std::uint32_t>* kept_index, const std::uint8_t* drop) noexcept {
  return transformCropBlocks(in, 0, in.size(), T_base_cam, params, out, kept_index, drop,
                             simdLevel());
}

CropStats transformCropRange(const PointsSoA& in, std::size_t begin, std::size_t end,
                             const Eigen::Isometry3f& T_base_cam, const CropParams& params,
                             PointsSoA& out, std::vector<std::uint32_t>* kept_index,
                             const std::uint8_t* drop) noexcept {
  return transformCropBlocks(in, begin, end, T_base_cam, params, out, kept_index, drop,
                             simdLevel());
}

CropStats detail::transformCropPortable(const PointsSoA& in, const Eigen::Isometry3f& T_base_cam,
                                        const CropParams& params, PointsSoA& out,
                                        std::vector<std::uint32_t>* kept_index,
                                        const std::uint8_t* drop) noexcept {
  return transformCropBlocks(in, 0, in.size(), T_base_cam, params, out, kept_index, drop,
                             SimdLevel::kPortable);
}

CropStats transformCropReference(const PointsSoA& in, const Eigen::Isometry3f& T_base_cam,
                                 const CropParams& params, PointsSoA& out,
                                 std::vector<std::uint32_t>* kept_index,
                                 const std::uint8_t* drop) noexcept {
  const CropConstants k = makeConstants(T_base_cam, params);
  CropStats stats;
  stats.input = in.size();
  for (std::size_t i = 0; i < in.size(); ++i) {
    float q[3];
    const Verdict v = classify(k, in.x[i], in.y[i], in.z[i], drop != nullptr && drop[i] != 0, q);
    count(v, stats);
    if (v != Verdict::kKept) continue;
    out.push_back(q[0], q[1], q[2]);
    if (kept_index != nullptr) kept_index->push_back(static_cast<std::uint32_t>(i));
  }
  return stats;
}

void computeKeys(const PointsSoA& points, double inv_resolution, std::vector<std::int32_t>& kx,
                 std::vector<std::int32_t>& ky, std::vector<std::int32_t>& kz) noexcept {
  computeKeysBlocks(points, inv_resolution, kx, ky, kz, simdLevel());
}

void detail::computeKeysPortable(const PointsSoA& points, double inv_resolution,
                                 std::vector<std::int32_t>& kx, std::vector<std::int32_t>& ky,
                                 std::vector<std::int32_t>& kz) noexcept {
  computeKeysBlocks(points, inv_resolution, kx, ky, kz, SimdLevel::kPortable);
}

void computeKeysReference(const PointsSoA& points, double inv_resolution,
                          std::vector<std::int32_t>& kx, std::vector<std::int32_t>& ky,
                          std::vector<std::int32_t>& kz) noexcept {
  kx.clear();
  ky.clear();
  kz.clear();
  for (std::size_t i = 0; i < points.size(); ++i) {
    kx.push_back(keyOf(points.x[i], inv_resolution));
    ky.push_back(keyOf(points.y[i], inv_resolution));
    kz.push_back(keyOf(points.z[i], inv_resolution));
  }
}

}  // namespace dangermap::kernels
