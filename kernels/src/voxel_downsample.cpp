#include "dangermap/kernels/voxel_downsample.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <memory>
#include <tuple>
#include <vector>

#include "cpu_features.hpp"

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define DANGERMAP_X86 1
#endif

namespace dangermap::kernels {
namespace {

// Leaf indices are clamped to ±2^30 so that they always fit int32 and their differences
// fit int64 (PCL's own int conversion is undefined that far out).
constexpr float kKeyLimit = 1073741824.0f;
// Linear leaf index of a non-finite point.
constexpr std::uint32_t kInvalid = std::numeric_limits<std::uint32_t>::max();

// Leaf index of one coordinate: floor(c · inverse_leaf) in float, as pcl::VoxelGrid has it.
inline std::int32_t leafIndex(float c, float inverse_leaf) {
  const float f = std::floor(c * inverse_leaf);
  return static_cast<std::int32_t>(std::min(std::max(f, -kKeyLimit), kKeyLimit));
}

inline bool finite3(float x, float y, float z) {
  return std::isfinite(x) && std::isfinite(y) && std::isfinite(z);
}

// Buffers that are written before they are read: no zero-fill.
template <typename T>
std::unique_ptr<T[]> uninitialised(std::size_t n) {
  return std::unique_ptr<T[]>(new T[n]);
}

// Bounds of the leaf indices over the finite points.
struct LeafBounds {
  std::int32_t lo[3] = {std::numeric_limits<std::int32_t>::max(),
                        std::numeric_limits<std::int32_t>::max(),
                        std::numeric_limits<std::int32_t>::max()};
  std::int32_t hi[3] = {std::numeric_limits<std::int32_t>::min(),
                        std::numeric_limits<std::int32_t>::min(),
                        std::numeric_limits<std::int32_t>::min()};
  std::size_t finite = 0;
};

// The linear index PCL orders leaves by: x fastest, then y, then z, relative to the
// lowest leaf. Only used when the leaf count fits 32 bits.
struct LinearIndex {
  std::int32_t lo[3];
  std::uint32_t dim0;
  std::uint32_t dim01;
  std::uint32_t operator()(std::int32_t x, std::int32_t y, std::int32_t z) const {
    return static_cast<std::uint32_t>(x - lo[0]) + dim0 * static_cast<std::uint32_t>(y - lo[1]) +
           dim01 * static_cast<std::uint32_t>(z - lo[2]);
  }
};

void boundsScalar(const PointsSoA& in, std::size_t first, float inv, LeafBounds& b) {
  for (std::size_t i = first; i < in.size(); ++i) {
    if (!finite3(in.x[i], in.y[i], in.z[i])) continue;
    const std::int32_t k[3] = {leafIndex(in.x[i], inv), leafIndex(in.y[i], inv),
                               leafIndex(in.z[i], inv)};
    for (int a = 0; a < 3; ++a) {
      b.lo[a] = std::min(b.lo[a], k[a]);
      b.hi[a] = std::max(b.hi[a], k[a]);
    }
    ++b.finite;
  }
}

void linearScalar(const PointsSoA& in, std::size_t first, float inv, const LinearIndex& li,
                  std::uint32_t* lin) {
  for (std::size_t i = first; i < in.size(); ++i) {
    lin[i] = finite3(in.x[i], in.y[i], in.z[i])
                 ? li(leafIndex(in.x[i], inv), leafIndex(in.y[i], inv), leafIndex(in.z[i], inv))
                 : kInvalid;
  }
}

#ifdef DANGERMAP_X86
__attribute__((target("avx2"))) inline __m256 finiteMaskAvx2(__m256 x, __m256 y, __m256 z) {
  const __m256 abs_mask = _mm256_castsi256_ps(_mm256_set1_epi32(0x7FFFFFFF));
  const __m256 flt_max = _mm256_set1_ps(std::numeric_limits<float>::max());
  return _mm256_and_ps(
      _mm256_and_ps(_mm256_cmp_ps(_mm256_and_ps(x, abs_mask), flt_max, _CMP_LE_OQ),
                    _mm256_cmp_ps(_mm256_and_ps(y, abs_mask), flt_max, _CMP_LE_OQ)),
      _mm256_cmp_ps(_mm256_and_ps(z, abs_mask), flt_max, _CMP_LE_OQ));
}

__attribute__((target("avx2"))) inline __m256i leafIndexAvx2(__m256 p, __m256 inv) {
  const __m256 f = _mm256_floor_ps(_mm256_mul_ps(p, inv));
  return _mm256_cvttps_epi32(
      _mm256_min_ps(_mm256_max_ps(f, _mm256_set1_ps(-kKeyLimit)), _mm256_set1_ps(kKeyLimit)));
}

__attribute__((target("avx2"))) void boundsAvx2(const PointsSoA& in, float inv, LeafBounds& b) {
  const std::size_t n = in.size();
  const __m256 vinv = _mm256_set1_ps(inv);
  __m256i lo[3], hi[3];
  for (int a = 0; a < 3; ++a) {
    lo[a] = _mm256_set1_epi32(std::numeric_limits<std::int32_t>::max());
    hi[a] = _mm256_set1_epi32(std::numeric_limits<std::int32_t>::min());
  }
  const float* p[3] = {in.x.data(), in.y.data(), in.z.data()};
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m256 v[3] = {_mm256_loadu_ps(p[0] + i), _mm256_loadu_ps(p[1] + i),
                         _mm256_loadu_ps(p[2] + i)};
    const __m256i finite = _mm256_castps_si256(finiteMaskAvx2(v[0], v[1], v[2]));
    b.finite += static_cast<std::size_t>(
        __builtin_popcount(static_cast<unsigned>(_mm256_movemask_ps(_mm256_castsi256_ps(finite)))));
    for (int a = 0; a < 3; ++a) {
      const __m256i k = leafIndexAvx2(v[a], vinv);
      // Non-finite lanes keep the running bounds.
      lo[a] = _mm256_blendv_epi8(lo[a], _mm256_min_epi32(lo[a], k), finite);
      hi[a] = _mm256_blendv_epi8(hi[a], _mm256_max_epi32(hi[a], k), finite);
    }
  }
  for (int a = 0; a < 3; ++a) {
    alignas(32) std::int32_t l[8], h[8];
    _mm256_store_si256(reinterpret_cast<__m256i*>(l), lo[a]);
    _mm256_store_si256(reinterpret_cast<__m256i*>(h), hi[a]);
    for (int j = 0; j < 8; ++j) {
      b.lo[a] = std::min(b.lo[a], l[j]);
      b.hi[a] = std::max(b.hi[a], h[j]);
    }
  }
  boundsScalar(in, i, inv, b);
}

__attribute__((target("avx2"))) void linearAvx2(const PointsSoA& in, float inv,
                                                const LinearIndex& li, std::uint32_t* lin) {
  const std::size_t n = in.size();
  const __m256 vinv = _mm256_set1_ps(inv);
  const __m256i lo[3] = {_mm256_set1_epi32(li.lo[0]), _mm256_set1_epi32(li.lo[1]),
                         _mm256_set1_epi32(li.lo[2])};
  // 32-bit products wrap modulo 2^32, which is exact because every index fits 32 bits.
  const __m256i dim0 = _mm256_set1_epi32(static_cast<int>(li.dim0));
  const __m256i dim01 = _mm256_set1_epi32(static_cast<int>(li.dim01));
  const __m256i invalid = _mm256_set1_epi32(-1);
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m256 x = _mm256_loadu_ps(in.x.data() + i);
    const __m256 y = _mm256_loadu_ps(in.y.data() + i);
    const __m256 z = _mm256_loadu_ps(in.z.data() + i);
    const __m256i kx = _mm256_sub_epi32(leafIndexAvx2(x, vinv), lo[0]);
    const __m256i ky = _mm256_sub_epi32(leafIndexAvx2(y, vinv), lo[1]);
    const __m256i kz = _mm256_sub_epi32(leafIndexAvx2(z, vinv), lo[2]);
    const __m256i l = _mm256_add_epi32(
        kx, _mm256_add_epi32(_mm256_mullo_epi32(ky, dim0), _mm256_mullo_epi32(kz, dim01)));
    const __m256i finite = _mm256_castps_si256(finiteMaskAvx2(x, y, z));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(lin + i),
                        _mm256_blendv_epi8(invalid, l, finite));
  }
  linearScalar(in, i, inv, li, lin);
}
#endif

