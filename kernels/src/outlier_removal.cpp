#include "dangermap/kernels/outlier_removal.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>
#include <utility>
#include <vector>

#include "compaction_table.hpp"
#include "cpu_features.hpp"
#include "dangermap/error.hpp"

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define DANGERMAP_X86 1
#endif

namespace dangermap::kernels {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// Tuning of the grid search, measured on Kinect-like frames (k = 20):
// the cell edge is chosen so that a point's own cell holds about this many points per
// neighbour asked for (the 3×3×3 block then holds ~10 k), ...
constexpr double kPointsPerCellPerNeighbour = 1.5;
// ... candidates are first filtered with the previous point's (k+1)-th squared distance
// times this slack, growing by kHintGrowth (at most kHintSteps times) until k + 1 pass, ...
constexpr float kHintSlack = 1.1f;
constexpr float kHintGrowth = 1.3f;
constexpr int kHintSteps = 4;
// ... and selections up to this size use insertion instead of nth_element.
constexpr std::size_t kSmallSelection = 64;

// The squared distance as FLANN's L2_Simple computes it for PCL's kd-tree: float, the
// three squares summed left to right (no FMA anywhere, so every path rounds identically).
inline float squaredDistance(float qx, float qy, float qz, float px, float py, float pz) {
  const float dx = qx - px;
  const float dy = qy - py;
  const float dz = qz - pz;
  return (dx * dx + dy * dy) + dz * dz;
}

// PCL's per-point statistic: `sorted` holds the k + 1 smallest squared distances in
// ascending order, the first being the query itself; the mean of the square roots of the
// other k, summed in double in that order and rounded to float.
inline float meanDistance(const float* sorted, int k) {
  double sum = 0.0;
  for (int j = 1; j <= k; ++j) sum += std::sqrt(static_cast<double>(sorted[j]));
  return static_cast<float>(sum / k);
}

// Sorts the k + 1 smallest values of `d` (count >= k + 1 of them) to its front.
inline void selectSmallest(std::vector<float>& d, std::size_t count, int k) {
  const auto first = d.begin();
  const auto kth = first + k + 1;
  if (count <= kSmallSelection) {
    // Insertion into a sorted prefix of at most k + 1 values: no recursion, few moves.
    float* v = d.data();
    const std::size_t need = static_cast<std::size_t>(k) + 1;
    std::size_t len = 0;
    for (std::size_t i = 0; i < count; ++i) {
      const float e = v[i];
      if (len == need) {
        if (!(e < v[len - 1])) continue;
        --len;
      }
      std::size_t j = len;
      while (j > 0 && v[j - 1] > e) {
        v[j] = v[j - 1];
        --j;
      }
      v[j] = e;
      ++len;
    }
    return;
  }
  std::nth_element(first, kth - 1, first + static_cast<std::ptrdiff_t>(count));
  std::sort(first, kth - 1);
}

// PCL's threshold (mean + mul·σ over the finite points, σ the sample standard deviation,
// squares taken in float) and the classification distance > threshold.
std::size_t classify(const std::vector<float>& distances, std::size_t valid, double stddev_mul,
                     std::vector<std::uint8_t>& keep) {
  double sum = 0.0;
  double sq_sum = 0.0;
  for (const float d : distances) {
    sum += d;
    sq_sum += static_cast<double>(d * d);
  }
  const double v = static_cast<double>(valid);
  const double mean = sum / v;
  const double variance = (sq_sum - sum * sum / v) / (v - 1.0);
  const double threshold = mean + stddev_mul * std::sqrt(variance);
  std::size_t outliers = 0;
  for (std::size_t i = 0; i < distances.size(); ++i) {
    const bool outlier = distances[i] > threshold;
    keep[i] = outlier ? 0 : 1;
    outliers += outlier ? 1 : 0;
  }
  return outliers;
}

// Finite input points; the statistic needs at least mean_k + 1 of them.
std::vector<std::uint32_t> finitePoints(const PointsSoA& in) {
  std::vector<std::uint32_t> finite;
  finite.reserve(in.size());
  for (std::size_t i = 0; i < in.size(); ++i) {
    if (std::isfinite(in.x[i]) && std::isfinite(in.y[i]) && std::isfinite(in.z[i])) {
      finite.push_back(static_cast<std::uint32_t>(i));
    }
  }
  return finite;
}

void checkParams(const OutlierRemovalParams& params) {
  if (params.mean_k < 1)
    throw makeError("statisticalOutlierMask: mean_k must be >= 1, got ", params.mean_k);
}

// ---------------------------------------------------------------------------------------
// Uniform grid of the finite points, sorted by cell (linear key x fastest, then y, z).

struct CellGrid {
  double origin[3] = {0.0, 0.0, 0.0};
  double cell_m = 1.0;
  double inv_cell = 1.0;
  std::int64_t dim[3] = {1, 1, 1};
  std::vector<std::uint64_t> keys;     // sorted linear keys of the occupied cells
  std::vector<std::uint32_t> start;    // keys.size() + 1 offsets into the sorted points
  std::vector<float> x, y, z;          // points sorted by cell, padded with 8 NaN
  std::vector<std::uint32_t> source;   // input index of each sorted point
  std::vector<std::int32_t> cell_xyz;  // 3 cell coordinates per occupied cell
  // rows[y + dim1·z] = first occupied cell of row (y, z) in `keys`, when the table is small
  // enough; otherwise empty and rows are found by binary search.
  std::vector<std::uint32_t> rows;

