// The supervisor: execution to a goal, the fail-safe paths (lost robot state, stale map,
// planner failure), the blocked-remainder replan, the reflex's back-track and escape, and
// determinism. The robot is a plain kinematic integrator of the commands (speed-limited,
// acceleration-limited), the map a synthetic DangerMap published every camera period.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <thread>
#include <tuple>

#include "dangermap/engine/danger_map.hpp"
#include "dangermap/error.hpp"
#include "dangermap/kernels/capsules.hpp"
#include "dangermap/planners/collision_checker.hpp"
#include "dangermap/planners/supervisor.hpp"
#include "planners_test_support.hpp"
#include "planning_scene_support.hpp"

namespace dangermap::planners {
namespace {

constexpr double kDt = 0.002;            // 500 Hz
constexpr double kMapPeriod = 1.0 / 30;  // one camera

// Integrates speedj/stopj commands with the command's acceleration on the leading axis.
struct KinematicArm {
  Eigen::VectorXd q, qd;
  void apply(const SupervisorCommand& c) {
    const Eigen::VectorXd target = c.stop ? Eigen::VectorXd::Zero(q.size()) : c.qd;
    const Eigen::VectorXd dv = target - qd;
    const double lead = dv.cwiseAbs().maxCoeff();
    const double max_dv = c.acceleration * kDt;
    qd += lead > max_dv ? Eigen::VectorXd(dv * (max_dv / lead)) : dv;
    q += qd * kDt;
  }
};

class SupervisorTest : public ::testing::Test {
 protected:
  SupervisorTest()
      : model_(RobotModel::fromFile(test::ur5UrdfPath())),
        map_(std::make_unique<engine::DangerMap>(engine::MapConfig{})) {
    q_start_.resize(6);
    q_start_ << -0.6, -1.6, 1.6, -1.6, -1.57, 0.0;
    q_goal_.resize(6);
    q_goal_ << 0.6, -1.6, 1.6, -1.6, -1.57, 0.0;
    arm_.q = q_start_;
    arm_.qd = Eigen::VectorXd::Zero(6);
  }

  static SupervisorConfig config(PlannerKind kind = PlannerKind::kPredictive) {
    SupervisorConfig c;
    c.planner = kind;
    c.planning.seed = 7;
    return c;
  }

  // One map update (camera 0 at `t`, occupied voxels `occupied`) published to `sup`.
  void publish(Supervisor& sup, double t, const std::vector<kernels::VoxelKey>& occupied = {}) {
    engine::FrameUpdate u;
    u.camera_id = 0;
    u.stamp_s = t;
    u.occupied = occupied;
    map_->apply(u);
    sup.onMap(map_->publish());
  }

  // Back to t = 0 with the arm at the start and an empty map.
  void reset() {
    map_ = std::make_unique<engine::DangerMap>(engine::MapConfig{});
    arm_.q = q_start_;
    arm_.qd = Eigen::VectorXd::Zero(6);
    t_ = 0.0;
    next_map_ = 0.0;
  }

  RobotFeedback feedback(double t) const {
    RobotFeedback fb;
    fb.valid = true;
    fb.stamp_s = t;
    fb.q = arm_.q;
    fb.qd = arm_.qd;
    return fb;
  }

  // Runs cycles from t_ to t_end with maps every camera period (if `maps`) and feedback;
  // `occupied(t)` gives the voxels occupied at t. Stops early when `until` holds.
  template <typename Occupied, typename Until>
  void run(Supervisor& sup, double t_end, bool maps, Occupied occupied, Until until) {
    while (t_ < t_end && !until()) {
      if (maps && t_ >= next_map_) {
        publish(sup, t_, occupied(t_));
        next_map_ += kMapPeriod;
      }
      last_ = sup.tick(t_, feedback(t_));
      arm_.apply(last_);
      t_ += kDt;
    }
  }
  void run(Supervisor& sup, double t_end, bool maps = true) {
    run(
        sup, t_end, maps, [](double) { return std::vector<kernels::VoxelKey>{}; },
        [] { return false; });
  }
  // Runs until the base joint turned `rad` towards the goal.
  void runUntilMoved(Supervisor& sup, double rad) {
    run(
        sup, 20.0, true, [](double) { return std::vector<kernels::VoxelKey>{}; },
        [&] { return arm_.q(0) - q_start_(0) >= rad; });
  }
  // Sets the goal and runs until the base joint turned 0.6 rad; returns the tool's position.
  Eigen::Vector3d startMoving(Supervisor& sup) {
    sup.setGoal(q_goal_, t_);
    runUntilMoved(sup, 0.6);
    EXPECT_EQ(sup.state(), SupervisorState::kExecuting);
    return model_.toolPose(arm_.q).translation();
  }
  void runToIdle(Supervisor& sup, double t_end) {
    run(
        sup, t_end, true, [](double) { return std::vector<kernels::VoxelKey>{}; },
        [&] { return sup.state() == SupervisorState::kIdle; });
  }

  std::vector<kernels::VoxelKey> boxKeys(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
    std::vector<kernels::VoxelKey> keys;
    test::forEachVoxelIn(*map_, lo, hi, [&](const kernels::VoxelKey& k) { keys.push_back(k); });
    return keys;
  }

