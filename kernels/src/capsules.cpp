#include "dangermap/kernels/capsules.hpp"

#include <cstdint>
#include <utility>
#include <vector>

#include "compaction_table.hpp"
#include "cpu_features.hpp"

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#define DANGERMAP_X86 1
#endif

namespace dangermap::kernels {
namespace {

// One capsule as the inside test reads it, shared by the scalar and the SIMD paths so that
// both see the very same float constants.
struct CapsuleConstants {
  float a[3];
  float d[3];      // b − a
  float inv_len2;  // 1/|d|², 0 for a zero-length capsule (then t is always 0)
  float radius2;
};

CapsuleConstants makeConstants(const Capsule& c) {
  CapsuleConstants k{};
  for (int i = 0; i < 3; ++i) {
    k.a[i] = c.a(i);
    k.d[i] = c.b(i) - c.a(i);
  }
  const float len2 = (k.d[0] * k.d[0] + k.d[1] * k.d[1]) + k.d[2] * k.d[2];
  k.inv_len2 = len2 > 0.0f ? 1.0f / len2 : 0.0f;
  k.radius2 = c.radius * c.radius;
  return k;
}

// The association of every sum is fixed and mirrored by the AVX2 kernel; the clamps are
// written as the max/min instructions behave, so a NaN parameter becomes 0 on both paths.
inline bool inside(const CapsuleConstants& k, float x, float y, float z) {
  const float wx = x - k.a[0];
  const float wy = y - k.a[1];
  const float wz = z - k.a[2];
  float t = ((wx * k.d[0] + wy * k.d[1]) + wz * k.d[2]) * k.inv_len2;
  t = t > 0.0f ? t : 0.0f;
  t = t < 1.0f ? t : 1.0f;
  const float ex = wx - t * k.d[0];
  const float ey = wy - t * k.d[1];
  const float ez = wz - t * k.d[2];
  return (ex * ex + ey * ey) + ez * ez <= k.radius2;
}

inline bool insideAny(const std::vector<CapsuleConstants>& ks, float x, float y, float z) {
  for (const CapsuleConstants& k : ks) {
    if (inside(k, x, y, z)) return true;
  }
  return false;
}

// Compacts the points from index `from` on, starting to write at `write`; returns the new
// write position. (GCC does not vectorise this under -ftrapping-math: the clamps' compares
// may not be speculated. CPUs with AVX2 take the kernel below.)
std::size_t filterScalar(const std::vector<CapsuleConstants>& ks, PointsSoA& p, std::uint32_t* tag,
                         std::size_t from, std::size_t write) {
  for (std::size_t i = from; i < p.size(); ++i) {
    const float x = p.x[i], y = p.y[i], z = p.z[i];
    if (insideAny(ks, x, y, z)) continue;
    p.x[write] = x;
    p.y[write] = y;
    p.z[write] = z;
    if (tag != nullptr) tag[write] = tag[i];
    ++write;
  }
  return write;
}

#ifdef DANGERMAP_X86

using detail::kPermute;

// Writes never overtake reads (write <= i), and a block's eight points are in registers before
// its compacted lanes are stored, so compaction in place is safe. Capsule constants are
// broadcast from memory in the inner loop (one vbroadcastss each), which keeps no
// over-aligned temporaries around.
__attribute__((target("avx2"))) std::size_t filterAvx2(const std::vector<CapsuleConstants>& ks,
                                                       PointsSoA& p, std::uint32_t* tag) {
  const __m256 zero = _mm256_setzero_ps();
  const __m256 one = _mm256_set1_ps(1.0f);
  float* x = p.x.data();
  float* y = p.y.data();
  float* z = p.z.data();
  const std::size_t n = p.size();
  std::size_t write = 0;
  std::size_t i = 0;
  for (; i + 8 <= n; i += 8) {
    const __m256 px = _mm256_loadu_ps(x + i);
    const __m256 py = _mm256_loadu_ps(y + i);
    const __m256 pz = _mm256_loadu_ps(z + i);
    __m256 in = zero;
    for (const CapsuleConstants& k : ks) {
      const __m256 dx = _mm256_set1_ps(k.d[0]);
      const __m256 dy = _mm256_set1_ps(k.d[1]);
      const __m256 dz = _mm256_set1_ps(k.d[2]);
      const __m256 wx = _mm256_sub_ps(px, _mm256_set1_ps(k.a[0]));
      const __m256 wy = _mm256_sub_ps(py, _mm256_set1_ps(k.a[1]));
      const __m256 wz = _mm256_sub_ps(pz, _mm256_set1_ps(k.a[2]));
      __m256 t =
          _mm256_mul_ps(_mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(wx, dx), _mm256_mul_ps(wy, dy)),
                                      _mm256_mul_ps(wz, dz)),
                        _mm256_set1_ps(k.inv_len2));
      t = _mm256_min_ps(_mm256_max_ps(t, zero), one);
      const __m256 ex = _mm256_sub_ps(wx, _mm256_mul_ps(t, dx));
      const __m256 ey = _mm256_sub_ps(wy, _mm256_mul_ps(t, dy));
      const __m256 ez = _mm256_sub_ps(wz, _mm256_mul_ps(t, dz));
      const __m256 d2 = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(ex, ex), _mm256_mul_ps(ey, ey)),
                                      _mm256_mul_ps(ez, ez));
      in = _mm256_or_ps(in, _mm256_cmp_ps(d2, _mm256_set1_ps(k.radius2), _CMP_LE_OQ));
    }
    const unsigned keep = ~static_cast<unsigned>(_mm256_movemask_ps(in)) & 0xFFu;
    if (keep == 0xFFu && write == i) {  // nothing removed so far: no need to move
      write += 8;
      continue;
    }
    const __m256i perm = _mm256_load_si256(reinterpret_cast<const __m256i*>(kPermute.lanes[keep]));
    _mm256_storeu_ps(x + write, _mm256_permutevar8x32_ps(px, perm));
    _mm256_storeu_ps(y + write, _mm256_permutevar8x32_ps(py, perm));
    _mm256_storeu_ps(z + write, _mm256_permutevar8x32_ps(pz, perm));
    if (tag != nullptr) {
      const __m256i t = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(tag + i));
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(tag + write),
                          _mm256_permutevar8x32_epi32(t, perm));
    }
    write += static_cast<std::size_t>(__builtin_popcount(keep));
  }
  return filterScalar(ks, p, tag, i, write);
}

