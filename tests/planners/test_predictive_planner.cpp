#include <gtest/gtest.h>

#include "dangermap/planners/predictive_planner.hpp"
#include "dangermap/planners/reactive_planner.hpp"
#include "planners_test_support.hpp"
#include "planning_scene_support.hpp"

namespace dangermap::planners {
namespace {

// Forearm at z = 0.485 pointing 46° either side of +x; the straight joint motion between
// them sweeps the forearm and wrist across +x.
Eigen::VectorXd sideA() {
  Eigen::VectorXd q(6);
  q << M_PI - 0.8, -1.2, 1.2, -1.6, -1.57, 0.0;
  return q;
}
Eigen::VectorXd sideB() {
  Eigen::VectorXd q(6);
  q << M_PI + 0.8, -1.2, 1.2, -1.6, -1.57, 0.0;
  return q;
}

// Every motion of the path free at four times the planning resolution, checked by FCL.
void expectFreeAtFineResolution(const RobotModel& model, const engine::MapReader& map,
                                const JointPath& path) {
  CollisionCheckerConfig fine;
  fine.motion_step_fraction = 0.125;
  const CollisionChecker checker(model, map, fine);
  ASSERT_EQ(checker.check(path.front(), CheckerBackend::kFcl), Contact::kNone);
  for (std::size_t i = 1; i < path.size(); ++i) {
    EXPECT_TRUE(checker.motionFree(path[i - 1], path[i], CheckerBackend::kFcl)) << i;
  }
}

// No waypoint of the returned path could go without raising its Eq. 4 (the arm stops at
// each): the direct motion is blocked or costs more, and so does every motion joining an
// inner waypoint's neighbours.
void expectNoRemovableWaypoint(const PredictivePlanner& planner, const JointPath& path) {
  const auto& checker = planner.checker();
  const auto& cost = planner.cost();
  if (path.size() <= 2) return;
  if (checker.motionFree(path.front(), path.back())) {
    EXPECT_GT(cost.motionCost(path.front(), path.back()).total(), cost.pathCost(path).total());
  }
  for (std::size_t i = 1; i + 1 < path.size(); ++i) {
    if (!checker.motionFree(path[i - 1], path[i + 1])) continue;
    EXPECT_GT(cost.motionCost(path[i - 1], path[i + 1]).total(),
              cost.motionCost(path[i - 1], path[i]).total() +
                  cost.motionCost(path[i], path[i + 1]).total())
        << "waypoint " << i << " of " << path.size();
  }
}

class PlannerTest : public ::testing::Test {
 protected:
  PlannerTest() : model_(RobotModel::fromFile(test::ur5UrdfPath())), map_({}) {}
  void addBox() { test::addOccupiedBox(map_, {0.35, -0.1, 0.0}, {0.7, 0.1, 0.45}); }
  RobotModel model_;
  engine::DangerMap map_;
};

TEST_F(PlannerTest, PathsAroundAStaticBoxAreFreeAndTheLeastCostIsReturned) {
  addBox();
  PredictivePlanner planner(model_, map_);
  ASSERT_FALSE(planner.checker().motionFree(sideA(), sideB()));
  for (int query = 0; query < 3; ++query) {
    const PlanResult r = planner.plan(sideA(), PlanningGoal::atJoints(sideB()));
    ASSERT_TRUE(r.ok()) << toString(r.status);
    EXPECT_LT((r.path.front() - sideA()).norm(), 1e-12);
    EXPECT_LT((r.path.back() - sideB()).norm(), 1e-12);
    expectFreeAtFineResolution(model_, map_, r.path);
    EXPECT_GE(r.solutions, 2);
    ASSERT_EQ(r.solution_costs.size(), static_cast<std::size_t>(r.solutions));
    for (double c : r.solution_costs) EXPECT_LE(r.cost.total(), c + 1e-12);
    // Smoothing never raises Eq. 4: the chosen path is no worse than the first raw solution.
    EXPECT_LE(r.cost.total(), r.first_solution_cost.total() + 1e-12);
    EXPECT_GT(r.planning_s, 0.0);
    EXPECT_GT(r.smoothing_s, 0.0);
  }
}

TEST_F(PlannerTest, HighDangerIsAvoidedWhenTheDetourIsCheaper) {
  // Fig. 4c: a band of danger across the straight motion at the forearm's height, which
  // the arm can pass under.
  test::addDangerBox(map_, {0.2, -0.45, 0.4}, {1.0, 0.45, 0.6}, 0.999f);
  // The danger-avoiding runs are limited in CPU time; under a sanitizer the same search
  // takes several times longer, so give them room (the query still stops at K solutions).
  PlannerConfig config;
  config.avoid_run_time_s = 0.5;
  config.planning_time_s = 10.0;
  PredictivePlanner planner(model_, map_, config);
  const CostSplit straight = planner.cost().motionCost(sideA(), sideB());
  ASSERT_GT(straight.danger, 0.05);
  const PlanResult r = planner.plan(sideA(), PlanningGoal::atJoints(sideB()));
  ASSERT_TRUE(r.ok()) << toString(r.status);
  std::printf("high: straight length %.3f danger %.3f; chosen length %.3f danger %.3f of %d\n",
              straight.length_m, straight.danger, r.cost.length_m, r.cost.danger, r.solutions);
  for (double c : r.solution_costs) std::printf("  solution %.3f\n", c);
  EXPECT_LT(r.cost.total(), straight.total());
  // Eq. 4 weighs a voxel at most 2× its length, so smoothing may still cut a corner of the
  // zone where that is cheaper; most of the danger is gone.
  EXPECT_LT(r.cost.danger, 0.6 * straight.danger);
}

TEST_F(PlannerTest, LowDangerIsCrossedWhenTheDetourCostsMore) {
  // Fig. 4b: the same band with a low cost: crossing it beats going round.
  test::addDangerBox(map_, {0.2, -0.45, 0.4}, {1.0, 0.45, 0.6}, 0.05f);
  PredictivePlanner planner(model_, map_);
  const CostSplit straight = planner.cost().motionCost(sideA(), sideB());
  const PlanResult r = planner.plan(sideA(), PlanningGoal::atJoints(sideB()));
  ASSERT_TRUE(r.ok()) << toString(r.status);
  std::printf("low: straight length %.3f danger %.3f; chosen length %.3f danger %.3f\n",
              straight.length_m, straight.danger, r.cost.length_m, r.cost.danger);
  EXPECT_LE(r.cost.total(), straight.total() + 1e-12);
  EXPECT_GT(r.cost.danger, 0.5 * straight.danger);
}

// remove_waypoints: the same queries (same seed, so the same path before the removal) with
// and without it, round the box and round a high-danger band, each planner kind.
TEST_F(PlannerTest, RemovingWaypointsLeavesNoneThatBuyNothingAndNeverRaisesTheCost) {
  int removed = 0;
  for (const bool danger_band : {false, true}) {
    engine::DangerMap map({});
    if (danger_band) {
      test::addDangerBox(map, {0.2, -0.45, 0.4}, {1.0, 0.45, 0.6}, 0.999f);
    } else {
      test::addOccupiedBox(map, {0.35, -0.1, 0.0}, {0.7, 0.1, 0.45});
    }
    for (const bool danger_objective : {true, false}) {
      PlannerConfig off;
      off.avoid_run_time_s = 0.5;
      off.planning_time_s = 10.0;
      off.danger_objective = danger_objective;
      PlannerConfig on = off;
      on.remove_waypoints = true;
      PredictivePlanner plain(model_, map, off), pruning(model_, map, on);
      for (int query = 0; query < 2; ++query) {
        const PlanResult a = plain.plan(sideA(), PlanningGoal::atJoints(sideB()));
        const PlanResult b = pruning.plan(sideA(), PlanningGoal::atJoints(sideB()));
        ASSERT_TRUE(a.ok() && b.ok());
        EXPECT_EQ(a.waypoints_removed, 0);
        EXPECT_EQ(b.path.size() + static_cast<std::size_t>(b.waypoints_removed), a.path.size());
        EXPECT_EQ(b.path.front(), a.path.front());
        EXPECT_EQ(b.path.back(), a.path.back());
        EXPECT_NEAR(b.cost.total(), pruning.cost().pathCost(b.path).total(), 1e-12);
        expectFreeAtFineResolution(model_, map, b.path);
        if (danger_objective) {
          EXPECT_LE(b.cost.total(), a.cost.total() + 1e-12);
          expectNoRemovableWaypoint(pruning, b.path);
        } else {
          EXPECT_LE(jointPathLength(b.path), jointPathLength(a.path) + 1e-12);
        }
        removed += b.waypoints_removed;
      }
    }
  }
  std::printf("waypoints removed over the 8 queries: %d\n", removed);
}

TEST_F(PlannerTest, CartesianGoalsAreReachedWithinTolerance) {
  addBox();
  PredictivePlanner planner(model_, map_);
  const Eigen::Isometry3d target = model_.toolPose(sideB());
  const PlanResult r = planner.plan(sideA(), PlanningGoal::atPose(target));
  ASSERT_TRUE(r.ok()) << toString(r.status);
  const Eigen::Isometry3d reached = model_.toolPose(r.path.back());
  EXPECT_LE((reached.translation() - target.translation()).norm(), 0.01);
  EXPECT_LE(Eigen::AngleAxisd(reached.linear().transpose() * target.linear()).angle(), 0.1);
  EXPECT_LE(r.tool_position_error_m, 0.01);
  expectFreeAtFineResolution(model_, map_, r.path);
}

TEST_F(PlannerTest, UnreachableOrCollidingGoalsFailClearly) {
  addBox();
  PredictivePlanner planner(model_, map_);
  Eigen::Isometry3d far = Eigen::Isometry3d::Identity();
  far.translation() = Eigen::Vector3d(2.0, 0.0, 0.3);
  EXPECT_EQ(planner.plan(sideA(), PlanningGoal::atPose(far)).status, PlanStatus::kGoalUnreachable);
  Eigen::VectorXd into_box = sideA();
  into_box(0) = M_PI;
  EXPECT_EQ(planner.plan(sideA(), PlanningGoal::atJoints(into_box)).status,
            PlanStatus::kGoalInCollision);
  EXPECT_EQ(planner.plan(into_box, PlanningGoal::atJoints(sideA())).status,
            PlanStatus::kStartInCollision);
  Eigen::VectorXd beyond = sideA();
  beyond(2) = 4.0;  // elbow limit ±π
  EXPECT_EQ(planner.plan(sideA(), PlanningGoal::atJoints(beyond)).status,
            PlanStatus::kGoalOutOfLimits);
  // A goal the box encloses completely: no solution within a short budget, no hang.
  engine::DangerMap cage({});
  test::addOccupiedBox(cage, {0.35, -0.6, 0.0}, {0.45, 0.6, 1.2}, 0);
  test::addOccupiedBox(cage, {-0.6, 0.35, 0.0}, {0.6, 0.45, 1.2}, 1);
  test::addOccupiedBox(cage, {-0.6, -0.45, 0.0}, {0.6, -0.35, 1.2}, 2);
  test::addOccupiedBox(cage, {-0.45, -0.6, 0.0}, {-0.35, 0.6, 1.2}, 3);
  test::addOccupiedBox(cage, {-0.6, -0.6, 1.15}, {0.6, 0.6, 1.25}, 4);
  PlannerConfig quick;
  quick.planning_time_s = 0.2;
  PredictivePlanner caged(model_, cage, quick);
  Eigen::VectorXd home(6);
  home << 0.0, -M_PI / 2, 0.0, -M_PI / 2, 0.0, 0.0;
  Eigen::VectorXd outside(6);
  outside << 0.0, -0.4, 0.3, -1.5, -1.57, 0.0;
  ASSERT_TRUE(caged.checker().isFree(home));
  const PlanResult r = caged.plan(home, PlanningGoal::atJoints(outside));
  EXPECT_NE(r.status, PlanStatus::kSuccess);
  EXPECT_TRUE(r.path.empty());
}

TEST_F(PlannerTest, ReactivePlannerIgnoresDangerAndDetectsABlockedRemainder) {
  test::addDangerBox(map_, {0.35, -0.15, 0.0}, {0.9, 0.15, 1.1}, 0.999f);
  ReactivePlanner reactive(model_, map_);
  const PlanResult r = reactive.plan(sideA(), PlanningGoal::atJoints(sideB()));
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r.path.size(), 2u);  // danger ignored: the straight motion
  EXPECT_FALSE(reactive.remainingPathBlocked(r.path, sideA(), 1).has_value());
  // A box appears on the path: the remainder is blocked, and replanning goes round it.
  addBox();
  ReactivePlanner now(model_, map_);
  const auto blocked = now.remainingPathBlocked(r.path, sideA(), 1);
  ASSERT_TRUE(blocked.has_value());
  EXPECT_EQ(blocked->waypoint, 1u);
  EXPECT_LT(blocked->free_fraction, 0.5);
  const PlanResult again = now.plan(sideA(), PlanningGoal::atJoints(sideB()));
  ASSERT_TRUE(again.ok());
  EXPECT_FALSE(now.remainingPathBlocked(again.path, sideA(), 1).has_value());
  expectFreeAtFineResolution(model_, map_, again.path);
}

}  // namespace
}  // namespace dangermap::planners