using detail::haveAvx2;

// Stable LSD radix sort of `v` on bits [shift, shift + bits), all digit histograms taken
// in one pass.
void radixSort(std::uint64_t* v, std::size_t n, int shift, int bits) {
  if (bits <= 0 || n < 2) return;
  const int passes = (bits + 11) / 12;
  const int digit = (bits + passes - 1) / passes;
  const std::size_t buckets = std::size_t{1} << digit;
  const std::uint64_t mask = buckets - 1;
  std::vector<std::size_t> offset(buckets * static_cast<std::size_t>(passes), 0);
  for (std::size_t i = 0; i < n; ++i) {
    for (int p = 0; p < passes; ++p) ++offset[p * buckets + ((v[i] >> (shift + p * digit)) & mask)];
  }
  auto tmp = uninitialised<std::uint64_t>(n);
  std::uint64_t* src = v;
  std::uint64_t* dst = tmp.get();
  for (int p = 0; p < passes; ++p) {
    std::size_t* o = offset.data() + p * buckets;
    std::size_t sum = 0;
    for (std::size_t b = 0; b < buckets; ++b) {
      const std::size_t c = o[b];
      o[b] = sum;
      sum += c;
    }
    const int s = shift + p * digit;
    for (std::size_t i = 0; i < n; ++i) dst[o[(src[i] >> s) & mask]++] = src[i];
    std::swap(src, dst);
  }
  if (src != v) std::copy(src, src + n, v);
}