  // The occupied cells [first, last) of row (y, z) with x in [x0, x1].
  std::pair<std::size_t, std::size_t> rowCells(std::int64_t y, std::int64_t z, std::int64_t x0,
                                               std::int64_t x1) const {
    auto first = keys.begin();
    auto last = keys.end();
    if (!rows.empty()) {
      const std::size_t r = static_cast<std::size_t>(y + dim[1] * z);
      first = keys.begin() + rows[r];
      last = keys.begin() + rows[r + 1];
      if (first == last) return {0, 0};
    }
    const auto a = std::lower_bound(first, last, linear(x0, y, z));
    const auto e = std::upper_bound(a, last, linear(x1, y, z));
    return {static_cast<std::size_t>(a - keys.begin()), static_cast<std::size_t>(e - keys.begin())};
  }

  std::uint64_t linear(std::int64_t ix, std::int64_t iy, std::int64_t iz) const {
    return static_cast<std::uint64_t>(ix + dim[0] * (iy + dim[1] * iz));
  }
  void cellOf(std::uint64_t key, std::int64_t c[3]) const {
    const std::int64_t k = static_cast<std::int64_t>(key);
    c[0] = k % dim[0];
    c[1] = (k / dim[0]) % dim[1];
    c[2] = k / (dim[0] * dim[1]);
  }
  std::size_t pointCount() const { return source.size(); }
};

void radixSortPairs(std::vector<std::uint64_t>& keys, std::vector<std::uint32_t>& values,
                    int bits) {
  constexpr int kDigit = 11;
  constexpr std::size_t kBuckets = std::size_t{1} << kDigit;
  const std::size_t n = keys.size();
  std::vector<std::uint64_t> keys_tmp(n);
  std::vector<std::uint32_t> values_tmp(n);
  std::vector<std::size_t> offset(kBuckets);
  for (int shift = 0; shift < bits; shift += kDigit) {
    std::fill(offset.begin(), offset.end(), 0);
    for (const std::uint64_t k : keys) ++offset[(k >> shift) & (kBuckets - 1)];
    std::size_t sum = 0;
    for (std::size_t& o : offset) {
      const std::size_t c = o;
      o = sum;
      sum += c;
    }
    for (std::size_t i = 0; i < n; ++i) {
      const std::size_t d = offset[(keys[i] >> shift) & (kBuckets - 1)]++;
      keys_tmp[d] = keys[i];
      values_tmp[d] = values[i];
    }
    keys.swap(keys_tmp);
    values.swap(values_tmp);
  }
}

struct Bounds {
  double lo[3];
  double hi[3];
};

Bounds boundsOf(const PointsSoA& in, const std::vector<std::uint32_t>& finite) {
  Bounds b{};
  for (int a = 0; a < 3; ++a) {
    b.lo[a] = std::numeric_limits<double>::max();
    b.hi[a] = std::numeric_limits<double>::lowest();
  }
  for (const std::uint32_t i : finite) {
    const double p[3] = {in.x[i], in.y[i], in.z[i]};
    for (int a = 0; a < 3; ++a) {
      b.lo[a] = std::min(b.lo[a], p[a]);
      b.hi[a] = std::max(b.hi[a], p[a]);
    }
  }
  return b;
}

void buildGrid(const PointsSoA& in, const std::vector<std::uint32_t>& finite, const Bounds& b,
               double cell_m, CellGrid& g) {
  g.cell_m = cell_m;
  g.inv_cell = 1.0 / cell_m;
  for (int a = 0; a < 3; ++a) {
    g.origin[a] = b.lo[a];
    g.dim[a] = static_cast<std::int64_t>(std::floor((b.hi[a] - b.lo[a]) * g.inv_cell)) + 1;
  }
  const std::size_t n = finite.size();
  std::vector<std::uint64_t> lin(n);
  std::vector<std::uint32_t> order(finite);
  for (std::size_t j = 0; j < n; ++j) {
    const std::uint32_t i = finite[j];
    // Non-negative, so truncation is floor; monotone, so never past dim - 1.
    const auto cell = [&](float c, int a) {
      return static_cast<std::int64_t>((static_cast<double>(c) - g.origin[a]) * g.inv_cell);
    };
    lin[j] = g.linear(cell(in.x[i], 0), cell(in.y[i], 1), cell(in.z[i], 2));
  }
  const std::uint64_t cells = static_cast<std::uint64_t>(g.dim[0] * g.dim[1] * g.dim[2]);
  int bits = 0;
  for (std::uint64_t v = cells; v != 0; v >>= 1) ++bits;
  radixSortPairs(lin, order, bits);

  g.keys.clear();
  g.start.clear();
  for (std::size_t j = 0; j < n; ++j) {
    if (j == 0 || lin[j] != lin[j - 1]) {
      g.keys.push_back(lin[j]);
      g.start.push_back(static_cast<std::uint32_t>(j));
    }
  }
  g.start.push_back(static_cast<std::uint32_t>(n));
  g.rows.clear();
  const std::int64_t row_count = g.dim[1] * g.dim[2];
  if (row_count <= 16 * static_cast<std::int64_t>(n) + 65536) {
    g.rows.assign(static_cast<std::size_t>(row_count) + 1, 0);
    for (const std::uint64_t key : g.keys) ++g.rows[key / static_cast<std::uint64_t>(g.dim[0]) + 1];
    for (std::size_t r = 1; r < g.rows.size(); ++r) g.rows[r] += g.rows[r - 1];
  }
  g.cell_xyz.resize(3 * g.keys.size());
  for (std::size_t ci = 0; ci < g.keys.size(); ++ci) {
    std::int64_t c[3];
    g.cellOf(g.keys[ci], c);
    for (int a = 0; a < 3; ++a) g.cell_xyz[3 * ci + a] = static_cast<std::int32_t>(c[a]);
  }
  const float nan = std::numeric_limits<float>::quiet_NaN();
  g.x.assign(n + 8, nan);
  g.y.assign(n + 8, nan);
  g.z.assign(n + 8, nan);
  for (std::size_t j = 0; j < n; ++j) {
    g.x[j] = in.x[order[j]];
    g.y[j] = in.y[order[j]];
    g.z[j] = in.z[order[j]];
  }
  g.source.swap(order);
}

// Mean number of points in a point's own cell.
double pointWeightedOccupancy(const CellGrid& g) {
  double sum = 0.0;
  for (std::size_t c = 0; c + 1 < g.start.size(); ++c) {
    const double m = g.start[c + 1] - g.start[c];
    sum += m * m;
  }
  return sum / static_cast<double>(g.pointCount());
}

// Picks the cell edge so that a point's own cell holds about kPointsPerCellPerNeighbour·(k+1)
// points (measured, then rescaled up to three times), which makes the 3×3×3 block around
// its cell certify the neighbours of most points.
void buildGridForK(const PointsSoA& in, const std::vector<std::uint32_t>& finite, int k,
                   CellGrid& g) {
  const Bounds b = boundsOf(in, finite);
  double extent_max = 0.0;
  for (int a = 0; a < 3; ++a) extent_max = std::max(extent_max, b.hi[a] - b.lo[a]);
  if (!(extent_max > 0.0)) {
    buildGrid(in, finite, b, 1.0, g);  // every point in one cell
    return;
  }
  // Keeps every axis below 2^20 cells, so linear keys stay far below 2^64.
  const double min_cell = extent_max / 1048576.0;
  double volume = 1.0;
  for (int a = 0; a < 3; ++a) volume *= std::max(b.hi[a] - b.lo[a], 1e-3 * extent_max);
  const double target = kPointsPerCellPerNeighbour * (k + 1);
  const double n = static_cast<double>(finite.size());
  double cell = std::max(std::cbrt(volume * target / n), min_cell);
  for (int attempt = 0; attempt < 4; ++attempt) {
    buildGrid(in, finite, b, cell, g);
    const double occupancy = pointWeightedOccupancy(g);
    const double ratio = target / occupancy;
    if ((ratio > 0.6 && ratio < 1.7) || attempt == 3) break;
    // Occupancy grows with the cell edge squared on surfaces, cubed in volumes.
    const double next = std::max(cell * std::clamp(std::sqrt(ratio), 0.125, 8.0), min_cell);
    if (next == cell) break;
    cell = next;
  }
}

// ---------------------------------------------------------------------------------------
// Candidate filtering: squared distances of a query to a block of candidates, keeping those
// at most `tau` (NaN padding never passes).

#ifdef DANGERMAP_X86
using detail::kPermute;  // compaction_table.hpp

__attribute__((target("avx2"))) std::size_t collectNearAvx2(const float* cx, const float* cy,
                                                            const float* cz, std::size_t m,
                                                            float qx, float qy, float qz, float tau,
                                                            float* out) {
  const __m256 vqx = _mm256_set1_ps(qx);
  const __m256 vqy = _mm256_set1_ps(qy);
  const __m256 vqz = _mm256_set1_ps(qz);
  const __m256 vtau = _mm256_set1_ps(tau);
  std::size_t count = 0;
  for (std::size_t j = 0; j < m; j += 8) {  // arrays are padded to a multiple of 8
    const __m256 dx = _mm256_sub_ps(vqx, _mm256_loadu_ps(cx + j));
    const __m256 dy = _mm256_sub_ps(vqy, _mm256_loadu_ps(cy + j));
    const __m256 dz = _mm256_sub_ps(vqz, _mm256_loadu_ps(cz + j));
    const __m256 d2 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(dx, dx), _mm256_mul_ps(dy, dy)),
                                    _mm256_mul_ps(dz, dz));
    const unsigned bits =
        static_cast<unsigned>(_mm256_movemask_ps(_mm256_cmp_ps(d2, vtau, _CMP_LE_OQ)));
    const __m256i perm = _mm256_load_si256(reinterpret_cast<const __m256i*>(kPermute.lanes[bits]));
    _mm256_storeu_ps(out + count, _mm256_permutevar8x32_ps(d2, perm));
    count += static_cast<std::size_t>(__builtin_popcount(bits));
  }
  return count;
}