  static bool sawTransition(const Supervisor& sup, SupervisorState to) {
    for (const auto& e : sup.events()) {
      if (e.to == to) return true;
    }
    return false;
  }

  RobotModel model_;
  std::unique_ptr<engine::DangerMap> map_;
  Eigen::VectorXd q_start_, q_goal_;
  KinematicArm arm_;
  SupervisorCommand last_;
  double t_ = 0.0;
  double next_map_ = 0.0;
};

TEST(SupervisorPieces, BacktrackPathCoversTheFractionBackwards) {
  std::vector<Eigen::VectorXd> executed;
  for (int i = 0; i <= 10; ++i) executed.push_back(Eigen::VectorXd::Constant(6, 0.1 * i));
  const double length = (executed.back() - executed.front()).norm();
  const JointPath back = Supervisor::backtrackPath(executed, 0.1, 0.01);
  ASSERT_GE(back.size(), 2u);
  EXPECT_TRUE(back.front().isApprox(executed.back()));
  EXPECT_NEAR((back.back() - executed.back()).norm(), 0.1 * length, 1e-9);
  // Back along the executed path, not past its start.
  EXPECT_LT(back.back()(0), executed.back()(0));
  EXPECT_GT(back.back()(0), executed.front()(0));
  EXPECT_TRUE(Supervisor::backtrackPath(executed, 0.1, 10.0).empty());  // too short to use
  EXPECT_TRUE(Supervisor::backtrackPath({executed[0]}, 0.1, 0.0).empty());
}

TEST_F(SupervisorTest, EscapeVelocityMovesTheBodyPointAlongTheDirection) {
  const int link = model_.toolLink();
  const Eigen::Vector3d p_link(0.0, 0.0, 0.02);
  Eigen::VectorXd qd_max = Eigen::VectorXd::Constant(6, 1.5);
  for (const Eigen::Vector3d& dir :
       {Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, -1, 0), Eigen::Vector3d(0, 0.6, 0.8)}) {
    const Eigen::VectorXd qd =
        Supervisor::escapeVelocity(model_, q_start_, link, p_link, dir, 0.3, qd_max);
    ASSERT_TRUE((qd.cwiseAbs().array() <= qd_max.array() + 1e-12).all());
    const double h = 1e-3;
    const Eigen::Vector3d p0 = model_.forwardKinematics(q_start_)[link] * p_link;
    const Eigen::Vector3d p1 = model_.forwardKinematics(q_start_ + h * qd)[link] * p_link;
    const Eigen::Vector3d v = (p1 - p0) / h;
    EXPECT_GT(v.normalized().dot(dir), 0.99) << dir.transpose();
    EXPECT_NEAR(v.norm(), 0.3, 0.03);
  }
}

TEST_F(SupervisorTest, ExecutesToTheGoalOnAFreeMap) {
  Supervisor sup(model_, config());
  sup.setGoal(q_goal_, t_);
  runToIdle(sup, 20.0);
  ASSERT_EQ(sup.state(), SupervisorState::kIdle);
  ASSERT_EQ(sup.motions().size(), 1u);
  const MotionRecord& m = sup.motions()[0];
  EXPECT_TRUE(m.reached);
  EXPECT_GT(m.executionTime(), 0.5);
  EXPECT_EQ(m.plans, 1);
  EXPECT_LT((arm_.q - q_goal_).cwiseAbs().maxCoeff(), 0.01);
  EXPECT_TRUE(last_.stop);
}

TEST_F(SupervisorTest, HoldsWithoutAMapAndStartsWhenOneArrives) {
  Supervisor sup(model_, config());
  sup.setGoal(q_goal_, t_);
  run(sup, 0.5, /*maps=*/false);
  EXPECT_EQ(sup.state(), SupervisorState::kHolding);
  EXPECT_EQ(sup.holdReason(), HoldReason::kNoMap);
  EXPECT_TRUE(last_.stop);
  EXPECT_LT((arm_.q - q_start_).norm(), 1e-12);  // never moved blind
  next_map_ = t_;
  runToIdle(sup, 20.0);
  EXPECT_TRUE(sup.motions()[0].reached);
}

TEST_F(SupervisorTest, StopsOnLostRobotStateAndResumesWhenItReturns) {
  Supervisor sup(model_, config());
  sup.setGoal(q_goal_, t_);
  run(sup, 0.6);
  ASSERT_EQ(sup.state(), SupervisorState::kExecuting);
  ASSERT_GT(arm_.qd.norm(), 0.1);
  // The state stops arriving: the supervisor is ticked with the last (aging) sample.
  RobotFeedback stale = feedback(t_);
  for (int i = 0; i < 200; ++i) {
    last_ = sup.tick(t_, stale);
    arm_.apply(last_);
    t_ += kDt;
  }
  EXPECT_EQ(sup.state(), SupervisorState::kStopped);
  EXPECT_TRUE(last_.stop);
  EXPECT_LT(arm_.qd.norm(), 1e-9);
  // Invalid feedback (connection down) also stops.
  RobotFeedback invalid;
  EXPECT_TRUE(sup.tick(t_, invalid).stop);
  // Back: it holds, replans from where it stopped and arrives.
  runToIdle(sup, 30.0);
  EXPECT_TRUE(sup.motions()[0].reached);
  EXPECT_GE(sup.motions()[0].plans, 2);
}

TEST_F(SupervisorTest, SlowsDownAndStopsOnAStaleMap) {
  const SupervisorConfig c = config();
  // The same motion twice (same seed): once with maps throughout, once with none after
  // t = 0.3 s. Between the slow-down and the stop time the second one covers clearly less
  // ground.
  const auto progress = [&](bool maps_after) {
    reset();
    Supervisor sup(model_, c);
    sup.setGoal(q_goal_, t_);
    run(sup, 0.3);
    EXPECT_EQ(sup.state(), SupervisorState::kExecuting);
    const double last_map = next_map_ - kMapPeriod;
    run(sup, last_map + c.map_slowdown_after_s, maps_after);
    const Eigen::VectorXd q1 = arm_.q;
    run(sup, last_map + c.map_stop_after_s - 0.01, maps_after);
    EXPECT_EQ(sup.state(), SupervisorState::kExecuting);
    return (arm_.q - q1).norm();
  };
  const double fresh = progress(true);
  const double stale = progress(false);
  EXPECT_LT(stale, 0.85 * fresh) << fresh;

  // Past map_stop_after_s it holds and commands a stop; fresh maps again resume it.
  reset();
  Supervisor sup(model_, c);
  sup.setGoal(q_goal_, t_);
  run(sup, 0.8);
  const double last_map = next_map_ - kMapPeriod;
  run(sup, last_map + c.map_stop_after_s + 0.3, /*maps=*/false);
  EXPECT_EQ(sup.state(), SupervisorState::kHolding);
  EXPECT_EQ(sup.holdReason(), HoldReason::kStaleMap);
  EXPECT_TRUE(last_.stop);
  EXPECT_EQ(last_.acceleration, c.stop_decel_rad_s2);  // an ordinary stop
  EXPECT_LT(arm_.qd.norm(), 1e-9);
  next_map_ = t_;
  runToIdle(sup, 30.0);
  EXPECT_TRUE(sup.motions()[0].reached);
}

TEST_F(SupervisorTest, HoldsOnPlannerFailureAndRetries) {
  SupervisorConfig c = config();
  Supervisor sup(model_, c);
  // An obstacle around the goal's tool position: every plan fails (goal in collision).
  const Eigen::Vector3d tool = model_.toolPose(q_goal_).translation();
  const auto box =
      boxKeys(tool - Eigen::Vector3d::Constant(0.12), tool + Eigen::Vector3d::Constant(0.12));
  sup.setGoal(q_goal_, t_);
  run(
      sup, 1.3, true, [&](double) { return box; }, [] { return false; });
  EXPECT_EQ(sup.state(), SupervisorState::kHolding);
  EXPECT_EQ(sup.holdReason(), HoldReason::kPlannerFailed);
  EXPECT_TRUE(last_.stop);
  EXPECT_LT((arm_.q - q_start_).norm(), 1e-12);
  EXPECT_GE(sup.motions()[0].plan_failures, 2);  // retried every hold_retry_s
  EXPECT_EQ(sup.motions()[0].plans, sup.motions()[0].plan_failures);
}

TEST_F(SupervisorTest, ReplansWhenTheRemainingPathBecomesBlocked) {
  // The remaining-path check's case: the reflex's rule for obstacles appearing near the arm
  // (tested in test_reflex and below) is off, so that the box stays the planner's business.
  SupervisorConfig c = config(PlannerKind::kReactive);
  c.reflex_monitor.new_obstacle_guard_m = 0.0;
  Supervisor sup(model_, c);
  sup.setGoal(q_goal_, t_);
  run(sup, 0.3);
  ASSERT_EQ(sup.state(), SupervisorState::kExecuting);
  // A box appears where the tool will be halfway.
  const JointPath path = sup.currentPath();
  const Eigen::Vector3d ahead =
      model_.toolPose(path.front() + 0.5 * (path.back() - path.front())).translation();
  const auto box =
      boxKeys(ahead - Eigen::Vector3d::Constant(0.07), ahead + Eigen::Vector3d::Constant(0.07));
  run(
      sup, 30.0, true, [&](double) { return box; },
      [&] { return sup.state() == SupervisorState::kIdle; });
  EXPECT_TRUE(sawTransition(sup, SupervisorState::kReplanning));
  EXPECT_GE(sup.motions()[0].replans, 1);
  EXPECT_LE(sup.motions()[0].plans, 4);  // the new path is not itself "blocked"
  EXPECT_TRUE(sup.motions()[0].reached);
}

// A cube of voxels (±6 cm) moving at `velocity` from `from`, from `start_s` until `stop_s`.
struct MovingBlob {
  Eigen::Vector3d from;
  Eigen::Vector3d velocity;
  double start_s;
  double stop_s = 1e9;
  Eigen::Vector3d centre(double t) const {
    return from + (std::min(t, stop_s) - start_s) * velocity;
  }
  std::vector<kernels::VoxelKey> at(const engine::MapReader& map, double t) const {
    if (t < start_s) return {};
    const Eigen::Vector3d c = centre(t);
    std::vector<kernels::VoxelKey> out;
    test::forEachVoxelIn(map, c - Eigen::Vector3d::Constant(0.06),
                         c + Eigen::Vector3d::Constant(0.06),
                         [&](const kernels::VoxelKey& k) { out.push_back(k); });
    return out;
  }
};

// Horizontal unit vector from the base axis through p.
Eigen::Vector3d outward(const Eigen::Vector3d& p) {
  return Eigen::Vector3d(p.x(), p.y(), 0.0).normalized();
}

// A static obstacle halfway back along the stretch the arm came (from q_start to q), and a
// fast one 0.5 m outward of the tool coming at it at 1.5 m/s.
struct WallAndBlob {
  std::vector<kernels::VoxelKey> wall;
  MovingBlob blob;
  std::vector<kernels::VoxelKey> at(const engine::MapReader& map, double t) const {
    auto keys = blob.at(map, t);
    keys.insert(keys.end(), wall.begin(), wall.end());
    return keys;
  }
};
WallAndBlob wallBehindAndBlobAtTool(const RobotModel& model, const engine::MapReader& map,
                                    const Eigen::VectorXd& q_start, const Eigen::VectorXd& q,
                                    double t) {
  WallAndBlob o;
  const Eigen::Vector3d behind = model.toolPose(q - 0.5 * (q - q_start)).translation();
  test::forEachVoxelIn(map, behind - Eigen::Vector3d::Constant(0.04),
                       behind + Eigen::Vector3d::Constant(0.04),
                       [&](const kernels::VoxelKey& k) { o.wall.push_back(k); });
  const Eigen::Vector3d tool = model.toolPose(q).translation();
  const Eigen::Vector3d out = outward(tool);
  o.blob = MovingBlob{tool + 0.5 * out, -1.5 * out, t};
  return o;
}

// The reflex tests switch the remaining-path check off, so that only the reflex reacts.
SupervisorConfig reflexOnly() {
  SupervisorConfig c;
  c.planning.seed = 7;
  c.check_remaining_path = false;
  return c;
}

TEST_F(SupervisorTest, ReflexBackTracksWhenTheStretchIsFree) {
  Supervisor sup(model_, reflexOnly());
  // Something fast comes at the tool from outside the arm's reach, where it has not been.
  const Eigen::Vector3d tool = startMoving(sup);
  const Eigen::Vector3d out = outward(tool);
  MovingBlob blob{tool + 0.5 * out, -1.5 * out, t_};
  const auto blobKeys = [&](double t) { return blob.at(*map_, t); };
  run(sup, t_ + 0.5, true, blobKeys, [&] { return sup.state() == SupervisorState::kBackTracking; });
  ASSERT_EQ(sup.state(), SupervisorState::kBackTracking);
  EXPECT_EQ(sup.motions()[0].reflex_activations, 1);
  EXPECT_EQ(sup.motions()[0].backtracks, 1);
  EXPECT_EQ(sup.motions()[0].escapes, 0);
  EXPECT_TRUE(sup.lastAssessment().reflexive);
  // It goes back: after braking, the base joint (the motion's main joint) ends the
  // back-track short of where the reflex fired.
  const double q0_at_reflex = arm_.q(0);
  blob.stop_s = t_;  // the obstacle stops where it is
  run(sup, t_ + 1.5, true, blobKeys, [&] { return sup.state() != SupervisorState::kBackTracking; });
  EXPECT_NE(sup.state(), SupervisorState::kBackTracking);
  EXPECT_EQ(sup.motions()[0].escapes, 0);
  EXPECT_LT(arm_.q(0), q0_at_reflex);
}

TEST_F(SupervisorTest, AnObstacleAppearingNearTheArmTripsTheReflexOnItsFirstMap) {
  Supervisor sup(model_, reflexOnly());
  // A hand-sized blob, still, appears 0.35 m beside the tool: no velocity yet, beyond the
  // 5 cm guard, but inside the new-obstacle guard.
  const Eigen::Vector3d tool = startMoving(sup);
  const MovingBlob blob{tool + 0.35 * outward(tool), Eigen::Vector3d::Zero(), t_};
  next_map_ = t_;
  const double appear_s = t_;
  run(
      sup, t_ + 0.5, true, [&](double t) { return blob.at(*map_, t); },
      [&] {
        return sup.state() == SupervisorState::kBackTracking ||
               sup.state() == SupervisorState::kEscaping;
      });
  EXPECT_TRUE(sup.state() == SupervisorState::kBackTracking ||
              sup.state() == SupervisorState::kEscaping);
  EXPECT_LE(t_ - appear_s, 2 * kDt + 1e-9);  // the tick that received the map
  const ObstacleRisk& w =
      sup.lastAssessment().obstacles[static_cast<std::size_t>(sup.lastAssessment().worst)];
  EXPECT_TRUE(w.by_new_obstacle_guard);
  EXPECT_GT(w.distance_m, 0.05);
  EXPECT_LT(w.distance_m, 0.3);
  EXPECT_EQ(sup.events().back().what.rfind("reflex (new obstacle): ", 0), 0u)
      << sup.events().back().what;
  // Without the rule the same blob waits for its velocity (and, at rest, never trips).
  reset();
  SupervisorConfig c = reflexOnly();
  c.reflex_monitor.new_obstacle_guard_m = 0.0;
  Supervisor plain(model_, c);
  const Eigen::Vector3d tool2 = startMoving(plain);
  const MovingBlob blob2{tool2 + 0.35 * outward(tool2), Eigen::Vector3d::Zero(), t_};
  run(
      plain, t_ + 0.2, true, [&](double t) { return blob2.at(*map_, t); }, [] { return false; });
  EXPECT_EQ(plain.motions()[0].reflex_activations, 0);
}

TEST_F(SupervisorTest, AFlickeringFragmentNearTheArmDoesNotTripTheReflex) {
  Supervisor sup(model_, reflexOnly());
  // Two voxels (a camera's flying pixels) 0.2 m beside the tool for three maps, then gone:
  // beyond the 5 cm guard, too small for the new-obstacle guard, no velocity.
  const Eigen::Vector3d tool = startMoving(sup);
  const kernels::VoxelKey k = map_->keyOf(tool + 0.2 * outward(tool));
  const std::vector<kernels::VoxelKey> fragment{k, {k.x, k.y, k.z + 1}};
  const double from_s = t_, to_s = t_ + 2.5 * kMapPeriod;
  next_map_ = t_;
  bool tracked = false;
  run(
      sup, t_ + 0.5, true,
      [&](double t) {
        return t >= from_s && t < to_s ? fragment : std::vector<kernels::VoxelKey>{};
      },
      [&] {
        tracked = tracked || !sup.tracker().obstacles().empty();
        return false;
      });
  EXPECT_TRUE(tracked);
  EXPECT_EQ(sup.motions()[0].reflex_activations, 0);
  EXPECT_FALSE(sawTransition(sup, SupervisorState::kBackTracking));
  EXPECT_FALSE(sawTransition(sup, SupervisorState::kEscaping));
}

TEST_F(SupervisorTest, ReflexEscapesAwayWhenTheBackTrackIsBlocked) {
  SupervisorConfig c = reflexOnly();
  c.backtrack_fraction = 0.8;  // the back-track would run through the wall below
  Supervisor sup(model_, c);
  sup.setGoal(q_goal_, t_);
  runUntilMoved(sup, 0.6);
  ASSERT_EQ(sup.state(), SupervisorState::kExecuting);
  WallAndBlob obstacles = wallBehindAndBlobAtTool(model_, *map_, q_start_, arm_.q, t_);
  MovingBlob& blob = obstacles.blob;
  const auto occupied = [&](double t) { return obstacles.at(*map_, t); };
  run(sup, t_ + 0.5, true, occupied, [&] { return sup.state() == SupervisorState::kEscaping; });
  ASSERT_EQ(sup.state(), SupervisorState::kEscaping);
  EXPECT_EQ(sup.motions()[0].escapes, 1);
  EXPECT_EQ(sup.motions()[0].backtracks, 0);
  // The obstacle stops where it is; the escape takes the body away from it.
  blob.stop_s = t_;
  const double before = sup.lastAssessment().min_distance_m;
  run(sup, t_ + 0.5, true, occupied, [&] { return sup.state() != SupervisorState::kEscaping; });
  EXPECT_GT(sup.lastAssessment().min_distance_m, before + 0.05);
}

TEST_F(SupervisorTest, AMapGoingStaleDuringAReflexStopsAsHardAsTheReflex) {
  SupervisorConfig c = reflexOnly();
  c.backtrack_fraction = 0.8;  // as above: the back-track runs through the wall, so it escapes
  // A map counts as stale soon enough that it happens while the escape (about 0.35 s) runs.
  c.map_slowdown_after_s = 0.1;
  c.map_stop_after_s = 0.15;
  Supervisor sup(model_, c);
  sup.setGoal(q_goal_, t_);
  runUntilMoved(sup, 0.6);
  const WallAndBlob obstacles = wallBehindAndBlobAtTool(model_, *map_, q_start_, arm_.q, t_);
  const auto occupied = [&](double t) { return obstacles.at(*map_, t); };
  run(sup, t_ + 0.5, true, occupied, [&] { return sup.state() == SupervisorState::kEscaping; });
  ASSERT_EQ(sup.state(), SupervisorState::kEscaping);
  // The cameras fall silent mid-escape: past map_stop_after_s the arm holds, braking at the
  // reflex's deceleration on every cycle until it is at rest.
  const double last_map = next_map_ - kMapPeriod;
  bool held = false;
  int weak_stops = 0;
  run(sup, last_map + c.map_stop_after_s + 0.5, /*maps=*/false, occupied, [&] {
    if (sup.state() == SupervisorState::kHolding) {
      held = true;
      EXPECT_EQ(sup.holdReason(), HoldReason::kStaleMap);
      if (!last_.stop || last_.acceleration != c.reflex_accel_rad_s2) ++weak_stops;
    }
    return false;
  });
  EXPECT_TRUE(held);
  // Held out of the escape itself: it never finished.
  for (const auto& e : sup.events()) EXPECT_EQ(e.what.find("escape done"), std::string::npos);
  EXPECT_EQ(weak_stops, 0);
  EXPECT_LT(arm_.qd.norm(), 1e-9);
}

TEST_F(SupervisorTest, ABlockedReflexHoldsStoppedWithoutCountingACycleAsAMove) {
  SupervisorConfig c = reflexOnly();
  // A guard wide enough that the slab below, beside the tool, keeps the arm reflexive at rest.
  c.reflex_monitor.guard_distance_m = 0.12;
  Supervisor sup(model_, c);
  const Eigen::Vector3d tool = startMoving(sup);
  const Eigen::Vector3d out = outward(tool);
  // A box round the tool: the back-track and every escape direction run through it.
  const auto cage =
      boxKeys(tool - Eigen::Vector3d::Constant(0.15), tool + Eigen::Vector3d::Constant(0.15));
  // Later only a slab outside the tool: still within the guard, and moving away from it is free.
  const Eigen::Vector3d slab_centre = tool + 0.16 * out;
  const auto slab = boxKeys(slab_centre - Eigen::Vector3d::Constant(0.05),
                            slab_centre + Eigen::Vector3d::Constant(0.05));
  bool freed = false;
  const auto occupied = [&](double) { return freed ? slab : cage; };
  next_map_ = t_;
  run(sup, t_ + 0.2, true, occupied, [&] { return sup.state() == SupervisorState::kHolding; });
  ASSERT_EQ(sup.state(), SupervisorState::kHolding);
  ASSERT_EQ(sup.holdReason(), HoldReason::kReflexBlocked);
  const double held_from = t_;
  // Held for 0.4 s (200 cycles), re-evaluating every cycle: a stop on every one, the arm at
  // rest once it has braked, and one blocked hold, not a move per cycle.
  int moving_commands = 0;
  double max_speed_after_braking = 0.0;
  run(sup, held_from + 0.4, true, occupied, [&] {
    if (!last_.stop) ++moving_commands;
    if (t_ - held_from > 0.15) {
      max_speed_after_braking = std::max(max_speed_after_braking, arm_.qd.cwiseAbs().maxCoeff());
    }
    return false;
  });
  EXPECT_EQ(sup.state(), SupervisorState::kHolding);
  EXPECT_EQ(sup.holdReason(), HoldReason::kReflexBlocked);
  EXPECT_EQ(moving_commands, 0);
  EXPECT_EQ(max_speed_after_braking, 0.0);
  const MotionRecord& m = sup.motions()[0];
  EXPECT_EQ(m.reflex_activations, 1);
  EXPECT_EQ(m.reflex_blocked, 1);
  EXPECT_EQ(m.escapes, 0);
  EXPECT_EQ(m.backtracks, 0);
  EXPECT_NEAR(m.reflex_blocked_s, t_ - held_from, 2 * kDt);
  // A direction comes free: one escape starts and the arm moves away from the slab.
  freed = true;
  const Eigen::VectorXd q_held = arm_.q;
  run(sup, t_ + 0.2, true, occupied, [&] { return sup.state() == SupervisorState::kEscaping; });
  ASSERT_EQ(sup.state(), SupervisorState::kEscaping);
  const double d_escape = sup.lastAssessment().min_distance_m;
  run(sup, t_ + 0.1, true, occupied, [] { return false; });
  EXPECT_EQ(sup.motions()[0].escapes, 1);
  EXPECT_EQ(sup.motions()[0].backtracks, 0);
  EXPECT_EQ(sup.motions()[0].reflex_blocked, 1);
  EXPECT_GT((arm_.q - q_held).cwiseAbs().maxCoeff(), 0.01);
  EXPECT_GT(sup.lastAssessment().min_distance_m, d_escape);
}

TEST_F(SupervisorTest, ThreadedPlanningHoldsTheArmUntilThePathArrivesThenReachesTheGoal) {
  SupervisorConfig c = config();
  c.threaded_planning = true;
  Supervisor sup(model_, c);
  sup.setGoal(q_goal_, t_);
  // The control loop keeps ticking (1 ms of wall time per 2 ms cycle) while the worker plans:
  // every command before the first path is a stop, and the arm does not move.
  int ticks_waiting = 0;
  run(
      sup, 30.0, true, [](double) { return std::vector<kernels::VoxelKey>{}; },
      [&] {
        if (sup.state() == SupervisorState::kExecuting || sup.state() == SupervisorState::kIdle) {
          return true;
        }
        ++ticks_waiting;
        EXPECT_TRUE(last_.stop);
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
        return false;
      });
  EXPECT_GT(ticks_waiting, 0);
  EXPECT_EQ(sup.state(), SupervisorState::kExecuting);
  EXPECT_LT((arm_.q - q_start_).norm(), 1e-9);
  runToIdle(sup, t_ + 30.0);
  ASSERT_EQ(sup.motions().size(), 1u);
  EXPECT_TRUE(sup.motions()[0].reached);
  EXPECT_LT((arm_.q - q_goal_).cwiseAbs().maxCoeff(), 0.02);
}

TEST_F(SupervisorTest, TheSameSeedGivesTheSameRun) {
  const auto runOnce = [&](std::uint32_t seed) {
    reset();
    SupervisorConfig c = config();
    c.planning.seed = seed;
    Supervisor sup(model_, c);
    const Eigen::Vector3d mid = model_.toolPose(0.5 * (q_start_ + q_goal_)).translation();
    const auto box =
        boxKeys(mid - Eigen::Vector3d(0.08, 0.08, 0.3), mid + Eigen::Vector3d(0.08, 0.08, 0.05));
    sup.setGoal(q_goal_, t_);
    run(
        sup, 30.0, true, [&](double) { return box; },
        [&] { return sup.state() == SupervisorState::kIdle; });
    EXPECT_TRUE(sup.motions()[0].reached);
    return std::make_tuple(sup.events().size(), sup.motions()[0].end_s, arm_.q);
  };
  const auto a = runOnce(11);
  const auto b = runOnce(11);
  EXPECT_EQ(std::get<0>(a), std::get<0>(b));
  EXPECT_EQ(std::get<1>(a), std::get<1>(b));
  EXPECT_EQ(std::get<2>(a), std::get<2>(b));  // bit for bit
}

// The clearance the supervisor's paths keep: an extra radius against obstacle voxels only.
TEST_F(SupervisorTest, MapClearanceWidensTheCapsulesAgainstObstaclesOnly) {
  CollisionCheckerConfig base;
  CollisionCheckerConfig wide = base;
  wide.map_clearance_m = 0.08;
  // On an empty map the table, floor and self checks are unchanged.
  {
    const CollisionChecker plain(model_, *map_, base);
    const CollisionChecker cleared(model_, *map_, wide);
    std::mt19937 rng(5);
    int workcell = 0;
    for (int i = 0; i < 300; ++i) {
      const Eigen::VectorXd q = test::randomJoints(model_, rng);
      EXPECT_EQ(plain.check(q), cleared.check(q));
      workcell += plain.check(q) == Contact::kWorkcell;
    }
    EXPECT_GT(workcell, 10);  // the sample did test the table
  }
  // A cube of voxels 3–6 cm from the body: free plainly, a collision with 8 cm clearance.
  const auto caps = model_.collisionCapsules(q_start_);
  const Eigen::Vector3d tool = model_.toolPose(q_start_).translation();
  const Eigen::Vector3d out = Eigen::Vector3d(tool.x(), tool.y(), 0.0).normalized();
  std::vector<kernels::VoxelKey> cube;
  for (double d = 0.05; d < 0.6; d += 0.005) {
    cube = boxKeys(tool + d * out - Eigen::Vector3d::Constant(0.05),
                   tool + d * out + Eigen::Vector3d::Constant(0.05));
    double gap = 1e9;
    for (const auto& k : cube) {
      const Eigen::Isometry3d T(Eigen::Translation3d(kernels::keyToPoint(k, 0.05)));
      for (const auto& c : caps) {
        gap = std::min(
            gap, kernels::capsuleBoxDistance<double>(c, Eigen::Vector3d(0.05, 0.05, 0.05), T));
      }
    }
    if (gap > 0.03 && gap < 0.06) break;
    cube.clear();
  }
  ASSERT_FALSE(cube.empty());
  engine::FrameUpdate u;
  u.stamp_s = 1.0;
  u.occupied = cube;
  map_->apply(u);
  const CollisionChecker plain(model_, *map_, base);
  const CollisionChecker cleared(model_, *map_, wide);
  for (const CheckerBackend b : {CheckerBackend::kFast, CheckerBackend::kFcl}) {
    EXPECT_EQ(plain.check(q_start_, b), Contact::kNone);
    EXPECT_EQ(cleared.check(q_start_, b), Contact::kMap);
  }
  CollisionCheckerConfig bad = base;
  bad.map_clearance_m = -0.1;
  EXPECT_THROW(bad.validate(), Error);
}

// Speed and separation monitoring alone (no reflex, no remaining-path check): the arm is
// headed for a still obstacle that appears on its way.
TEST_F(SupervisorTest, SpeedSeparationStopsTheArmShortOfAStillObstacleOnItsWay) {
  SupervisorConfig c = reflexOnly();
  c.reflex = false;
  for (const bool ssm : {false, true}) {
    SCOPED_TRACE(ssm ? "speed and separation monitoring" : "none");
    reset();
    c.speed_separation.enabled = ssm;
    Supervisor sup(model_, c);
    sup.setGoal(q_goal_, t_);
    runUntilMoved(sup, 0.2);
    ASSERT_EQ(sup.state(), SupervisorState::kExecuting);
    Eigen::VectorXd q_ahead = arm_.q;
    q_ahead(0) += 0.6;  // where the tool will be 0.6 rad on
    const Eigen::Vector3d at = model_.toolPose(q_ahead).translation();
    const auto keys =
        boxKeys(at - Eigen::Vector3d::Constant(0.06), at + Eigen::Vector3d::Constant(0.06));
    double nearest = std::numeric_limits<double>::infinity();
    run(
        sup, t_ + 3.0, true, [&](double) { return keys; },
        [&] {
          for (const auto& ob : sup.tracker().obstacles()) {
            Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
            T.translation() = ob.bounds.center();
            for (const auto& cap : model_.collisionCapsules(arm_.q)) {
              nearest = std::min(nearest, kernels::capsuleBoxDistance<double>(
                                              cap, Eigen::Vector3d(ob.bounds.sizes()), T));
            }
          }
          return false;
        });
    const MotionRecord& m = sup.motions()[0];
    if (!ssm) {  // it drives through
      EXPECT_TRUE(m.reached);
      EXPECT_LT(nearest, 0.0);
      EXPECT_EQ(m.ssm_limited_s, 0.0);
      continue;
    }
    EXPECT_FALSE(m.reached);
    EXPECT_EQ(sup.state(), SupervisorState::kExecuting);
    // It slows down to (all but) standstill near Z_d + Z_r = 6 cm from the still obstacle.
    EXPECT_GT(nearest, 0.04);
    EXPECT_LT(nearest, 0.15);
    EXPECT_LT(arm_.qd.cwiseAbs().maxCoeff(), 0.05);
    EXPECT_GT(m.ssm_limited_s, 1.0);
    // The obstacle goes: the arm goes on to the goal.
    runToIdle(sup, t_ + 20.0);
    EXPECT_TRUE(sup.motions()[0].reached);
  }
}

// An obstacle whose velocity is not yet measured counts as a person at walking speed
// (1.6 m/s): near the arm it stops the path until the tracker has measured it; a fragment too
// small ever to be measured counts as still.
TEST_F(SupervisorTest, SpeedSeparationHoldsForANewObstacleButNotForAFragment) {
  SupervisorConfig c = reflexOnly();
  c.reflex = false;
  c.speed_separation.enabled = true;
  for (const bool fragment : {false, true}) {
    SCOPED_TRACE(fragment ? "two-voxel fragment" : "hand-sized cluster");
    reset();
    Supervisor sup(model_, c);
    startMoving(sup);
    const Eigen::Vector3d above =
        model_.toolPose(arm_.q).translation() + Eigen::Vector3d(0, 0, 0.3);
    auto keys =
        boxKeys(above - Eigen::Vector3d::Constant(0.06), above + Eigen::Vector3d::Constant(0.06));
    ASSERT_GE(keys.size(), 8u);
    if (fragment) keys.resize(2);
    const double appear = t_;
    run(
        sup, appear + 0.06, true, [&](double) { return keys; }, [] { return false; });
    // Within v_h·T_r + Z_d + Z_r = 0.22 m of the body, not within the 6 cm of a still one.
    const double d = sup.lastAssessment().min_distance_m;
    ASSERT_GT(d, 0.07);
    ASSERT_LT(d, 0.2);
    const MotionRecord& m = sup.motions()[0];
    if (fragment) {
      EXPECT_EQ(m.ssm_stopped_s, 0.0);
      EXPECT_GT(arm_.qd.cwiseAbs().maxCoeff(), 0.3);
    } else {
      EXPECT_GT(m.ssm_stopped_s, 0.03);
    }
    // Measured still, it holds the path up no longer.
    run(
        sup, appear + 0.4, true, [&](double) { return keys; }, [] { return false; });
    EXPECT_GT(arm_.qd.cwiseAbs().maxCoeff(), 0.3);
    runToIdle(sup, t_ + 20.0);
    EXPECT_TRUE(sup.motions()[0].reached);
  }
}

TEST_F(SupervisorTest, SpeedSeparationLeavesTheMotionAsItIsAwayFromObstacles) {
  // A still obstacle 1 m above the arm's reach.
  const auto keys = boxKeys(Eigen::Vector3d(-0.1, -0.1, 1.9), Eigen::Vector3d(0.1, 0.1, 2.1));
  std::vector<double> times;
  for (const bool ssm : {false, true}) {
    reset();
    SupervisorConfig c = config();
    c.speed_separation.enabled = ssm;
    Supervisor sup(model_, c);
    sup.setGoal(q_goal_, t_);
    run(
        sup, 20.0, true, [&](double) { return keys; },
        [&] { return sup.state() == SupervisorState::kIdle; });
    ASSERT_TRUE(sup.motions()[0].reached);
    EXPECT_EQ(sup.motions()[0].ssm_limited_s, 0.0);
    EXPECT_FALSE(sup.lastAssessment().obstacles.empty());
    times.push_back(sup.motions()[0].executionTime());
  }
  EXPECT_EQ(times[0], times[1]);
}

TEST(SupervisorConfigTest, RejectsBadValues) {
  SupervisorConfig c;
  c.map_stop_after_s = 0.1;  // below the slow-down time
  EXPECT_THROW(c.validate(), Error);
  c = {};
  c.backtrack_fraction = 0.0;
  EXPECT_THROW(c.validate(), Error);
  c = {};
  c.state_timeout_s = -1.0;
  EXPECT_THROW(c.validate(), Error);
}

}  // namespace
}  // namespace dangermap::planners