// Per-leaf sums in double, accumulated in input order (so that the fast path and the
// reference agree exactly).
struct LeafSum {
  double x = 0.0, y = 0.0, z = 0.0;
  std::uint32_t count = 0;

  void add(float px, float py, float pz) {
    x += px;
    y += py;
    z += pz;
    ++count;
  }
};

void emit(const LeafSum& s, PointsSoA& out) {
  const double inv = 1.0 / s.count;
  out.push_back(static_cast<float>(s.x * inv), static_cast<float>(s.y * inv),
                static_cast<float>(s.z * inv));
}

// More leaves than 32 bits can number (points spread over up to ±2^30 leaves per axis):
// a comparison sort of the leaf index tuples.
void downsampleHuge(const PointsSoA& in, float inv, std::uint32_t min_points, PointsSoA& out) {
  std::vector<std::tuple<std::int32_t, std::int32_t, std::int32_t, std::uint32_t>> leaves;
  for (std::size_t i = 0; i < in.size(); ++i) {
    if (!finite3(in.x[i], in.y[i], in.z[i])) continue;
    leaves.emplace_back(leafIndex(in.z[i], inv), leafIndex(in.y[i], inv), leafIndex(in.x[i], inv),
                        static_cast<std::uint32_t>(i));
  }
  std::sort(leaves.begin(), leaves.end());  // the index breaks ties: input order per leaf
  for (std::size_t first = 0; first < leaves.size();) {
    std::size_t last = first + 1;
    const auto same = [&](std::size_t j) {
      return std::get<0>(leaves[j]) == std::get<0>(leaves[first]) &&
             std::get<1>(leaves[j]) == std::get<1>(leaves[first]) &&
             std::get<2>(leaves[j]) == std::get<2>(leaves[first]);
    };
    while (last < leaves.size() && same(last)) ++last;
    if (last - first >= min_points) {
      LeafSum acc;
      for (std::size_t j = first; j < last; ++j) {
        const std::uint32_t i = std::get<3>(leaves[j]);
        acc.add(in.x[i], in.y[i], in.z[i]);
      }
      emit(acc, out);
    }
    first = last;
  }
}