// The same in 16 lanes (arrays padded to a multiple of 16), the survivors compressed by mask.
__attribute__((target("avx512f,avx512dq,avx512bw,avx512vl"))) std::size_t collectNearAvx512(
    const float* cx, const float* cy, const float* cz, std::size_t m, float qx, float qy, float qz,
    float tau, float* out) {
  const __m512 vqx = _mm512_set1_ps(qx);
  const __m512 vqy = _mm512_set1_ps(qy);
  const __m512 vqz = _mm512_set1_ps(qz);
  const __m512 vtau = _mm512_set1_ps(tau);
  std::size_t count = 0;
  for (std::size_t j = 0; j < m; j += 16) {
    const __m512 dx = _mm512_sub_ps(vqx, _mm512_loadu_ps(cx + j));
    const __m512 dy = _mm512_sub_ps(vqy, _mm512_loadu_ps(cy + j));
    const __m512 dz = _mm512_sub_ps(vqz, _mm512_loadu_ps(cz + j));
    const __m512 d2 = _mm512_add_ps(_mm512_add_ps(_mm512_mul_ps(dx, dx), _mm512_mul_ps(dy, dy)),
                                    _mm512_mul_ps(dz, dz));
    const __mmask16 pass = _mm512_cmp_ps_mask(d2, vtau, _CMP_LE_OQ);
    _mm512_storeu_ps(out + count, _mm512_maskz_compress_ps(pass, d2));
    count += static_cast<std::size_t>(__builtin_popcount(pass));
  }
  return count;
}

