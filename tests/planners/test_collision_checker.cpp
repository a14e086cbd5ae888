#include <gtest/gtest.h>

#include <random>

#include "dangermap/error.hpp"
#include "dangermap/planners/collision_checker.hpp"
#include "planners_test_support.hpp"
#include "planning_scene_support.hpp"

namespace dangermap::planners {
namespace {

using test::addOccupiedBox;

// Arm stretched out along +x, tilted up by 0.3 rad: the forearm runs from (0.41, 0.02, 0.22)
// to (0.78, 0.02, 0.33).
Eigen::VectorXd stretched() {
  Eigen::VectorXd q(6);
  q << M_PI, -0.3, 0.0, -1.27, 0.0, 0.0;
  return q;
}

// The classic "up" pose: upper arm and forearm vertical.
Eigen::VectorXd upright() {
  Eigen::VectorXd q(6);
  q << 0.0, -M_PI / 2, 0.0, -M_PI / 2, 0.0, 0.0;
  return q;
}

class CollisionCheckerTest : public ::testing::Test {
 protected:
  CollisionCheckerTest() : model_(RobotModel::fromFile(test::ur5UrdfPath())), map_({}) {}
  // Clutter in the reach of the arm: two boxes and `voxels` single voxels scattered (drawn
  // from rng), none around the base and shoulder, which every configuration occupies.
  void addClutter(std::mt19937& rng, std::size_t voxels) {
    addOccupiedBox(map_, {0.3, -0.1, 0.0}, {0.5, 0.1, 0.4}, 0);
    addOccupiedBox(map_, {-0.5, 0.3, 0.2}, {-0.3, 0.6, 0.5}, 1);
    engine::FrameUpdate scatter;
    scatter.camera_id = 2;
    scatter.stamp_s = 1.0;
    std::uniform_real_distribution<double> u(-0.9, 0.9);
    while (scatter.occupied.size() < voxels) {
      const Eigen::Vector3d p(u(rng), u(rng), u(rng) + 0.5);
      if (p.head<2>().norm() > 0.3) scatter.occupied.push_back(map_.keyOf(p));
    }
    map_.apply(scatter);
  }