void downsample(const PointsSoA& in, const VoxelDownsampleParams& params, bool simd,
                PointsSoA& out) {
  out.clear();
  const float inv = 1.0f / params.leaf_m;
  const std::uint32_t min_points = std::max(params.min_points_per_voxel, 1u);
  const std::size_t n = in.size();
  LeafBounds b;
#ifdef DANGERMAP_X86
  if (simd) {
    boundsAvx2(in, inv, b);
  } else {
    boundsScalar(in, 0, inv, b);
  }
#else
  boundsScalar(in, 0, inv, b);
#endif
  if (b.finite == 0) return;
  std::uint64_t dim[3];
  for (int a = 0; a < 3; ++a) {
    dim[a] = static_cast<std::uint64_t>(static_cast<std::int64_t>(b.hi[a]) - b.lo[a]) + 1;
  }
  const double cells_d =
      static_cast<double>(dim[0]) * static_cast<double>(dim[1]) * static_cast<double>(dim[2]);
  if (!(cells_d < 4294967295.0)) {  // kInvalid must stay free
    downsampleHuge(in, inv, min_points, out);
    return;
  }
  const std::uint64_t cells = dim[0] * dim[1] * dim[2];
  const LinearIndex li{{b.lo[0], b.lo[1], b.lo[2]},
                       static_cast<std::uint32_t>(dim[0]),
                       static_cast<std::uint32_t>(dim[0] * dim[1])};
  auto lin = uninitialised<std::uint32_t>(n);
#ifdef DANGERMAP_X86
  if (simd) {
    linearAvx2(in, inv, li, lin.get());
  } else {
    linearScalar(in, 0, inv, li, lin.get());
  }
#else
  linearScalar(in, 0, inv, li, lin.get());
#endif

  // Few leaves in the bounding box: count per leaf in a dense table, number the kept leaves
  // in index order, then sum the points in input order.
  const std::uint64_t dense_limit =
      std::min<std::uint64_t>(8 * static_cast<std::uint64_t>(n) + 65536, std::uint64_t{1} << 25);
  if (cells <= dense_limit) {
    constexpr std::uint32_t kDropped = std::numeric_limits<std::uint32_t>::max();
    std::vector<std::uint32_t> slot(cells, 0);
    for (std::size_t i = 0; i < n; ++i) {
      if (lin[i] != kInvalid) ++slot[lin[i]];
    }
    std::uint32_t kept = 0;
    for (std::uint32_t& s : slot) {
      if (s == 0) continue;
      s = s >= min_points ? kept++ : kDropped;
    }
    std::vector<LeafSum> sums(kept);
    // Consecutive points tend to share a leaf: keep its running sums in registers (still
    // adding in input order) instead of through memory.
    LeafSum acc;
    std::uint32_t current = kDropped;
    const float* px = in.x.data();
    const float* py = in.y.data();
    const float* pz = in.z.data();
    for (std::size_t i = 0; i < n; ++i) {
      if (lin[i] == kInvalid) continue;
      const std::uint32_t s = slot[lin[i]];
      if (s == kDropped) continue;
      if (s != current) {
        if (current != kDropped) sums[current] = acc;
        current = s;
        acc = sums[s];
      }
      acc.add(px[i], py[i], pz[i]);
    }
    if (current != kDropped) sums[current] = acc;
    out.reserve(kept);
    for (const LeafSum& s : sums) emit(s, out);
    return;
  }

  // Otherwise sort (leaf index << 32 | point index); stable, so each leaf keeps input order.
  auto packed = uninitialised<std::uint64_t>(b.finite);
  std::size_t m = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (lin[i] != kInvalid) packed[m++] = static_cast<std::uint64_t>(lin[i]) << 32 | i;
  }
  int bits = 0;
  for (std::uint64_t v = cells - 1; v != 0; v >>= 1) ++bits;
  radixSort(packed.get(), m, 32, bits);
  // Interleaved copy of the points, so that summing a leaf gathers one cache line per point.
  auto xyz = uninitialised<float>(4 * n);
  for (std::size_t i = 0; i < n; ++i) {
    xyz[4 * i] = in.x[i];
    xyz[4 * i + 1] = in.y[i];
    xyz[4 * i + 2] = in.z[i];
  }
  for (std::size_t first = 0; first < m;) {
    const std::uint64_t leaf = packed[first] >> 32;
    std::size_t last = first + 1;
    while (last < m && packed[last] >> 32 == leaf) ++last;
    if (last - first >= min_points) {
      LeafSum acc;
      for (std::size_t j = first; j < last; ++j) {
        const float* p = &xyz[4 * (packed[j] & 0xFFFFFFFFu)];
        acc.add(p[0], p[1], p[2]);
      }
      emit(acc, out);
    }
    first = last;
  }
}

}  // namespace

void voxelDownsample(const PointsSoA& in, const VoxelDownsampleParams& params,
                     PointsSoA& out) noexcept {
  downsample(in, params, haveAvx2(), out);
}

void detail::voxelDownsamplePortable(const PointsSoA& in, const VoxelDownsampleParams& params,
                                     PointsSoA& out) noexcept {
  downsample(in, params, false, out);
}

void voxelDownsampleReference(const PointsSoA& in, const VoxelDownsampleParams& params,
                              PointsSoA& out) noexcept {
  out.clear();
  const float inv = 1.0f / params.leaf_m;
  // Keyed (z, y, x): the map's order is PCL's linear-index order.
  std::map<std::tuple<std::int32_t, std::int32_t, std::int32_t>, LeafSum> leaves;
  for (std::size_t i = 0; i < in.size(); ++i) {
    const float x = in.x[i], y = in.y[i], z = in.z[i];
    if (!finite3(x, y, z)) continue;
    leaves[{leafIndex(z, inv), leafIndex(y, inv), leafIndex(x, inv)}].add(x, y, z);
  }
  for (const auto& [key, acc] : leaves) {
    if (acc.count >= params.min_points_per_voxel) emit(acc, out);
  }
}

}  // namespace dangermap::kernels
