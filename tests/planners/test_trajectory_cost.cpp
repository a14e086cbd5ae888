#include <gtest/gtest.h>

#include <random>

#include "dangermap/kernels/ray_traversal.hpp"
#include "dangermap/planners/trajectory_cost.hpp"
#include "planners_test_support.hpp"
#include "planning_scene_support.hpp"

namespace dangermap::planners {
namespace {

// Dense brute force of Eq. 4 on the same body points and states: every polyline segment cut
// into `pieces`, each piece's length times the cost of the voxel holding its midpoint.
CostSplit bruteForce(const TrajectoryCost& cost, const engine::MapReader& map,
                     const Eigen::VectorXd& q0, const Eigen::VectorXd& q1, int states, int pieces) {
  CostSplit sum;
  std::vector<Eigen::Vector3d> prev, cur;
  cost.bodyPoints(q0, prev);
  for (int k = 1; k <= states; ++k) {
    cost.bodyPoints(q0 + (static_cast<double>(k) / states) * (q1 - q0), cur);
    for (std::size_t p = 0; p < cur.size(); ++p) {
      const Eigen::Vector3d d = cur[p] - prev[p];
      sum.length_m += d.norm();
      for (int i = 0; i < pieces; ++i) {
        const Eigen::Vector3d mid = prev[p] + ((i + 0.5) / pieces) * d;
        sum.danger += d.norm() / pieces * map.costAt(mid);
      }
    }
    prev.swap(cur);
  }
  sum.length_m /= static_cast<double>(cur.size());
  sum.danger /= static_cast<double>(cur.size());
  return sum;
}

// Eq. 4 on the same body points and states with the exact voxel spans of
// kernels::segmentVoxelSpans for every segment of every point (no shortcuts).
CostSplit spanReference(const TrajectoryCost& cost, const engine::MapReader& map,
                        const Eigen::VectorXd& q0, const Eigen::VectorXd& q1) {
  const int n = cost.motionSteps(q0, q1);
  const kernels::Grid grid(map.resolution());
  CostSplit sum;
  std::vector<Eigen::Vector3d> prev, cur;
  std::vector<kernels::VoxelSpan> spans;
  cost.bodyPoints(q0, prev);
  for (int k = 1; k <= n; ++k) {
    cost.bodyPoints(k == n ? q1 : Eigen::VectorXd(q0 + (static_cast<double>(k) / n) * (q1 - q0)),
                    cur);
    for (std::size_t p = 0; p < cur.size(); ++p) {
      sum.length_m += (cur[p] - prev[p]).norm();
      spans.clear();
      kernels::segmentVoxelSpans(prev[p], cur[p], grid, spans);
      for (const auto& sp : spans) {
        sum.danger += sp.length_m * map.costAt(kernels::keyToPoint(sp.key, map.resolution()));
      }
    }
    prev.swap(cur);
  }
  sum.length_m /= static_cast<double>(cur.size());
  sum.danger /= static_cast<double>(cur.size());
  return sum;
}

class TrajectoryCostTest : public ::testing::Test {
 protected:
  TrajectoryCostTest() : model_(RobotModel::fromFile(test::ur5UrdfPath())), map_({}) {}
  RobotModel model_;
  engine::DangerMap map_;
};

TEST_F(TrajectoryCostTest, BodyPointsCoverEveryCapsuleAsDocumented) {
  const TrajectoryCost cost(model_, map_);
  std::size_t expected = 0;
  for (const auto& lc : model_.collisionModel()) {
    const double len = (lc.capsule.b - lc.capsule.a).norm();
    expected += static_cast<std::size_t>(std::max(2, int(std::ceil(len / 0.025)) + 1)) * 5 + 2;
  }
  EXPECT_EQ(cost.bodyPointCount(), expected);
  std::mt19937 rng(1);
  const Eigen::VectorXd q = test::randomJoints(model_, rng);
  std::vector<Eigen::Vector3d> pts;
  cost.bodyPoints(q, pts);
  const auto caps = model_.collisionCapsules(q);
  for (const auto& p : pts) {  // every point on or inside some capsule
    double best = 1e9;
    for (const auto& c : caps) best = std::min(best, kernels::capsulePointDistance(c, p));
    EXPECT_LE(best, 1e-9);
  }
}

TEST_F(TrajectoryCostTest, MatchesDenseBruteForce) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-0.8, 0.8);
  std::uniform_real_distribution<float> c(0.05f, 0.999f);
  for (int zone = 0; zone < 6; ++zone) {
    const Eigen::Vector3d lo(u(rng), u(rng), std::abs(u(rng)));
    test::addDangerBox(map_, lo, lo + Eigen::Vector3d(0.3, 0.3, 0.3), c(rng));
  }
  const TrajectoryCost cost(model_, map_);
  ASSERT_GT(cost.costedVoxelCount(), 100u);
  int with_danger = 0;
  for (int trial = 0; trial < 8; ++trial) {
    const Eigen::VectorXd q0 = test::randomJoints(model_, rng);
    const Eigen::VectorXd q1 = q0 + 0.4 * (test::randomJoints(model_, rng) - q0);
    const CostSplit fast = cost.motionCost(q0, q1);
    const CostSplit ref = bruteForce(cost, map_, q0, q1, cost.motionSteps(q0, q1), 100);
    EXPECT_NEAR(fast.length_m, ref.length_m, 1e-9 * (1.0 + ref.length_m));
    EXPECT_NEAR(fast.danger, ref.danger, 0.01 * ref.danger + 1e-4) << trial;
    with_danger += ref.danger > 1e-3;
    // Four times finer in time: the polyline approximation of each point's arc converges.
    const CostSplit fine = bruteForce(cost, map_, q0, q1, 4 * cost.motionSteps(q0, q1), 25);
    EXPECT_NEAR(fast.length_m, fine.length_m, 0.01 * fine.length_m);
    EXPECT_NEAR(fast.danger, fine.danger, 0.05 * fine.danger + 2e-3) << trial;
  }
  EXPECT_GE(with_danger, 3);  // the check exercised costed voxels
}