// The k + 1 smallest of v[0, count) (count <= 64, k + 1 <= count), sorted, to the front of
// v: each value's rank is the number of values below it plus the equal ones before it, so
// that every rank is distinct; the values of rank <= k go to their rank. The same values as
// any correct selection, without the insertion's branches.
__attribute__((target("avx512f,avx512dq,avx512bw,avx512vl"))) void selectSmallestByRankAvx512(
    float* v, std::size_t count, int k) {
  __m512 block[4];
  const __m512 inf = _mm512_set1_ps(std::numeric_limits<float>::infinity());
  const std::size_t blocks = (count + 15) / 16;
  for (std::size_t b = 0; b < blocks; ++b) {
    const std::size_t left = count - 16 * b;
    const auto lanes = static_cast<__mmask16>(left >= 16 ? 0xFFFFu : (1u << left) - 1u);
    block[b] = _mm512_mask_loadu_ps(inf, lanes, v + 16 * b);
  }
  float out[kSmallSelection];
  const auto need = static_cast<std::uint32_t>(k) + 1;
  for (std::size_t i = 0; i < count; ++i) {
    const __m512 vi = _mm512_set1_ps(v[i]);
    std::uint32_t rank = 0;
    for (std::size_t b = 0; b < blocks; ++b) {
      const __mmask16 below = _mm512_cmp_ps_mask(block[b], vi, _CMP_LT_OQ);
      // Equal values at positions before i: lanes 16·b + j < i.
      const std::size_t first = 16 * b;
      const std::uint32_t before =
          i <= first ? 0u : (i - first >= 16 ? 0xFFFFu : (1u << (i - first)) - 1u);
      const __mmask16 equal_before =
          static_cast<__mmask16>(_mm512_cmp_ps_mask(block[b], vi, _CMP_EQ_OQ) & before);
      rank += static_cast<std::uint32_t>(__builtin_popcount(below)) +
              static_cast<std::uint32_t>(__builtin_popcount(equal_before));
    }
    if (rank < need) out[rank] = v[i];
  }
  std::copy(out, out + need, v);
}