  RobotModel model_;
  engine::DangerMap map_;
};

TEST_F(CollisionCheckerTest, KnownFreeAndCollidingConfigurations) {
  // A box around where the stretched arm's forearm passes, nowhere near the upright arm.
  addOccupiedBox(map_, {0.45, -0.25, 0.0}, {0.65, 0.1, 0.3});
  const CollisionChecker checker(model_, map_);
  ASSERT_GT(checker.obstacleVoxelCount(), 0u);
  for (auto backend : {CheckerBackend::kFast, CheckerBackend::kFcl}) {
    EXPECT_EQ(checker.check(upright(), backend), Contact::kNone) << int(backend);
    EXPECT_EQ(checker.check(stretched(), backend), Contact::kMap) << int(backend);
    // Elbow folded down through the table.
    Eigen::VectorXd table(6);
    table << M_PI, 0.5, 0.0, 0.0, 0.0, 0.0;
    EXPECT_EQ(checker.check(table, backend), Contact::kWorkcell) << int(backend);
    // Elbow folded fully back: the forearm lies on the upper arm (non-adjacent wrist links
    // hit the upper arm).
    Eigen::VectorXd folded(6);
    folded << 0.0, -M_PI / 2, 3.1, 0.0, 0.0, 0.0;
    EXPECT_EQ(checker.check(folded, backend), Contact::kSelf) << int(backend);
  }
}

TEST_F(CollisionCheckerTest, AdjacentLinksAreNeverSelfPairs) {
  const CollisionChecker checker(model_, map_);
  const auto& bodies = checker.sweepBound().capsuleBodies();
  ASSERT_FALSE(checker.selfPairs().empty());
  for (const auto& [i, j] : checker.selfPairs()) {
    EXPECT_GT(std::abs(bodies[static_cast<std::size_t>(i)] - bodies[static_cast<std::size_t>(j)]),
              1);
  }
  // The upright home pose is free of self contacts.
  EXPECT_EQ(checker.check(upright()), Contact::kNone);
}

TEST_F(CollisionCheckerTest, FastPathNeverFreeWhereFclCollides) {
  std::mt19937 rng(7);
  addClutter(rng, 300);
  // The map part alone (no early exit on the table or the links), then everything.
  CollisionCheckerConfig map_only;
  map_only.check_self = false;
  map_only.check_workcell = false;
  for (const auto& cfg : {map_only, CollisionCheckerConfig{}}) {
    const CollisionChecker checker(model_, map_, cfg);
    int fcl_collisions = 0, conservative = 0, missed = 0;
    const int n = cfg.check_self ? 20000 : 100000;
    for (int i = 0; i < n; ++i) {
      const Eigen::VectorXd q = test::randomJoints(model_, rng);
      const bool fast = checker.check(q, CheckerBackend::kFast) != Contact::kNone;
      const bool fcl = checker.check(q, CheckerBackend::kFcl) != Contact::kNone;
      fcl_collisions += fcl;
      conservative += fast && !fcl;
      missed += !fast && fcl;
    }
    EXPECT_EQ(missed, 0);
    EXPECT_GT(fcl_collisions, n / 10);        // the test exercises collisions
    EXPECT_LT(fcl_collisions, n * 95 / 100);  // and free configurations
    EXPECT_LT(conservative, n / 100);         // conservative only within the 1 mm margin
    std::printf(
        "fast vs FCL (%s) over %d configurations: %d FCL collisions, %d conservative, "
        "%d missed\n",
        cfg.check_self ? "all" : "map only", n, fcl_collisions, conservative, missed);
  }
}

TEST_F(CollisionCheckerTest, MotionStepsMoveNoPointMoreThanHalfAVoxel) {
  const CollisionChecker checker(model_, map_);
  std::mt19937 rng(3);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::VectorXd q0 = test::randomJoints(model_, rng);
    const Eigen::VectorXd q1 = q0 + 0.3 * (test::randomJoints(model_, rng) - q0);
    const int n = checker.motionSteps(q0, q1);
    // Dense reference: the largest displacement of any capsule end point between steps.
    double worst = 0.0;
    auto prev = model_.collisionCapsules(q0);
    for (int k = 1; k <= n; ++k) {
      const auto cur = model_.collisionCapsules(q0 + (static_cast<double>(k) / n) * (q1 - q0));
      for (std::size_t c = 0; c < cur.size(); ++c) {
        worst = std::max({worst, (cur[c].a - prev[c].a).norm(), (cur[c].b - prev[c].b).norm()});
      }
      prev = cur;
    }
    EXPECT_LE(worst, 0.5 * map_.resolution()) << trial;
  }
}

TEST_F(CollisionCheckerTest, MotionCheckAgreesWithCheckingEveryState) {
  // The fast motion check skips states that the margins of a checked state prove free; its
  // answer (and the last free fraction) must be that of checking every state in order.
  std::mt19937 rng(17);
  addClutter(rng, 150);
  CollisionCheckerConfig padded;
  padded.padding_m = 0.02;
  padded.map_clearance_m = 0.03;
  CollisionCheckerConfig map_only;
  map_only.check_self = false;
  map_only.check_workcell = false;
  std::uniform_real_distribution<double> scale(0.01, 0.4);
  for (const auto& cfg : {CollisionCheckerConfig{}, padded, map_only}) {
    const CollisionChecker checker(model_, map_, cfg);
    int free = 0, blocked = 0;
    for (int trial = 0; trial < 1500; ++trial) {
      Eigen::VectorXd q0 = test::randomJoints(model_, rng);
      while (!checker.isFree(q0)) q0 = test::randomJoints(model_, rng);
      const Eigen::VectorXd q1 = q0 + scale(rng) * (test::randomJoints(model_, rng) - q0);
      const int n = checker.motionSteps(q0, q1);
      int first = 0;  // first colliding state, 0: none
      for (int k = 1; k <= n && first == 0; ++k) {
        const Eigen::VectorXd q = k == n ? q1 : Eigen::VectorXd(q0 + (double(k) / n) * (q1 - q0));
        if (!checker.isFree(q)) first = k;
      }
      double fraction = -1.0;
      const bool fast = checker.motionFree(q0, q1, fraction);
      ASSERT_EQ(fast, first == 0) << trial;
      ASSERT_EQ(checker.motionFree(q0, q1), first == 0) << trial;
      EXPECT_EQ(fraction, first == 0 ? 1.0 : double(first - 1) / n) << trial;
      (first == 0 ? free : blocked) += 1;
    }
    std::printf("motion check vs every state: %d free, %d blocked motions\n", free, blocked);
    EXPECT_GT(free, 150);
    EXPECT_GT(blocked, 150);
  }
}

TEST_F(CollisionCheckerTest, MotionThroughABoxIsBlocked) {
  // The forearm of a and b lies at z = 0.485 (wrist below it); the pan sweep between them
  // passes over +x, through the box.
  addOccupiedBox(map_, {0.35, -0.1, 0.0}, {0.7, 0.1, 0.45});
  const CollisionChecker checker(model_, map_);
  Eigen::VectorXd a(6), b(6);
  a << M_PI - 0.8, -1.2, 1.2, -1.6, -1.57, 0.0;
  b << M_PI + 0.8, -1.2, 1.2, -1.6, -1.57, 0.0;
  ASSERT_TRUE(checker.isFree(a));
  ASSERT_TRUE(checker.isFree(b));
  double last_free = 0.0;
  EXPECT_FALSE(checker.motionFree(a, b, last_free));
  EXPECT_GT(last_free, 0.0);
  EXPECT_LT(last_free, 0.5);
  EXPECT_FALSE(checker.motionFree(a, b, CheckerBackend::kFcl));
  // Above the box the same sweep is free.
  Eigen::VectorXd c = a, d = b;
  c(1) = d(1) = -1.5;
  c(2) = d(2) = 0.9;
  EXPECT_TRUE(checker.isFree(c));
  EXPECT_TRUE(checker.motionFree(c, d));
}

TEST_F(CollisionCheckerTest, DangerVoxelsAreObstaclesOnlyWhenAsked) {
  test::addDangerBox(map_, {0.45, -0.25, 0.0}, {0.65, 0.1, 0.3}, 0.6f);
  EXPECT_EQ(CollisionChecker(model_, map_).check(stretched()), Contact::kNone);
  CollisionCheckerConfig cfg;
  cfg.obstacle_min_cost = 0.5f;
  EXPECT_EQ(CollisionChecker(model_, map_, cfg).check(stretched()), Contact::kMap);
  cfg.obstacle_min_cost = 0.7f;
  EXPECT_EQ(CollisionChecker(model_, map_, cfg).check(stretched()), Contact::kNone);
}

TEST_F(CollisionCheckerTest, BadConfigThrows) {
  CollisionCheckerConfig cfg;
  cfg.motion_step_fraction = 0.0;
  EXPECT_THROW({ const CollisionChecker c(model_, map_, cfg); }, Error);
  cfg = {};
  cfg.padding_m = -0.1;
  EXPECT_THROW({ const CollisionChecker c(model_, map_, cfg); }, Error);
}

}  // namespace
}  // namespace dangermap::planners