TEST_F(TrajectoryCostTest, MatchesTheVoxelSpanReference) {
  // The cost's own voxel walk, its skipping of points far from costed voxels and of steps
  // inside uniform danger, against every segment walked by kernels::segmentVoxelSpans: a
  // small zone (most of the body far from it), uneven costs, and both samplings.
  std::mt19937 rng(23);
  std::uniform_real_distribution<float> c(0.05f, 0.999f);
  test::addDangerBox(map_, {0.3, -0.3, 0.3}, {0.6, 0.0, 0.6}, 0.4f);
  test::forEachVoxelIn(map_, {0.2, 0.0, 0.1}, {0.7, 0.4, 0.7}, [&](const kernels::VoxelKey& k) {
    if (rng() % 3 == 0) map_.setCost(k, c(rng), 1.0);
  });
  for (const TrajectoryCostConfig& cfg : {TrajectoryCostConfig{}, {1.0, 0, true, 0.0, 0.9}}) {
    const TrajectoryCost cost(model_, map_, cfg);
    int with_danger = 0;
    for (int trial = 0; trial < 12; ++trial) {
      Eigen::VectorXd q0(6), q1(6);
      q0 << M_PI - 0.8, -1.2, 1.2, -1.6, -1.57, 0.0;
      q1 << M_PI + 0.8, -1.2, 1.2, -1.6, -1.57, 0.0;
      const Eigen::VectorXd r = test::randomJoints(model_, rng);
      q0 += 0.1 * (r - q0);
      q1 += 0.1 * (test::randomJoints(model_, rng) - q1);
      const CostSplit fast = cost.motionCost(q0, q1);
      const CostSplit ref = spanReference(cost, map_, q0, q1);
      EXPECT_NEAR(fast.length_m, ref.length_m, 1e-12 * ref.length_m) << trial;
      EXPECT_NEAR(fast.danger, ref.danger, 1e-9 * (ref.danger + 1e-3)) << trial;
      with_danger += ref.danger > 1e-3;
    }
    EXPECT_GE(with_danger, 6);
  }
}

TEST_F(TrajectoryCostTest, BoundedPathCostIsThePathCostOrALowerBoundAboveTheBound) {
  std::mt19937 rng(9);
  test::addDangerBox(map_, {0.2, -0.45, 0.4}, {1.0, 0.45, 0.6}, 0.7f);
  const TrajectoryCost cost(model_, map_);
  for (int trial = 0; trial < 6; ++trial) {
    std::vector<Eigen::VectorXd> path = {test::randomJoints(model_, rng)};
    for (int i = 0; i < 3; ++i) {
      path.push_back(path.back() + 0.2 * (test::randomJoints(model_, rng) - path.back()));
    }
    const CostSplit exact = cost.pathCost(path);
    const auto at = cost.pathCostWithin(path, exact.total());
    ASSERT_TRUE(at.has_value());
    EXPECT_EQ(at->length_m, exact.length_m);  // bit for bit
    EXPECT_EQ(at->danger, exact.danger);
    EXPECT_TRUE(cost.pathCostWithin(path, 2.0 * exact.total()).has_value());
    for (double f : {0.999, 0.9, 0.5, 0.0}) {
      double at_least = -1.0;
      EXPECT_FALSE(cost.pathCostWithin(path, f * exact.total(), &at_least).has_value()) << f;
      EXPECT_GT(at_least, f * exact.total());
      EXPECT_LE(at_least, exact.total() * (1.0 + 1e-12));
    }
  }
}

