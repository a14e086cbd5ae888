#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

#include "dangermap/kernels/capsules.hpp"

namespace dangermap::kernels {
namespace {

using V3 = Eigen::Vector3d;

// Equal bit for bit (NaN coordinates included).
bool sameBits(const PointsSoA& a, const PointsSoA& b, std::size_t i) {
  return std::memcmp(&a.x[i], &b.x[i], sizeof(float)) == 0 &&
         std::memcmp(&a.y[i], &b.y[i], sizeof(float)) == 0 &&
         std::memcmp(&a.z[i], &b.z[i], sizeof(float)) == 0;
}

std::vector<Capsule> randomCapsules(std::mt19937& rng, int n) {
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::uniform_real_distribution<float> r(0.02f, 0.3f);
  std::vector<Capsule> cs;
  for (int i = 0; i < n; ++i) {
    Capsule c;
    c.a = Eigen::Vector3f(u(rng), u(rng), u(rng));
    c.b = c.a + 0.5f * Eigen::Vector3f(u(rng), u(rng), u(rng));
    c.radius = r(rng);
    cs.push_back(c);
  }
  cs[1].b = cs[1].a;  // a zero-length capsule (a sphere)
  return cs;
}

// Points on the exact surface of the capsules along the axes, where float rounding decides.
void addSurfacePoints(const std::vector<Capsule>& cs, PointsSoA& p) {
  for (const Capsule& c : cs) {
    for (float t : {0.0f, 0.25f, 0.5f, 1.0f}) {
      const Eigen::Vector3f q = c.a + t * (c.b - c.a);
      for (int axis = 0; axis < 3; ++axis) {
        Eigen::Vector3f s = q;
        s(axis) += c.radius;
        p.push_back(s.x(), s.y(), s.z());
        s(axis) = std::nextafter(s(axis), 10.0f);
        p.push_back(s.x(), s.y(), s.z());
      }
    }
  }
}

TEST(Capsules, FilterSimdAndPortableEqualReferenceOnRandomAndEdgePoints) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(-1.5f, 1.5f);
  const std::vector<Capsule> cs = randomCapsules(rng, 7);
  PointsSoA input;
  for (int i = 0; i < 100003; ++i) input.push_back(u(rng), u(rng), u(rng));
  addSurfacePoints(cs, input);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  input.push_back(nan, 0.0f, 0.0f);
  input.push_back(cs[0].a.x(), cs[0].a.y(), nan);
  input.push_back(inf, 0.0f, 0.0f);
  input.push_back(cs[2].a.x(), cs[2].a.y(), cs[2].a.z());  // on a segment end

