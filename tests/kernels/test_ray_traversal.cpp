// forEachRayKey / forEachRayKeyFast against OctoMap's computeRayKeys (the peer they must
// reproduce key for key), and segmentVoxelSpans against dense sampling of the segment.

#include <gtest/gtest.h>
#include <octomap/OcTree.h>

#include <Eigen/Core>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <set>
#include <string>
#include <unordered_map>
#include <vector>

#include "dangermap/error.hpp"
#include "dangermap/kernels/ray_traversal.hpp"

namespace dangermap::kernels {
namespace {

using Ray = std::pair<Eigen::Vector3f, Eigen::Vector3f>;

std::vector<VoxelKey> octomapKeys(const octomap::OcTree& tree, const Ray& ray, bool* ok) {
  octomap::KeyRay key_ray;
  const octomap::point3d o(ray.first.x(), ray.first.y(), ray.first.z());
  const octomap::point3d e(ray.second.x(), ray.second.y(), ray.second.z());
  *ok = tree.computeRayKeys(o, e, key_ray);
  std::vector<VoxelKey> keys;
  for (const octomap::OcTreeKey& k : key_ray) {
    keys.push_back({static_cast<std::int32_t>(k[0]) - kOctomapKeyOffset,
                    static_cast<std::int32_t>(k[1]) - kOctomapKeyOffset,
                    static_cast<std::int32_t>(k[2]) - kOctomapKeyOffset});
  }
  return keys;
}

std::string describe(const Ray& ray) {
  char buf[256];
  std::snprintf(buf, sizeof buf, "(%a, %a, %a) -> (%a, %a, %a)", ray.first.x(), ray.first.y(),
                ray.first.z(), ray.second.x(), ray.second.y(), ray.second.z());
  return buf;
}

// Rays of every kind the brief names, at resolution `res`, reproducibly from `seed`.
std::vector<Ray> makeRays(double res, std::size_t count, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> coord(-3.0f, 3.0f);
  std::uniform_real_distribution<float> unit(-1.0f, 1.0f);
  std::uniform_real_distribution<float> u01(0.0f, 1.0f);
  std::uniform_int_distribution<int> axis_dist(0, 2);
  const auto point = [&](float half_width) -> Eigen::Vector3f {
    return Eigen::Vector3f(coord(rng), coord(rng), coord(rng)) * (half_width / 3.0f);
  };
  const auto direction = [&]() -> Eigen::Vector3f {
    Eigen::Vector3f d;
    do {
      d = Eigen::Vector3f(unit(rng), unit(rng), unit(rng));
    } while (d.norm() < 0.1f);
    return d.normalized();
  };
  // A coordinate on a voxel face (as close as float gets to k·res).
  const auto onFace = [&](float c) { return static_cast<float>(std::round(c / res) * res); };
  const auto snapSome = [&](Eigen::Vector3f p) -> Eigen::Vector3f {
    const int n = 1 + static_cast<int>(rng() % 3);  // face, edge or corner
    const int first = axis_dist(rng);
    for (int j = 0; j < n; ++j) p[(first + j) % 3] = onFace(p[(first + j) % 3]);
    return p;
  };

  std::vector<Ray> rays;
  rays.reserve(count);
  for (std::size_t i = 0; rays.size() < count; ++i) {
    Eigen::Vector3f o = point(3.0f);
    Eigen::Vector3f e;
    switch (i % 10) {
      case 0:  // general
        e = point(3.0f);
        break;
      case 1: {  // axis-aligned, either sense
        e = o;
        e[axis_dist(rng)] += (u01(rng) < 0.5f ? -4.0f : 4.0f) * u01(rng);
        break;
      }
      case 2: {  // one zero direction component
        Eigen::Vector3f d = direction();
        d[axis_dist(rng)] = 0.0f;
        e = o + 3.0f * u01(rng) * d;
        break;
      }
      case 3:  // origin on a face, edge or corner
        o = snapSome(o);
        e = point(3.0f);
        break;
      case 4:  // end on a face, edge or corner; sometimes both ends
        e = snapSome(point(3.0f));
        if (rng() % 2) o = snapSome(o);
        break;
      case 5:  // very short: inside one voxel or across one or two faces
        e = o + static_cast<float>(res) * 0.7f * u01(rng) * direction();
        break;
      case 6:  // long, several metres
        o = point(5.0f);
        e = o + (4.0f + 6.0f * u01(rng)) * direction();
        break;
      case 7: {  // corner to corner on lattice directions: exact edge and corner passes
        for (int a = 0; a < 3; ++a) o[a] = onFace(o[a]);
        const int n = 1 + static_cast<int>(rng() % 20);
        Eigen::Vector3f d(static_cast<float>(rng() % 3) - 1.0f,
                          static_cast<float>(rng() % 3) - 1.0f,
                          static_cast<float>(rng() % 3) - 1.0f);
        if (rng() % 2) d[axis_dist(rng)] *= 2.0f;
        e = o + static_cast<float>(n * res) * d;
        for (int a = 0; a < 3; ++a) e[a] = onFace(e[a]);
        break;
      }
      case 8: {  // axis-aligned along a face or an edge
        o = snapSome(o);
        e = o;
        e[axis_dist(rng)] += 3.0f * unit(rng);
        break;
      }
      default:  // from a voxel centre, as a sensor origin often is
        for (int a = 0; a < 3; ++a) o[a] = static_cast<float>((std::floor(o[a] / res) + 0.5) * res);
        e = point(3.0f);
        break;
    }
    rays.emplace_back(o, e);
  }
  return rays;
}

// Runs both traversal variants against OctoMap; returns the number of keys compared.
std::size_t expectSameKeysAsOctomap(double res, const std::vector<Ray>& rays) {
  const octomap::OcTree tree(res);
  const Grid grid(res);
  std::size_t keys_compared = 0;
  int failures = 0;
  std::vector<VoxelKey> ours, fast, vec;
  for (const Ray& ray : rays) {
    bool ok = false;
    const std::vector<VoxelKey> expected = octomapKeys(tree, ray, &ok);
    ours.clear();
    fast.clear();
    vec.clear();
    const std::size_t n =
        forEachRayKey(ray.first, ray.second, grid, [&](const VoxelKey& k) { ours.push_back(k); });
    const std::size_t n_fast = forEachRayKeyFast(ray.first, ray.second, grid,
                                                 [&](const VoxelKey& k) { fast.push_back(k); });
    computeRayKeys(ray.first, ray.second, grid, vec);
    keys_compared += expected.size();
    const bool same = ok && ours == expected && fast == expected && vec == expected &&
                      n == expected.size() && n_fast == expected.size();
    if (!same && ++failures <= 5) {
      ADD_FAILURE() << "res " << res << " ray " << describe(ray) << ": OctoMap " << expected.size()
                    << " keys (ok " << ok << "), forEachRayKey " << n << ", forEachRayKeyFast "
                    << n_fast << ", computeRayKeys " << vec.size();
    }
  }
  EXPECT_EQ(failures, 0) << "rays differing from OctoMap at res " << res;
  return keys_compared;
}

TEST(RayTraversal, MatchesOctomapKeyForKeyAt5cm) {
  const std::vector<Ray> rays = makeRays(0.05, 40000, 20240611);
  const std::size_t keys = expectSameKeysAsOctomap(0.05, rays);
  std::printf("[ RayTraversal ] %zu rays, %zu keys identical to OctoMap at 0.05 m\n", rays.size(),
              keys);
  EXPECT_GT(keys, rays.size() * 10);  // the corpus really walks
}

TEST(RayTraversal, MatchesOctomapAtOtherResolutions) {
  // 0.125 m and 0.5 m are binary fractions: faces are exact, so tMax ties are exact too and
  // the tie-breaking order is exercised, not just the rounding.
  for (const double res : {0.02, 0.1, 0.125, 0.5}) {
    expectSameKeysAsOctomap(res, makeRays(res, 10000, 7u + static_cast<unsigned>(res * 1000)));
  }
}

TEST(RayTraversal, SameVoxelGivesNoKeys) {
  const Grid grid(0.05);
  const Eigen::Vector3f o(0.011f, 0.012f, 0.013f);
  EXPECT_EQ(forEachRayKey(o, o, grid, [](const VoxelKey&) {}), 0u);
  EXPECT_EQ(forEachRayKey(o, Eigen::Vector3f(0.049f, 0.001f, 0.049f), grid, [](const VoxelKey&) {}),
            0u);
  EXPECT_EQ(forEachRayKeyFast(o, o, grid, [](const VoxelKey&) {}), 0u);
}

TEST(RayTraversal, OutOfOctomapRangeGivesNoKeysLikeOctomap) {
  const double res = 0.05;
  const octomap::OcTree tree(res);
  const Grid grid(res);
  // 32768 voxels of 5 cm end at 1638.4 m.
  const std::vector<Ray> rays = {
      {Eigen::Vector3f(0.0f, 0.0f, 0.0f), Eigen::Vector3f(1700.0f, 0.0f, 0.0f)},
      {Eigen::Vector3f(-1639.0f, 0.0f, 0.0f), Eigen::Vector3f(0.0f, 0.0f, 0.0f)},
      {Eigen::Vector3f(1638.3f, 1.0f, 1.0f), Eigen::Vector3f(1638.0f, 1.0f, 1.0f)},
      {Eigen::Vector3f(-1638.4f, 0.0f, 0.0f), Eigen::Vector3f(-1638.0f, 0.0f, 0.0f)}};
  for (const Ray& ray : rays) {
    bool ok = false;
    const std::vector<VoxelKey> expected = octomapKeys(tree, ray, &ok);
    std::vector<VoxelKey> ours, fast;
    forEachRayKey(ray.first, ray.second, grid, [&](const VoxelKey& k) { ours.push_back(k); });
    forEachRayKeyFast(ray.first, ray.second, grid, [&](const VoxelKey& k) { fast.push_back(k); });
    EXPECT_EQ(ours, expected) << describe(ray) << " ok " << ok;
    EXPECT_EQ(fast, expected) << describe(ray);
  }
  // OctoMap's own conversion of NaN is undefined; ours rejects it.
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  for (const Eigen::Vector3f& bad :
       {Eigen::Vector3f(nan, 0.0f, 0.0f), Eigen::Vector3f(0.0f, inf, 0.0f)}) {
    EXPECT_EQ(forEachRayKey(Eigen::Vector3f::Zero(), bad, grid, [](const VoxelKey&) {}), 0u);
    EXPECT_EQ(forEachRayKeyFast(bad, Eigen::Vector3f::Ones(), grid, [](const VoxelKey&) {}), 0u);
  }
}

TEST(RayTraversal, StraddleWithUnderflowingLengthTerminates) {
  // |end − origin| squares to 0 in float while the endpoints lie in different voxels on two
  // axes: OctoMap never leaves its loop here (not called); we give the origin key alone.
  const Grid grid(0.05);
  const Eigen::Vector3f o(-1e-30f, -1e-30f, 0.01f);
  const Eigen::Vector3f e(1e-30f, 1e-30f, 0.01f);
  std::vector<VoxelKey> keys, fast;
  EXPECT_EQ(forEachRayKey(o, e, grid, [&](const VoxelKey& k) { keys.push_back(k); }), 1u);
  EXPECT_EQ(forEachRayKeyFast(o, e, grid, [&](const VoxelKey& k) { fast.push_back(k); }), 1u);
  ASSERT_EQ(keys.size(), 1u);
  EXPECT_EQ(keys[0], (VoxelKey{-1, -1, 0}));
  EXPECT_EQ(fast, keys);
  // One straddling axis: OctoMap terminates, and agrees.
  const Ray one_axis{Eigen::Vector3f(-1e-30f, 0.01f, 0.01f), Eigen::Vector3f(1e-30f, 0.01f, 0.01f)};
  bool ok = false;
  const std::vector<VoxelKey> expected = octomapKeys(octomap::OcTree(0.05), one_axis, &ok);
  keys.clear();
  forEachRayKey(one_axis.first, one_axis.second, grid,
                [&](const VoxelKey& k) { keys.push_back(k); });
  EXPECT_EQ(keys, expected);
}

// ---------------------------------------------------------------------------------------
// segmentVoxelSpans

// Length of the segment inside each voxel, estimated by counting midpoint samples.
std::unordered_map<VoxelKey, double> sampledLengths(const Eigen::Vector3d& a,
                                                    const Eigen::Vector3d& b, const Grid& grid,
                                                    std::size_t samples) {
  std::unordered_map<VoxelKey, double> lengths;
  const double h = (b - a).norm() / static_cast<double>(samples);
  for (std::size_t j = 0; j < samples; ++j) {
    const double t = (static_cast<double>(j) + 0.5) / static_cast<double>(samples);
    lengths[pointToKey(a + t * (b - a), grid.inv_resolution)] += h;
  }
  return lengths;
}

std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> makeSegments(double res, std::size_t n,
                                                                      unsigned seed) {
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> segments;
  for (const Ray& ray : makeRays(res, n, seed)) {
    Eigen::Vector3d a = ray.first.cast<double>();
    Eigen::Vector3d b = ray.second.cast<double>();
    // Keep the dense reference affordable: at most 1.5 m.
    const double length = (b - a).norm();
    if (length > 1.5) b = a + (b - a) * (1.5 / length);
    segments.emplace_back(a, b);
  }
  return segments;
}

TEST(SegmentVoxelSpans, MatchesDenseSampling) {
  const Grid grid(0.05);
  int checked = 0;
  for (const auto& [a, b] : makeSegments(grid.resolution, 600, 99)) {
    std::vector<VoxelSpan> spans;
    segmentVoxelSpans(a, b, grid, spans);
    const double length = (b - a).norm();
    ASSERT_FALSE(spans.empty());
    EXPECT_EQ(spans.front().key, pointToKey(a, grid.inv_resolution));
    EXPECT_EQ(spans.back().key, pointToKey(b, grid.inv_resolution));
    double sum = 0.0;
    std::set<VoxelKey> unique;
    for (const VoxelSpan& s : spans) {
      EXPECT_GE(s.length_m, 0.0);
      sum += s.length_m;
      EXPECT_TRUE(unique.insert(s.key).second) << "voxel visited twice";
    }
    EXPECT_NEAR(sum, length, 1e-12 * (1.0 + length));
    if (length == 0.0) continue;

    const std::size_t samples = static_cast<std::size_t>(std::ceil(length / 1e-5)) + 10;
    const double h = length / static_cast<double>(samples);
    const std::unordered_map<VoxelKey, double> reference = sampledLengths(a, b, grid, samples);
    for (const VoxelSpan& s : spans) {
      const auto it = reference.find(s.key);
      const double expected = it == reference.end() ? 0.0 : it->second;
      EXPECT_NEAR(s.length_m, expected, 2.0 * h + 1e-12)
          << "voxel " << s.key.x << " " << s.key.y << " " << s.key.z;
    }
    // Every voxel holding more than a couple of samples is a span.
    for (const auto& [key, sampled] : reference) {
      if (sampled > 2.5 * h) {
        EXPECT_EQ(unique.count(key), 1u)
            << "missed voxel " << key.x << " " << key.y << " " << key.z;
      }
    }
    ++checked;
  }
  EXPECT_GT(checked, 500);
}

TEST(SegmentVoxelSpans, KeySetIsDdaKeysPlusEndVoxelWithoutTies) {
  const Grid grid(0.05);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> coord(-3.0f, 3.0f);
  int compared = 0;
  int ties = 0;
  for (int i = 0; i < 5000; ++i) {
    const Eigen::Vector3f o(coord(rng), coord(rng), coord(rng));
    const Eigen::Vector3f e(coord(rng), coord(rng), coord(rng));
    std::vector<VoxelSpan> spans;
    segmentVoxelSpans(o.cast<double>(), e.cast<double>(), grid, spans);
    // A tie: a piece shorter than the float DDA's rounding (~1e-6 m), or an edge or corner
    // passed exactly (consecutive voxels not face neighbours). There the float DDA and the
    // exact walk may legitimately pick different voxels.
    bool tie = false;
    for (std::size_t j = 0; j < spans.size(); ++j) {
      if (spans[j].length_m < 1e-6) tie = true;
      if (j > 0) {
        const VoxelKey& p = spans[j - 1].key;
        const VoxelKey& q = spans[j].key;
        if (std::abs(p.x - q.x) + std::abs(p.y - q.y) + std::abs(p.z - q.z) != 1) tie = true;
      }
    }
    if (tie) {
      ++ties;
      continue;
    }
    std::set<VoxelKey> from_spans, from_dda;
    for (const VoxelSpan& s : spans) from_spans.insert(s.key);
    forEachRayKey(o, e, grid, [&](const VoxelKey& k) { from_dda.insert(k); });
    from_dda.insert(pointToKey(e.cast<double>(), grid.inv_resolution));
    EXPECT_EQ(from_spans, from_dda) << describe({o, e});
    ++compared;
  }
  std::printf("[ Spans ] %d random rays compared with the DDA, %d skipped as ties\n", compared,
              ties);
  EXPECT_GT(compared, 4000);
}

TEST(SegmentVoxelSpans, AxisAlignedSegment) {
  const Grid grid(0.05);
  std::vector<VoxelSpan> spans;
  segmentVoxelSpans({0.01, 0.02, 0.03}, {0.26, 0.02, 0.03}, grid, spans);
  ASSERT_EQ(spans.size(), 6u);
  const double expected[6] = {0.04, 0.05, 0.05, 0.05, 0.05, 0.01};
  for (int i = 0; i < 6; ++i) {
    EXPECT_EQ(spans[i].key, (VoxelKey{i, 0, 0}));
    EXPECT_NEAR(spans[i].length_m, expected[i], 1e-12);
  }
  // Negative direction, starting exactly on a face: the voxel holding a comes first with
  // length 0 (a is its lower face), then the segment proper.
  spans.clear();
  segmentVoxelSpans({0.05, 0.01, 0.01}, {-0.02, 0.01, 0.01}, grid, spans);
  ASSERT_EQ(spans.size(), 3u);
  EXPECT_EQ(spans[0].key, (VoxelKey{1, 0, 0}));
  EXPECT_NEAR(spans[0].length_m, 0.0, 1e-15);
  EXPECT_EQ(spans[1].key, (VoxelKey{0, 0, 0}));
  EXPECT_NEAR(spans[1].length_m, 0.05, 1e-12);
  EXPECT_EQ(spans[2].key, (VoxelKey{-1, 0, 0}));
  EXPECT_NEAR(spans[2].length_m, 0.02, 1e-12);
}

TEST(SegmentVoxelSpans, ExactCornerPassSkipsTouchedVoxels) {
  const Grid grid(0.05);
  std::vector<VoxelSpan> spans;
  // Through the edges at (0.05, 0.05) and (0.1, 0.1): voxels (1,0,0), (0,1,0), (2,1,0) and
  // (1,2,0) are only touched.
  segmentVoxelSpans({0.025, 0.025, 0.025}, {0.125, 0.125, 0.025}, grid, spans);
  ASSERT_EQ(spans.size(), 3u);
  const double diag = std::sqrt(2.0);
  EXPECT_EQ(spans[0].key, (VoxelKey{0, 0, 0}));
  EXPECT_NEAR(spans[0].length_m, 0.025 * diag, 1e-12);
  EXPECT_EQ(spans[1].key, (VoxelKey{1, 1, 0}));
  EXPECT_NEAR(spans[1].length_m, 0.05 * diag, 1e-12);
  EXPECT_EQ(spans[2].key, (VoxelKey{2, 2, 0}));
  EXPECT_NEAR(spans[2].length_m, 0.025 * diag, 1e-12);
}

TEST(SegmentVoxelSpans, ZeroLengthAndSameVoxel) {
  const Grid grid(0.05);
  std::vector<VoxelSpan> spans;
  segmentVoxelSpans({0.3, -0.2, 0.1}, {0.3, -0.2, 0.1}, grid, spans);
  ASSERT_EQ(spans.size(), 1u);
  EXPECT_EQ(spans[0].key, pointToKey({0.3, -0.2, 0.1}, grid.inv_resolution));
  EXPECT_EQ(spans[0].length_m, 0.0);
  segmentVoxelSpans({0.011, 0.011, 0.011}, {0.012, 0.013, 0.014}, grid, spans);
  ASSERT_EQ(spans.size(), 2u);  // appended
  EXPECT_NEAR(spans[1].length_m, std::sqrt(1e-6 + 4e-6 + 9e-6), 1e-15);
}

TEST(SegmentVoxelSpans, RejectsNonFiniteInput) {
  const Grid grid(0.05);
  std::vector<VoxelSpan> spans;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(segmentVoxelSpans({nan, 0, 0}, {1, 0, 0}, grid, spans), dangermap::Error);
  EXPECT_THROW(segmentVoxelSpans({0, 0, 0}, {1e300, 0, 0}, grid, spans), dangermap::Error);
  EXPECT_TRUE(spans.empty());
}

// pointInVoxel is pointToKey(p) == k, for the point's own voxel and its neighbours, on random
// points and on points on voxel faces (where floor's rounding decides), at several sizes.
TEST(RayTraversal, PointInVoxelAgreesWithPointToKey) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  std::uniform_int_distribution<int> face(-60, 60);
  std::size_t inside = 0, outside = 0;
  for (const double res : {0.05, 0.02, 0.1, 0.03}) {
    const double inv = 1.0 / res;
    for (int trial = 0; trial < 20000; ++trial) {
      Eigen::Vector3d p(u(rng), u(rng), u(rng));
      if (trial % 3 == 0) p.x() = face(rng) * res;  // on a face plane (as rounded)
      if (trial % 5 == 0) p.z() = std::nextafter(face(rng) * res, 10.0);
      const VoxelKey own = pointToKey(p, inv);
      for (int dx = -1; dx <= 1; ++dx) {
        for (int dz = -1; dz <= 1; ++dz) {
          const VoxelKey k{own.x + dx, own.y, own.z + dz};
          const bool want = pointToKey(p, inv) == k;
          ASSERT_EQ(pointInVoxel(p, k, inv), want) << p.transpose() << " res " << res;
          ++(want ? inside : outside);
        }
      }
    }
  }
  EXPECT_EQ(inside, 4u * 20000u);
  EXPECT_EQ(outside, 8u * 4u * 20000u);
}

}  // namespace
}  // namespace dangermap::kernels