TEST_F(TrajectoryCostTest, UniformDangerScalesTheLength) {
  // Every body point in a voxel of cost 0.5 for the whole motion: danger = 0.5 · length.
  test::addDangerBox(map_, {-1.2, -1.2, -0.3}, {1.2, 1.2, 1.3}, 0.5f);
  const TrajectoryCost cost(model_, map_);
  Eigen::VectorXd q0(6), q1(6);
  q0 << 0.3, -1.2, 1.0, -1.4, -1.57, 0.0;
  q1 << 1.4, -1.6, 0.6, -1.0, -1.2, 0.5;
  const CostSplit s = cost.motionCost(q0, q1);
  EXPECT_GT(s.length_m, 0.1);
  EXPECT_NEAR(s.danger, 0.5 * s.length_m, 1e-6 * s.length_m);
  EXPECT_NEAR(s.total(), 1.5 * s.length_m, 1e-6 * s.length_m);
  // A path's cost is the sum of its motions'.
  const Eigen::VectorXd qm = 0.5 * (q0 + q1);
  const CostSplit p = cost.pathCost({q0, qm, q1});
  EXPECT_NEAR(p.total(), cost.motionCost(q0, qm).total() + cost.motionCost(qm, q1).total(), 1e-12);
}

TEST_F(TrajectoryCostTest, BoundedAndCumulativeEvaluationsAgreeWithMotionCost) {
  // What the cost-aware shortcuts rely on: the bounded evaluation is motionCost until it
  // stops, its cumulative values are the costs of the motions to each sample state, and the
  // lower bound is one.
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.8, 0.8);
  for (int zone = 0; zone < 4; ++zone) {
    const Eigen::Vector3d lo(u(rng), u(rng), std::abs(u(rng)));
    test::addDangerBox(map_, lo, lo + Eigen::Vector3d(0.4, 0.4, 0.3), 0.2f + 0.2f * zone);
  }
  const TrajectoryCost cost(model_, map_);
  for (int trial = 0; trial < 6; ++trial) {
    const Eigen::VectorXd q0 = test::randomJoints(model_, rng);
    const Eigen::VectorXd q1 = q0 + 0.5 * (test::randomJoints(model_, rng) - q0);
    const double total = cost.motionCost(q0, q1).total();
    std::vector<double> cumulative;
    EXPECT_EQ(cost.motionCostWithin(q0, q1, total, &cumulative), total);
    const int n = cost.motionSteps(q0, q1);
    ASSERT_EQ(cumulative.size(), static_cast<std::size_t>(n) + 1);
    EXPECT_EQ(cumulative.front(), 0.0);
    EXPECT_EQ(cumulative.back(), total);
    for (int k = 1; k <= n; ++k) EXPECT_GE(cumulative[k], cumulative[k - 1]);
    for (int k : {1, n / 3, n / 2, n - 1}) {
      if (k < 1 || k >= n) continue;
      const Eigen::VectorXd qk = q0 + (static_cast<double>(k) / n) * (q1 - q0);
      ASSERT_EQ(cost.motionSteps(q0, qk), k);
      EXPECT_NEAR(cost.motionCost(q0, qk).total(), cumulative[k], 1e-12) << trial << " " << k;
      EXPECT_NEAR(cost.motionCost(qk, q1).total(), total - cumulative[k], 1e-12) << trial;
    }
    // Stopping early: a value above the bound, reached before the end.
    const double bound = 0.5 * total;
    const double stopped = cost.motionCostWithin(q0, q1, bound);
    EXPECT_GT(stopped, bound);
    EXPECT_LE(stopped, total + 1e-12);
    EXPECT_LE(cost.motionCostLowerBound(q0, q1), cost.motionCost(q0, q1).length_m + 1e-12);
    EXPECT_GT(cost.motionCostLowerBound(q0, q1), 0.0);
  }
}

TEST_F(TrajectoryCostTest, NoDangerWithoutCostedVoxels) {
  const TrajectoryCost cost(model_, map_);
  Eigen::VectorXd q0 = Eigen::VectorXd::Zero(6), q1 = Eigen::VectorXd::Constant(6, 0.5);
  const CostSplit s = cost.motionCost(q0, q1);
  EXPECT_EQ(s.danger, 0.0);
  EXPECT_GT(s.length_m, 0.0);
  EXPECT_EQ(cost.motionCost(q0, q0).total(), 0.0);
}

}  // namespace
}  // namespace dangermap::planners