  PointsSoA ref = input, fast = input, portable = input;
  const std::size_t removed_ref = removePointsInCapsulesReference(ref, cs.data(), cs.size());
  const std::size_t removed_fast = removePointsInCapsules(fast, cs);
  const std::size_t removed_portable =
      detail::removePointsInCapsulesPortable(portable, cs.data(), cs.size());
  EXPECT_GT(removed_ref, 1000u);
  EXPECT_LT(removed_ref, input.size() / 2);
  EXPECT_EQ(removed_fast, removed_ref);
  EXPECT_EQ(removed_portable, removed_ref);
  ASSERT_EQ(fast.size(), ref.size());
  ASSERT_EQ(portable.size(), ref.size());
  for (std::size_t i = 0; i < ref.size(); ++i) {
    ASSERT_TRUE(sameBits(fast, ref, i)) << i << ": " << fast.point(i).transpose();
    ASSERT_TRUE(sameBits(portable, ref, i)) << i << ": " << portable.point(i).transpose();
  }
  // Kept points are outside every capsule; NaN and inf points are always kept.
  std::size_t non_finite = 0;
  for (std::size_t i = 0; i < ref.size(); ++i) {
    const Eigen::Vector3f p = ref.point(i);
    if (!p.allFinite()) {
      ++non_finite;
      continue;
    }
    for (const Capsule& c : cs) ASSERT_GT(capsulePointDistance(c, p), -1e-6f);
  }
  EXPECT_EQ(non_finite, 3u);
}

TEST(Capsules, FilterCompactsTagsAlongsideThePoints) {
  std::mt19937 rng(12);
  std::uniform_real_distribution<float> u(-1.5f, 1.5f);
  const std::vector<Capsule> cs = randomCapsules(rng, 5);
  PointsSoA input;
  std::vector<std::uint32_t> tags;
  for (std::uint32_t i = 0; i < 20005; ++i) {
    input.push_back(u(rng), u(rng), u(rng));
    tags.push_back(i * 3 + 1);  // e.g. the point's pixel
  }
  PointsSoA ref = input, fast = input, portable = input;
  std::vector<std::uint32_t> tags_ref = tags, tags_fast = tags, tags_portable = tags;
  const std::size_t removed = removePointsInCapsulesReference(ref, cs.data(), cs.size(), &tags_ref);
  EXPECT_GT(removed, 100u);
  EXPECT_EQ(removePointsInCapsules(fast, cs.data(), cs.size(), &tags_fast), removed);
  EXPECT_EQ(detail::removePointsInCapsulesPortable(portable, cs.data(), cs.size(), &tags_portable),
            removed);
  ASSERT_EQ(tags_ref.size(), ref.size());
  EXPECT_EQ(tags_fast, tags_ref);
  EXPECT_EQ(tags_portable, tags_ref);
  // Each kept point still carries its own tag.
  for (std::size_t i = 0; i < ref.size(); ++i) {
    const std::uint32_t original = (tags_ref[i] - 1) / 3;
    ASSERT_EQ(ref.x[i], input.x[original]);
    ASSERT_EQ(ref.z[i], input.z[original]);
  }
  // Tags of another size are left alone.
  std::vector<std::uint32_t> short_tags(10, 7);
  PointsSoA again = input;
  removePointsInCapsules(again, cs.data(), cs.size(), &short_tags);
  EXPECT_EQ(short_tags, std::vector<std::uint32_t>(10, 7));
  EXPECT_EQ(again.size(), ref.size());
}

TEST(Capsules, SurfacePointsCountAsInsideAndZeroLengthIsASphere) {
  Capsule c;
  c.a = Eigen::Vector3f(0.0f, 0.0f, 0.0f);
  c.b = Eigen::Vector3f(1.0f, 0.0f, 0.0f);
  c.radius = 0.5f;
  Capsule sphere;
  sphere.a = sphere.b = Eigen::Vector3f(3.0f, 0.0f, 0.0f);
  sphere.radius = 0.25f;
  const std::vector<Capsule> cs = {c, sphere};
  PointsSoA p;
  p.push_back(0.5f, 0.5f, 0.0f);                                  // side surface: removed
  p.push_back(1.5f, 0.0f, 0.0f);                                  // end-cap surface: removed
  p.push_back(std::nextafter(1.5f, 2.0f), 0.0f, 0.0f);            // just beyond: kept
  p.push_back(3.0f, 0.0f, 0.25f);                                 // sphere surface: removed
  p.push_back(3.0f, 0.0f, 0.2501f);                               // just outside the sphere: kept
  p.push_back(3.0f, 0.0f, 0.0f);                                  // sphere centre: removed
  p.push_back(-0.2f, 0.2f, 0.0f);                                 // inside the start cap: removed
  for (int i = 0; i < 9; ++i) p.push_back(0.1f * i, 0.0f, 0.6f);  // above: kept (SIMD block)
  PointsSoA ref = p;
  EXPECT_EQ(removePointsInCapsulesReference(ref, cs.data(), cs.size()), 5u);
  ASSERT_EQ(ref.size(), 11u);
  EXPECT_EQ(ref.point(0), Eigen::Vector3f(std::nextafter(1.5f, 2.0f), 0.0f, 0.0f));
  EXPECT_EQ(ref.point(1), Eigen::Vector3f(3.0f, 0.0f, 0.2501f));
  PointsSoA fast = p;
  EXPECT_EQ(removePointsInCapsules(fast, cs), 5u);
  ASSERT_EQ(fast.size(), ref.size());
  for (std::size_t i = 0; i < ref.size(); ++i) EXPECT_EQ(fast.point(i), ref.point(i)) << i;
}

TEST(Capsules, NoCapsulesOrNoPointsRemoveNothing) {
  PointsSoA p;
  p.push_back(0.0f, 0.0f, 0.0f);
  EXPECT_EQ(removePointsInCapsules(p, std::vector<Capsule>{}), 0u);
  EXPECT_EQ(p.size(), 1u);
  PointsSoA empty;
  Capsule c;
  c.radius = 1.0f;
  EXPECT_EQ(removePointsInCapsules(empty, &c, 1), 0u);
}

TEST(Capsules, PointSegmentDistance) {
  const V3 a(0, 0, 0), b(2, 0, 0);
  EXPECT_DOUBLE_EQ(pointSegmentDistance(V3(1, 1, 0), a, b), 1.0);
  EXPECT_DOUBLE_EQ(pointSegmentDistance(V3(-3, 4, 0), a, b), 5.0);  // beyond a
  EXPECT_DOUBLE_EQ(pointSegmentDistance(V3(5, 0, 4), a, b), 5.0);   // beyond b
  EXPECT_DOUBLE_EQ(pointSegmentDistance(V3(1, 0, 0), a, b), 0.0);
  EXPECT_DOUBLE_EQ(pointSegmentDistance(V3(0, 3, 4), a, a), 5.0);  // zero length
  CapsuleD c{a, b, 0.5};
  EXPECT_DOUBLE_EQ(capsulePointDistance(c, V3(1, 2, 0)), 1.5);
  EXPECT_DOUBLE_EQ(capsulePointDistance(c, V3(1, 0.25, 0)), -0.25);
}

// Brute force over a fine parameter grid, as the reference for segment–segment distance.
double bruteSegmentDistance(const V3& p1, const V3& q1, const V3& p2, const V3& q2) {
  double best = std::numeric_limits<double>::infinity();
  const int n = 400;
  for (int i = 0; i <= n; ++i) {
    const V3 x = p1 + (q1 - p1) * (double(i) / n);
    best = std::min(best, pointSegmentDistance(x, p2, q2));
  }
  return best;
}

TEST(Capsules, CapsuleCapsuleDistanceMatchesBruteForce) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 300; ++trial) {
    V3 p1(u(rng), u(rng), u(rng)), q1(u(rng), u(rng), u(rng));
    V3 p2(u(rng), u(rng), u(rng)), q2(u(rng), u(rng), u(rng));
    if (trial % 10 == 1) q1 = p1;                                           // point vs segment
    if (trial % 10 == 2) q2 = p2;                                           // segment vs point
    if (trial % 10 == 3) q1 = p1, q2 = p2;                                  // point vs point
    if (trial % 10 == 4) p2 = p1 + V3(0, 0.3, 0), q2 = q1 + V3(0, 0.3, 0);  // parallel
    const double brute = bruteSegmentDistance(p1, q1, p2, q2);
    const double d = segmentSegmentDistance(p1, q1, p2, q2);
    EXPECT_LE(d, brute + 1e-12) << trial;
    EXPECT_NEAR(d, brute, 5e-3) << trial;  // grid spacing bound
    const CapsuleD c1{p1, q1, 0.1}, c2{p2, q2, 0.2};
    EXPECT_NEAR(capsuleCapsuleDistance(c1, c2), d - 0.3, 1e-12);
  }
  // Crossing segments touch; parallel overlapping ones are the offset apart.
  EXPECT_NEAR(segmentSegmentDistance(V3(-1, 0, 0), V3(1, 0, 0), V3(0, -1, 0), V3(0, 1, 0)), 0.0,
              1e-15);
  EXPECT_NEAR(segmentSegmentDistance(V3(0, 0, 0), V3(2, 0, 0), V3(1, 0, 0.5), V3(3, 0, 0.5)), 0.5,
              1e-15);
  const std::vector<CapsuleD> robot = {{V3(0, 0, 0), V3(1, 0, 0), 0.1}};
  const std::vector<CapsuleD> others = {{V3(0, 2, 0), V3(1, 2, 0), 0.1},
                                        {V3(0.5, 0.5, -1), V3(0.5, 0.5, 1), 0.1}};
  EXPECT_NEAR(minCapsuleSetDistance(robot, others), 0.3, 1e-12);
  EXPECT_TRUE(std::isinf(minCapsuleSetDistance(robot, {})));
}

}  // namespace
}  // namespace dangermap::kernels