#endif

// selectSmallest, by rank with AVX-512 when asked and the count allows.
void selectSmallestAt(std::vector<float>& d, std::size_t count, int k, SimdLevel simd) {
#ifdef DANGERMAP_X86
  if (simd == SimdLevel::kAvx512 && count <= kSmallSelection) {
    selectSmallestByRankAvx512(d.data(), count, k);
    return;
  }
#else
  (void)simd;
#endif
  selectSmallest(d, count, k);
}

std::size_t collectNearScalar(const float* cx, const float* cy, const float* cz, std::size_t m,
                              float qx, float qy, float qz, float tau, float* out) {
  std::size_t count = 0;
  for (std::size_t j = 0; j < m; ++j) {
    const float d2 = squaredDistance(qx, qy, qz, cx[j], cy[j], cz[j]);
    out[count] = d2;
    count += d2 <= tau ? 1 : 0;
  }
  return count;
}

// Per-task scratch: the gathered candidates (padded to a multiple of 16 with NaN) and the
// distances that passed.
constexpr std::size_t kPad = 16;
struct Scratch {
  SimdLevel simd = SimdLevel::kPortable;  // which collectNear kernel
  std::vector<float> x, y, z;
  std::vector<float> near;
  std::size_t m = 0;

  explicit Scratch(SimdLevel level) : simd(level) {}

  void clear() { m = 0; }
  void append(const CellGrid& g, std::uint32_t first, std::uint32_t last) {
    const std::size_t add = last - first;
    if (x.size() < m + add + kPad) {
      const std::size_t cap = 2 * (m + add + kPad);
      x.resize(cap);
      y.resize(cap);
      z.resize(cap);
    }
    std::copy(g.x.begin() + first, g.x.begin() + last, x.begin() + static_cast<std::ptrdiff_t>(m));
    std::copy(g.y.begin() + first, g.y.begin() + last, y.begin() + static_cast<std::ptrdiff_t>(m));
    std::copy(g.z.begin() + first, g.z.begin() + last, z.begin() + static_cast<std::ptrdiff_t>(m));
    m += add;
  }
  void pad() {
    if (x.size() < m + kPad) {
      x.resize(m + kPad);
      y.resize(m + kPad);
      z.resize(m + kPad);
    }
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (std::size_t j = m; j < m + kPad; ++j) x[j] = y[j] = z[j] = nan;
    if (near.size() < m + kPad) near.resize(m + kPad);
  }
  std::size_t collect(float qx, float qy, float qz, float tau) {
#ifdef DANGERMAP_X86
    if (simd == SimdLevel::kAvx512) {
      const std::size_t padded = (m + 15) & ~std::size_t{15};
      return collectNearAvx512(x.data(), y.data(), z.data(), padded, qx, qy, qz, tau, near.data());
    }
    if (simd == SimdLevel::kAvx2) {
      const std::size_t padded = (m + 7) & ~std::size_t{7};
      return collectNearAvx2(x.data(), y.data(), z.data(), padded, qx, qy, qz, tau, near.data());
    }
#endif
    const std::size_t padded = (m + 7) & ~std::size_t{7};
    return collectNearScalar(x.data(), y.data(), z.data(), padded, qx, qy, qz, tau, near.data());
  }
};