#endif  // DANGERMAP_X86

std::vector<CapsuleConstants> makeAll(const Capsule* capsules, std::size_t count) {
  std::vector<CapsuleConstants> ks;
  ks.reserve(count);
  for (std::size_t c = 0; c < count; ++c) ks.push_back(makeConstants(capsules[c]));
  return ks;
}

std::size_t finish(PointsSoA& p, std::vector<std::uint32_t>* tags, std::size_t kept) {
  const std::size_t removed = p.size() - kept;
  p.resize(kept);
  if (tags != nullptr) tags->resize(kept);
  return removed;
}

// The tags' storage when they follow the points, else null.
std::uint32_t* tagData(const PointsSoA& p, std::vector<std::uint32_t>* tags) {
  return tags != nullptr && tags->size() == p.size() ? tags->data() : nullptr;
}

}  // namespace

bool pointInCapsule(const Capsule& c, float x, float y, float z) noexcept {
  return inside(makeConstants(c), x, y, z);
}

std::size_t removePointsInCapsules(PointsSoA& points, const Capsule* capsules, std::size_t count,
                                   std::vector<std::uint32_t>* tags) noexcept {
  if (count == 0 || points.empty()) return 0;
  if (tags != nullptr && tags->size() != points.size()) tags = nullptr;
#ifdef DANGERMAP_X86
  if (detail::haveAvx2()) {
    return finish(points, tags,
                  filterAvx2(makeAll(capsules, count), points, tagData(points, tags)));
  }
#endif
  return detail::removePointsInCapsulesPortable(points, capsules, count, tags);
}

std::size_t detail::removePointsInCapsulesPortable(PointsSoA& points, const Capsule* capsules,
                                                   std::size_t count,
                                                   std::vector<std::uint32_t>* tags) noexcept {
  if (count == 0 || points.empty()) return 0;
  if (tags != nullptr && tags->size() != points.size()) tags = nullptr;
  return finish(points, tags,
                filterScalar(makeAll(capsules, count), points, tagData(points, tags), 0, 0));
}

std::size_t removePointsInCapsulesReference(PointsSoA& points, const Capsule* capsules,
                                            std::size_t count,
                                            std::vector<std::uint32_t>* tags) noexcept {
  const bool with_tags = tags != nullptr && tags->size() == points.size();
  PointsSoA kept;
  std::vector<std::uint32_t> kept_tags;
  kept.reserve(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    bool in = false;
    for (std::size_t c = 0; c < count && !in; ++c) {
      in = pointInCapsule(capsules[c], points.x[i], points.y[i], points.z[i]);
    }
    if (in) continue;
    kept.push_back(points.x[i], points.y[i], points.z[i]);
    if (with_tags) kept_tags.push_back((*tags)[i]);
  }
  const std::size_t removed = points.size() - kept.size();
  points = std::move(kept);
  if (with_tags) *tags = std::move(kept_tags);
  return removed;
}

}  // namespace dangermap::kernels
