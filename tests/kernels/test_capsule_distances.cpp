// Capsule–box and capsule–sphere distances against brute-force sampling of the segment.

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include "dangermap/kernels/capsules.hpp"

namespace dangermap::kernels {
namespace {

// Minimum over 20001 points of the segment of the exact point–box distance. The distance is
// 1-Lipschitz along the segment, so this overestimates the true minimum by at most
// |b − a| / 40000.
double sampledSegmentBoxDistance(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                 const Eigen::Vector3d& half) {
  double best = std::numeric_limits<double>::infinity();
  const int n = 20000;
  for (int k = 0; k <= n; ++k) {
    const Eigen::Vector3d p = a + (static_cast<double>(k) / n) * (b - a);
    best = std::min(best, pointBoxDistance<double>(p, half));
  }
  return best;
}

TEST(CapsuleDistances, PointBoxDistanceOnKnownPoints) {
  const Eigen::Vector3d half(0.1, 0.2, 0.3);
  EXPECT_EQ(pointBoxDistance<double>({0.0, 0.0, 0.0}, half), 0.0);
  EXPECT_EQ(pointBoxDistance<double>({0.1, -0.2, 0.3}, half), 0.0);  // a corner
  EXPECT_NEAR(pointBoxDistance<double>({0.5, 0.0, 0.0}, half), 0.4, 1e-15);
  EXPECT_NEAR(pointBoxDistance<double>({0.4, -0.6, 0.0}, half), 0.5, 1e-15);  // 3-4-5 edge
}

TEST(CapsuleDistances, SegmentBoxDistanceMatchesSamplingOnRandomInput) {
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> coord(-1.0, 1.0);
  std::uniform_real_distribution<double> extent(0.0, 0.4);
  int touching = 0;
  for (int trial = 0; trial < 400; ++trial) {
    // Every fifth box is flat (a rectangle, as the table is used).
    const Eigen::Vector3d half(extent(rng), extent(rng), trial % 5 == 0 ? 0.0 : extent(rng));
    const Eigen::Vector3d a(coord(rng), coord(rng), coord(rng));
    const Eigen::Vector3d b(coord(rng), coord(rng), coord(rng));
    const double exact = segmentBoxDistance<double>(a, b, half);
    const double sampled = sampledSegmentBoxDistance(a, b, half);
    EXPECT_LE(exact, sampled + 1e-12) << "trial " << trial;
    EXPECT_GE(exact, sampled - (b - a).norm() / 40000.0 - 1e-12) << "trial " << trial;
    touching += exact == 0.0 ? 1 : 0;
  }
  EXPECT_GT(touching, 10);  // the random set covers intersecting segments too
}

TEST(CapsuleDistances, SegmentBoxDistanceEdgeCases) {
  const Eigen::Vector3d half(0.1, 0.1, 0.1);
  // Parallel to a face, offset along z: constant distance.
  EXPECT_NEAR(segmentBoxDistance<double>({-1, 0, 0.3}, {1, 0, 0.3}, half), 0.2, 1e-15);
  // Degenerate segment = a point.
  EXPECT_NEAR(segmentBoxDistance<double>({0.4, 0, 0}, {0.4, 0, 0}, half), 0.3, 1e-15);
  // Passing by a box edge diagonally: closest to the edge x = y = 0.1.
  EXPECT_NEAR(segmentBoxDistance<double>({0.4, 0, 0}, {0, 0.4, 0}, half), 0.1 * std::sqrt(2.0),
              1e-15);
  // Through the box.
  EXPECT_EQ(segmentBoxDistance<double>({-1, 0.05, 0.05}, {1, 0.05, 0.05}, half), 0.0);
}

TEST(CapsuleDistances, CapsuleBoxDistanceInAPosedBoxFrame) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> coord(-0.8, 0.8);
  for (int trial = 0; trial < 100; ++trial) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(coord(rng), coord(rng), coord(rng)) * 0.3;
    T.linear() = Eigen::Quaterniond::UnitRandom().toRotationMatrix();
    const Eigen::Vector3d size(0.1, 0.2, 0.3);
    CapsuleD c{{coord(rng), coord(rng), coord(rng)}, {coord(rng), coord(rng), coord(rng)}, 0.05};
    const Eigen::Isometry3d T_inv = T.inverse();
    const double sampled = sampledSegmentBoxDistance(T_inv * c.a, T_inv * c.b, 0.5 * size) - 0.05;
    EXPECT_NEAR(capsuleBoxDistance(c, size, T), sampled, (c.b - c.a).norm() / 40000.0 + 1e-12);
  }
}

TEST(CapsuleDistances, CapsuleSphereDistance) {
  const CapsuleD c{{0, 0, 0}, {1, 0, 0}, 0.1};
  EXPECT_NEAR(capsuleSphereDistance(c, Eigen::Vector3d(0.5, 0.5, 0), 0.2), 0.2, 1e-15);
  EXPECT_NEAR(capsuleSphereDistance(c, Eigen::Vector3d(1.5, 0, 0), 0.1), 0.3, 1e-15);
  EXPECT_NEAR(capsuleSphereDistance(c, Eigen::Vector3d(0.5, 0.25, 0), 0.2), -0.05, 1e-15);
}

}  // namespace
}  // namespace dangermap::kernels