// A block of cells [lo, hi] (inclusive, clipped to the grid).
struct Block {
  std::int64_t lo[3];
  std::int64_t hi[3];
};

Block blockAround(const CellGrid& g, const std::int64_t c[3], std::int64_t r) {
  Block b{};
  for (int a = 0; a < 3; ++a) {
    b.lo[a] = std::max<std::int64_t>(c[a] - r, 0);
    b.hi[a] = std::min<std::int64_t>(c[a] + r, g.dim[a] - 1);
  }
  return b;
}

// Every point outside block `b` is at least `bound` from q; returns bound² shrunk by a
// margin that covers the rounding of the float distances (at most 5e-7 relative) and of
// the bound itself, so that "d² <= tau" certifies a candidate against all unseen points.
float certifiedTau(const CellGrid& g, const Block& b, float qx, float qy, float qz) {
  const double q[3] = {qx, qy, qz};
  double bound = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (b.lo[a] > 0) bound = std::min(bound, q[a] - (g.origin[a] + b.lo[a] * g.cell_m));
    if (b.hi[a] < g.dim[a] - 1) {
      bound = std::min(bound, (g.origin[a] + (b.hi[a] + 1) * g.cell_m) - q[a]);
    }
  }
  if (bound == std::numeric_limits<double>::infinity()) return kInf;
  return static_cast<float>(bound * bound * (1.0 - 1e-5));
}

// Gathers every point of block `b` into `s`, row by row (or in one pass over the occupied
// cells when the block has many more rows than there are cells).
void gatherBlock(const CellGrid& g, const Block& b, Scratch& s) {
  s.clear();
  const std::int64_t rows = (b.hi[1] - b.lo[1] + 1) * (b.hi[2] - b.lo[2] + 1);
  if (rows > 4 * static_cast<std::int64_t>(g.keys.size())) {
    for (std::size_t ci = 0; ci < g.keys.size(); ++ci) {
      const std::int32_t* c = &g.cell_xyz[3 * ci];
      if (c[0] >= b.lo[0] && c[0] <= b.hi[0] && c[1] >= b.lo[1] && c[1] <= b.hi[1] &&
          c[2] >= b.lo[2] && c[2] <= b.hi[2]) {
        s.append(g, g.start[ci], g.start[ci + 1]);
      }
    }
  } else {
    for (std::int64_t z = b.lo[2]; z <= b.hi[2]; ++z) {
      for (std::int64_t y = b.lo[1]; y <= b.hi[1]; ++y) {
        const auto [first, last] = g.rowCells(y, z, b.lo[0], b.hi[0]);
        if (last > first) s.append(g, g.start[first], g.start[last]);
      }
    }
  }
  s.pad();
}

// Gathers the points of every cell that a ball of `radius` around q touches (radius widened
// by 1e-4 so that no rounding of the cell bounds can leave out a point within it).
void gatherBall(const CellGrid& g, float qx, float qy, float qz, double radius, Scratch& s) {
  s.clear();
  const double q[3] = {qx, qy, qz};
  const double rho = radius * (1.0 + 1e-4);
  const double rho2 = rho * rho;
  const auto cellRange = [&](int a, double half, std::int64_t& lo, std::int64_t& hi) {
    lo = static_cast<std::int64_t>(std::floor((q[a] - half - g.origin[a]) * g.inv_cell));
    hi = static_cast<std::int64_t>(std::floor((q[a] + half - g.origin[a]) * g.inv_cell));
    lo = std::max<std::int64_t>(lo, 0);
    hi = std::min<std::int64_t>(hi, g.dim[a] - 1);
  };
  // Distance from q to the slab of cells i along axis a (0 inside it).
  const auto slabDistance = [&](int a, std::int64_t i) {
    const double lo = g.origin[a] + static_cast<double>(i) * g.cell_m;
    return std::max({0.0, lo - q[a], q[a] - (lo + g.cell_m)});
  };
  std::int64_t z0, z1;
  cellRange(2, rho, z0, z1);
  for (std::int64_t z = z0; z <= z1; ++z) {
    const double dz = slabDistance(2, z);
    if (dz > rho) continue;
    std::int64_t y0, y1;
    cellRange(1, std::sqrt(rho2 - dz * dz), y0, y1);
    for (std::int64_t y = y0; y <= y1; ++y) {
      const double dy = slabDistance(1, y);
      const double dyz2 = dz * dz + dy * dy;
      if (dyz2 > rho2) continue;
      std::int64_t x0, x1;
      cellRange(0, std::sqrt(rho2 - dyz2), x0, x1);
      const auto [first, last] = g.rowCells(y, z, x0, x1);
      if (last > first) s.append(g, g.start[first], g.start[last]);
    }
  }
  s.pad();
}

