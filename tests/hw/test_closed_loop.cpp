// The closed loop in the simulated workcell (camera → engine → supervisor → controller), the
// cautious person and the experiments' person model. One Kinect V2 keeps these short.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <string>
#include <vector>

#include "dangermap/error.hpp"
#include "dangermap/hw/sim/closed_loop.hpp"
#include "dangermap/hw/sim/experiments.hpp"
#include "dangermap/kernels/capsules.hpp"
#include "hw_test_support.hpp"

namespace dangermap::hw::sim {
namespace {

using hw::test::urdfPath;
using hw::test::vec;

// The paper's workcell with only its first Kinect V2.
WorkcellConfig oneCameraCell(std::uint64_t seed) {
  WorkcellConfig c = paperWorkcell(urdfPath(), seed);
  c.cameras.resize(1);
  return c;
}

// A and B of the experiments as joint goals.
struct Goals {
  Eigen::VectorXd a, b;
};
Goals goals(const planners::RobotModel& robot, const ExperimentsConfig& ec) {
  const auto e = experimentEndpoints(robot, ec, vec(Ur5ControllerConfig{}.q_initial_rad));
  return {e.q_a, e.q_b};
}

Joint6 joint6(const Eigen::VectorXd& q) {
  Joint6 out{};
  for (int j = 0; j < 6; ++j) out[static_cast<std::size_t>(j)] = q(j);
  return out;
}

struct LoopRun {
  bool reached = false;
  Joint6 q{};
  std::size_t events = 0;
  std::size_t maps = 0;
  std::uint64_t contacts = 0;
  std::vector<Eigen::Vector3d> tool;
};

LoopRun runDirect(std::uint64_t seed, const Scenario& scenario = {}) {
  const auto robot = planners::RobotModel::fromFile(urdfPath());
  const ExperimentsConfig ec;
  const Goals g = goals(robot, ec);
  WorkcellConfig wc = oneCameraCell(seed);
  wc.controller.q_initial_rad = joint6(g.a);
  ClosedLoopConfig lc;
  lc.supervisor.planner = planners::PlannerKind::kReactive;
  lc.supervisor.planning.seed = static_cast<std::uint32_t>(seed);
  ClosedLoop loop(wc, scenario, lc);
  loop.advanceTo(0.5);
  loop.supervisor().setGoal(g.b, loop.time());
  while (loop.time() < 12.0 && loop.supervisor().state() != planners::SupervisorState::kIdle) {
    loop.step();
  }
  LoopRun r;
  r.reached = !loop.supervisor().motions().empty() && loop.supervisor().motions()[0].reached;
  r.q = loop.workcell().controller().status().q;
  r.events = loop.supervisor().events().size();
  r.maps = loop.stats().maps;
  r.contacts = loop.workcell().controller().status().contact_onsets;
  for (const auto& [t, p] : loop.toolPath()) r.tool.push_back(p);
  EXPECT_LT((vec(r.q) - g.b).cwiseAbs().maxCoeff(), 0.02);
  return r;
}

TEST(ClosedLoop, CamerasEngineSupervisorAndControllerReachTheGoal) {
  const LoopRun r = runDirect(3);
  EXPECT_TRUE(r.reached);
  EXPECT_GT(r.maps, 10u);  // the supervisor ran on maps from the camera
  EXPECT_EQ(r.contacts, 0u);
}

TEST(ClosedLoop, TheSameSeedGivesTheSameRun) {
  const LoopRun a = runDirect(5);
  const LoopRun b = runDirect(5);
  EXPECT_EQ(a.q, b.q);  // bit for bit
  EXPECT_EQ(a.events, b.events);
  ASSERT_EQ(a.tool.size(), b.tool.size());
  for (std::size_t i = 0; i < a.tool.size(); ++i) EXPECT_EQ(a.tool[i], b.tool[i]);
}

TEST(ClosedLoop, RejectsAScenarioWithAMotionScript) {
  Scenario sc;
  sc.motion.segments.push_back(MotionSegment{});
  EXPECT_THROW(ClosedLoop(oneCameraCell(1), sc, ClosedLoopConfig{}), Error);
}

TEST(ClosedLoop, StopsTheArmWhenTheRobotStateIsLost) {
  const auto robot = planners::RobotModel::fromFile(urdfPath());
  const Goals g = goals(robot, ExperimentsConfig{});
  WorkcellConfig wc = oneCameraCell(2);
  wc.controller.q_initial_rad = joint6(g.a);
  ClosedLoop loop(wc, Scenario{}, ClosedLoopConfig{});
  loop.advanceTo(0.5);
  loop.supervisor().setGoal(g.b, loop.time());
  loop.advanceTo(1.2);
  ASSERT_EQ(loop.supervisor().state(), planners::SupervisorState::kExecuting);
  loop.dropRobotStateUntil(2.0);
  loop.advanceTo(1.6);
  EXPECT_EQ(loop.supervisor().state(), planners::SupervisorState::kStopped);
  const Joint6 qd = loop.workcell().controller().status().qd;
  for (double v : qd) EXPECT_EQ(v, 0.0);
}

TEST(Intrusion, TheReflexReactsToAHandAppearingNearTheMovingArm) {
  IntrusionConfig ic;
  ic.trials = 1;
  ic.warmup_s = 0.5;
  ic.trial_s = 3.0;
  const IntrusionReport r = runIntrusion(oneCameraCell(4), ic);
  ASSERT_EQ(r.trials.size(), 1u);
  const IntrusionTrial& t = r.trials[0];
  EXPECT_GE(t.first_frame_s, t.appear_s);  // a camera saw it
  EXPECT_GE(t.first_reflex_s, t.first_frame_s);
  // The velocity needs a 0.1 s baseline (ObstacleTrackerConfig): the reflex fires within
  // that plus two camera periods of the first frame that shows the hand.
  EXPECT_GT(t.reaction_s, 0.0);
  EXPECT_LT(t.reaction_s, 0.1 + 2.0 / 30.0 + 0.03);
  // The rule and the first move are those the supervisor named.
  const std::vector<std::string> rules{"Eq. 2", "ISO SSM", "distance guard", "new obstacle"};
  EXPECT_NE(std::find(rules.begin(), rules.end(), t.reflex_rule), rules.end()) << t.reflex_rule;
  const std::vector<std::string> moves{"back-track", "escape", "hold"};
  EXPECT_NE(std::find(moves.begin(), moves.end(), t.reflex_move), moves.end()) << t.reflex_move;
  EXPECT_FALSE(r.reflex_check_us.empty());
}

TEST(CautiousHumans, TheHandStaysAwayFromTheArm) {
  // A hand scripted straight through the tool of the resting arm.
  WorkcellConfig wc = paperWorkcell(urdfPath(), 0);
  wc.cameras.clear();
  const auto robot = planners::RobotModel::fromFile(urdfPath());
  const Eigen::Vector3d tool = robot.toolPose(vec(wc.controller.q_initial_rad)).translation();
  Scenario sc;
  HumanArm arm;
  // From 0.6 m outside the arm's reach (away from the base) to the tool.
  const Eigen::Vector3d out = Eigen::Vector3d(tool.x(), tool.y(), 0.0).normalized();
  arm.elbow_direction_base = out;
  arm.waypoints = {{0.0, tool + 0.6 * out}, {1.0, tool}, {3.0, tool}};
  sc.humans.push_back(arm);
  sc.duration_s = 3.0;
  Workcell cell(wc, sc);
  CautionConfig cc;
  cc.keep_away_m = 0.1;
  CautiousHumans humans(cell, cc);
  cell.setHumanMotion(humans.motionFunction());
  cell.advanceTo(3.0);
  const auto clearance = [&](const Workcell& w) {
    const HumanArmState s = w.humanAt(0, 3.0);
    const kernels::CapsuleD forearm{s.wrist_base, s.elbow_base, arm.forearm_radius_m};
    double d = 1e9;
    for (const auto& c : robot.collisionCapsules(vec(w.controller().status().q))) {
      d = std::min({d, kernels::capsuleCapsuleDistance(c, forearm),
                    kernels::capsuleSphereDistance(c, s.hand_centre_base, arm.hand_radius_m)});
    }
    return d;
  };
  const double d = clearance(cell);

  const double step_m = cc.max_hand_speed_m_s * cc.step_s;
  EXPECT_GT(d, 0.1 - step_m - 1e-9);  // a step may end at most one step inside
  EXPECT_LT(d, 0.15);                 // it did come close
  // Without caution the scripted hand goes through the arm.
  Workcell blind(wc, sc);
  blind.advanceTo(3.0);
  EXPECT_LE(clearance(blind), 0.0);
}

TEST(PersonModel, ReachesTheZonesWithTheirWeights) {
  PersonModel person;
  std::vector<int> zones;
  const auto wps = personWaypoints(person, 42, 20000.0, &zones);
  ASSERT_GT(zones.size(), 2000u);
  std::vector<double> share(person.zones.size(), 0.0);
  for (int z : zones) share[static_cast<std::size_t>(z)] += 1.0 / static_cast<double>(zones.size());
  for (std::size_t i = 0; i < share.size(); ++i)
    EXPECT_NEAR(share[i], person.zones[i].weight, 0.03);
  // Every target lies in its zone, times increase, and the path is the same for the seed.
  for (std::size_t i = 1; i < wps.size(); ++i) EXPECT_GE(wps[i].t_s, wps[i - 1].t_s);
  const auto again = personWaypoints(person, 42, 20000.0);
  ASSERT_EQ(again.size(), wps.size());
  EXPECT_EQ(again[17].hand_base, wps[17].hand_base);
  const auto other = personWaypoints(person, 43, 20000.0);
  EXPECT_NE(other[2].hand_base, wps[2].hand_base);
  for (std::size_t r = 0; r < zones.size(); ++r) {
    const Eigen::Vector3d& target = wps[4 * r + 2].hand_base;
    const ReachZone& z = person.zones[static_cast<std::size_t>(zones[r])];
    EXPECT_TRUE((target.array() >= z.min_base.array()).all() &&
                (target.array() <= z.max_base.array()).all());
  }
  person.zones[0].weight = 0.0;
  EXPECT_THROW(person.validate(), Error);
}

TEST(MeanStdTest, SampleMeanAndStandardDeviation) {
  const MeanStd m = MeanStd::of({1.0, 2.0, 3.0, 4.0});
  EXPECT_DOUBLE_EQ(m.mean, 2.5);
  EXPECT_NEAR(m.std, std::sqrt(5.0 / 3.0), 1e-12);
  EXPECT_EQ(MeanStd::of({}).n, 0u);
}

}  // namespace
}  // namespace dangermap::hw::sim