// The k + 1 nearest of q among the candidates of `s`, if block `b` certifies them: then
// writes the mean distance, updates `hint_d2` to the (k+1)-th squared distance and returns
// true. Candidates are first filtered with a threshold just above the hint (the previous
// point's (k+1)-th squared distance, usually close), which keeps the selection small; any
// threshold at or below the certified one is exact as long as k + 1 candidates pass it. When the
// block does not certify and `estimate` is set, kth_d2 receives an upper bound of the true (k+1)-th
// squared distance (the (k+1)-th among the candidates; inf when there are too few).
bool meanDistanceInBlock(const CellGrid& g, const Block& b, Scratch& s, float qx, float qy,
                         float qz, int k, bool estimate, float& hint_d2, float& mean,
                         float& kth_d2) {
  const std::size_t need = static_cast<std::size_t>(k) + 1;
  const float tau = certifiedTau(g, b, qx, qy, qz);
  std::size_t count = 0;
  if (hint_d2 > 0.0f) {
    float t = kHintSlack * hint_d2;
    for (int step = 0; step < kHintSteps && t < tau && count < need; ++step, t *= kHintGrowth) {
      count = s.collect(qx, qy, qz, t);
    }
  }
  if (count < need) count = s.collect(qx, qy, qz, tau);
  if (count >= need) {
    selectSmallestAt(s.near, count, k, s.simd);
    mean = meanDistance(s.near.data(), k);
    hint_d2 = s.near[static_cast<std::size_t>(k)];
    return true;
  }
  kth_d2 = kInf;
  if (estimate && s.m >= need) {
    // Some threshold up to inf lets k + 1 through; the first one found keeps the select small.
    for (float t = std::max(4.0f * tau, std::numeric_limits<float>::min());; t *= 4.0f) {
      count = s.collect(qx, qy, qz, t);
      if (count >= need) break;
    }
    std::nth_element(s.near.begin(), s.near.begin() + k,
                     s.near.begin() + static_cast<std::ptrdiff_t>(count));
    kth_d2 = s.near[static_cast<std::size_t>(k)];
  }
  return false;
}

// Mean k-NN distance of one point whose 3×3×3 block did not certify its neighbours: the
// 5×5×5 block (gathered once per cell into `ring2`), then, given k + 1 candidates, the
// ball of the (k+1)-th candidate distance, which is certain to hold the true neighbours.
float meanDistanceFar(const CellGrid& g, const std::int64_t c[3], float qx, float qy, float qz,
                      int k, bool& ring2_ready, Scratch& ring2, Scratch& wide, float& hint_d2) {
  float mean = 0.0f;
  float kth_d2 = kInf;
  Block b = blockAround(g, c, 2);
  if (!ring2_ready) gatherBlock(g, b, ring2);
  ring2_ready = true;
  if (meanDistanceInBlock(g, b, ring2, qx, qy, qz, k, true, hint_d2, mean, kth_d2)) return mean;
  // Fewer than k + 1 points in reach: double the block until there are enough.
  for (std::int64_t r = 4; !std::isfinite(kth_d2); r *= 2) {
    b = blockAround(g, c, r);
    gatherBlock(g, b, wide);
    if (meanDistanceInBlock(g, b, wide, qx, qy, qz, k, true, hint_d2, mean, kth_d2)) return mean;
  }
  gatherBall(g, qx, qy, qz, std::sqrt(static_cast<double>(kth_d2)), wide);
  const std::size_t count = wide.collect(qx, qy, qz, kth_d2);
  selectSmallestAt(wide.near, count, k, wide.simd);
  hint_d2 = wide.near[static_cast<std::size_t>(k)];
  return meanDistance(wide.near.data(), k);
}

// Mean k-NN distance of every sorted point of cells [cell_begin, cell_end), written to
// mean[sorted index]. Each cell's 3×3×3 block is gathered once for all its points.
void meanDistancesOfCells(const CellGrid& g, std::size_t cell_begin, std::size_t cell_end, int k,
                          SimdLevel simd, float* mean) {
  Scratch near(simd);   // the 3×3×3 block of the current cell
  Scratch ring2(simd);  // its 5×5×5 block, gathered when a point first needs it
  Scratch wide(simd);   // anything larger, per point
  float hint_d2 = kInf;
  for (std::size_t ci = cell_begin; ci < cell_end; ++ci) {
    const std::int64_t c[3] = {g.cell_xyz[3 * ci], g.cell_xyz[3 * ci + 1], g.cell_xyz[3 * ci + 2]};
    const Block b = blockAround(g, c, 1);
    gatherBlock(g, b, near);
    bool ring2_ready = false;
    for (std::uint32_t p = g.start[ci]; p < g.start[ci + 1]; ++p) {
      const float qx = g.x[p], qy = g.y[p], qz = g.z[p];
      float kth_d2 = kInf;
      if (!meanDistanceInBlock(g, b, near, qx, qy, qz, k, false, hint_d2, mean[p], kth_d2)) {
        mean[p] = meanDistanceFar(g, c, qx, qy, qz, k, ring2_ready, ring2, wide, hint_d2);
      }
    }
  }
}

std::size_t outlierMask(const PointsSoA& in, const OutlierRemovalParams& params, SimdLevel simd,
                        std::vector<std::uint8_t>& keep) {
  checkParams(params);
  const int k = params.mean_k;
  keep.assign(in.size(), 1);
  const std::vector<std::uint32_t> finite = finitePoints(in);
  if (finite.size() < static_cast<std::size_t>(k) + 1) return 0;

  CellGrid g;
  buildGridForK(in, finite, k, g);
  std::vector<float> mean_sorted(g.pointCount());
  const std::size_t cells = g.keys.size();
  if (params.parallel) {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, cells, 256),
                      [&](const tbb::blocked_range<std::size_t>& r) {
                        meanDistancesOfCells(g, r.begin(), r.end(), k, simd, mean_sorted.data());
                      });
  } else {
    meanDistancesOfCells(g, 0, cells, k, simd, mean_sorted.data());
  }
  std::vector<float> distances(in.size(), 0.0f);  // non-finite points: 0, as in PCL
  for (std::size_t j = 0; j < g.pointCount(); ++j) distances[g.source[j]] = mean_sorted[j];
  return classify(distances, finite.size(), params.stddev_mul, keep);
}

}  // namespace

std::size_t statisticalOutlierMask(const PointsSoA& in, const OutlierRemovalParams& params,
                                   std::vector<std::uint8_t>& keep) {
  return outlierMask(in, params, simdLevel(), keep);
}

std::size_t detail::statisticalOutlierMaskPortable(const PointsSoA& in,
                                                   const OutlierRemovalParams& params,
                                                   std::vector<std::uint8_t>& keep) {
  return outlierMask(in, params, SimdLevel::kPortable, keep);
}

std::size_t statisticalOutlierMaskReference(const PointsSoA& in, const OutlierRemovalParams& params,
                                            std::vector<std::uint8_t>& keep) {
  checkParams(params);
  const int k = params.mean_k;
  keep.assign(in.size(), 1);
  const std::vector<std::uint32_t> finite = finitePoints(in);
  if (finite.size() < static_cast<std::size_t>(k) + 1) return 0;
  std::vector<float> distances(in.size(), 0.0f);
  std::vector<float> d2(finite.size());
  for (const std::uint32_t i : finite) {
    for (std::size_t j = 0; j < finite.size(); ++j) {
      const std::uint32_t p = finite[j];
      d2[j] = squaredDistance(in.x[i], in.y[i], in.z[i], in.x[p], in.y[p], in.z[p]);
    }
    std::partial_sort(d2.begin(), d2.begin() + k + 1, d2.end());
    distances[i] = meanDistance(d2.data(), k);
  }
  return classify(distances, finite.size(), params.stddev_mul, keep);
}

void applyMask(const PointsSoA& in, const std::vector<std::uint8_t>& keep, PointsSoA& out) {
  out.clear();
  std::size_t kept = 0;
  for (std::size_t i = 0; i < in.size(); ++i) kept += keep[i] != 0 ? 1 : 0;
  out.reserve(kept);
  for (std::size_t i = 0; i < in.size(); ++i) {
    if (keep[i] != 0) out.push_back(in.x[i], in.y[i], in.z[i]);
  }
}

}  // namespace dangermap::kernels
