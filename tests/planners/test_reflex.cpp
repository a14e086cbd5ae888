// Obstacle tracking and the reflex's risk test (Eq. 2–3, the distance guard, ISO/TS 15066).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include "dangermap/error.hpp"
#include "dangermap/planners/obstacle_tracker.hpp"
#include "dangermap/planners/reflex_monitor.hpp"

namespace dangermap::planners {
namespace {

using kernels::CapsuleD;
using kernels::VoxelKey;

constexpr double kRes = 0.05;

// A cube of n³ voxels with its lowest corner voxel at `k0`.
std::vector<VoxelKey> blob(VoxelKey k0, int n) {
  std::vector<VoxelKey> out;
  for (int z = 0; z < n; ++z) {
    for (int y = 0; y < n; ++y) {
      for (int x = 0; x < n; ++x) out.push_back({k0.x + x, k0.y + y, k0.z + z});
    }
  }
  return out;
}

TEST(ObstacleTracker, ClustersAre26Connected) {
  std::vector<VoxelKey> keys = blob({0, 0, 0}, 2);
  keys.push_back({2, 2, 2});   // touches the cube's corner voxel (1,1,1) diagonally
  keys.push_back({10, 0, 0});  // alone
  keys.push_back({10, 0, 0});  // duplicate
  const auto b = blob({20, 5, 5}, 3);
  keys.insert(keys.end(), b.begin(), b.end());
  const auto cs = ObstacleTracker::clusters(keys, 1);
  ASSERT_EQ(cs.size(), 3u);
  EXPECT_EQ(cs[0].size(), 9u);
  EXPECT_EQ(cs[1].size(), 1u);
  EXPECT_EQ(cs[2].size(), 27u);
  EXPECT_EQ(ObstacleTracker::clusters(keys, 2).size(), 2u);  // the lone voxel is noise
  EXPECT_TRUE(ObstacleTracker::clusters({}, 1).empty());
}

TEST(ObstacleTracker, AssociatesAndEstimatesVelocity) {
  ObstacleTracker tr;
  // A 3³ "hand" moving +x by one voxel per 0.1 s (0.5 m/s) beside a static 2³ box.
  const std::vector<VoxelKey> box = blob({-10, 8, 2}, 2);
  for (int step = 0; step < 10; ++step) {
    std::vector<VoxelKey> now = blob({step, 0, 4}, 3);
    now.insert(now.end(), box.begin(), box.end());
    ASSERT_TRUE(tr.update(now, kRes, 1.0 + 0.1 * step));
  }
  ASSERT_EQ(tr.obstacles().size(), 2u);
  const TrackedObstacle* hand = nullptr;
  const TrackedObstacle* still = nullptr;
  for (const auto& o : tr.obstacles()) (o.voxels.size() == 27 ? hand : still) = &o;
  ASSERT_TRUE(hand && still);
  EXPECT_EQ(hand->observations, 10);
  EXPECT_NEAR(hand->velocity.x(), 0.5, 1e-9);
  EXPECT_NEAR(hand->velocity.y(), 0.0, 1e-9);
  EXPECT_NEAR(still->velocity.norm(), 0.0, 1e-12);
  EXPECT_NEAR(hand->centroid.x(), (9 + 1.5) * kRes, 1e-12);
  EXPECT_NEAR(hand->bounds.max().x(), 12 * kRes, 1e-12);
  const int hand_id = hand->id;
  const int still_id = still->id;
  EXPECT_FALSE(hand->appeared);
  // Out-of-order and repeated stamps are ignored.
  EXPECT_FALSE(tr.update({}, kRes, 1.9));
  // The hand leaves: its track survives max_track_age_s, then goes; ids are not reused.
  ASSERT_TRUE(tr.update(box, kRes, 2.2));
  EXPECT_EQ(tr.obstacles().size(), 2u);
  ASSERT_TRUE(tr.update(box, kRes, 2.5));
  ASSERT_EQ(tr.obstacles().size(), 1u);
  ASSERT_TRUE(tr.update(blob({0, 0, 4}, 3), kRes, 2.6));
  for (const auto& o : tr.obstacles()) EXPECT_NE(o.id, hand_id);
  // Tracks of the first update were there from the start; the returning hand appeared.
  for (const auto& o : tr.obstacles()) EXPECT_EQ(o.appeared, o.id != still_id) << o.id;
}

TEST(ObstacleTracker, APartSplittingOffAKnownObstacleHasNotAppeared) {
  ObstacleTracker tr;
  const auto arm = blob({0, 0, 4}, 3);  // x voxels 0..2
  ASSERT_TRUE(tr.update(arm, kRes, 1.0));
  ASSERT_TRUE(tr.update(arm, kRes, 1.1));
  // Beside it (one voxel gap, 5 cm) and far from it (x from 12: 45 cm away).
  auto now = arm;
  const auto part = blob({4, 0, 4}, 2);
  const auto stranger = blob({12, 0, 4}, 2);
  now.insert(now.end(), part.begin(), part.end());
  now.insert(now.end(), stranger.begin(), stranger.end());
  ASSERT_TRUE(tr.update(now, kRes, 1.2));
  ASSERT_EQ(tr.obstacles().size(), 3u);
  for (const auto& o : tr.obstacles()) {
    const double x = o.centroid.x();
    if (o.voxels.size() == 27) {
      EXPECT_FALSE(o.appeared);
    } else {
      EXPECT_EQ(o.appeared, x > 0.5) << x;
    }
  }
}

TEST(ObstacleTracker, IgnoresTheSupportSurfaceAndBadConfig) {
  ObstacleTrackerConfig c;
  c.ignore_at_or_below_z_m = 0.05;  // voxels with z index 0 (centre 0.025) go
  ObstacleTracker tr(c);
  std::vector<VoxelKey> table;
  for (int x = 0; x < 20; ++x) table.push_back({x, 0, 0});
  const auto hand = blob({3, 0, 3}, 2);
  table.insert(table.end(), hand.begin(), hand.end());
  ASSERT_TRUE(tr.update(table, kRes, 0.0));
  ASSERT_EQ(tr.obstacles().size(), 1u);
  EXPECT_EQ(tr.obstacles()[0].voxels.size(), 8u);
  c = {};
  c.velocity_gain = 0.0;
  EXPECT_THROW(ObstacleTracker{c}, Error);
  c = {};
  c.gate_m = -1.0;
  EXPECT_THROW(ObstacleTracker{c}, Error);
}

TrackedObstacle obstacleAt(const Eigen::Vector3d& p, const Eigen::Vector3d& v, int observations) {
  TrackedObstacle o;
  const VoxelKey k{int(std::floor(p.x() / kRes)), int(std::floor(p.y() / kRes)),
                   int(std::floor(p.z() / kRes))};
  o.voxels = {k};
  o.centroid = (Eigen::Vector3d(k.x, k.y, k.z) + Eigen::Vector3d::Constant(0.5)) * kRes;
  o.velocity = v;
  o.observations = observations;
  o.has_velocity = observations >= 2;
  o.appeared = true;
  o.last_seen_s = 0.1 * (observations - 1);  // one update every 0.1 s
  return o;
}

// The same as a 2×2×2 cluster growing from that voxel towards +x, +y, +z (its face nearest to
// a body at x < p.x() is the single voxel's).
TrackedObstacle cubeAt(const Eigen::Vector3d& p, const Eigen::Vector3d& v, int observations) {
  TrackedObstacle o = obstacleAt(p, v, observations);
  o.voxels = blob(o.voxels[0], 2);
  o.centroid += Eigen::Vector3d::Constant(0.5 * kRes);
  return o;
}

TEST(ReflexMonitor, PaperRiskFollowsEquationTwo) {
  EXPECT_DOUBLE_EQ(ReflexMonitor::paperRisk(1.0, 0.5, 1.5), 1.0 / 0.75);
  EXPECT_DOUBLE_EQ(ReflexMonitor::paperRisk(0.0, 0.01, 1.5), 0.0);
  EXPECT_TRUE(std::isinf(ReflexMonitor::paperRisk(0.3, 0.0, 1.5)));
  // A link along z at x = 0 (radius 5 cm); one voxel [0.30, 0.35] × [0, 0.05] × [0.40, 0.45]
  // (nearest face 0.25 m from the capsule surface).
  const std::vector<CapsuleD> body{{{0.0, 0.025, 0.0}, {0.0, 0.025, 1.0}, 0.05}};
  ReflexMonitor m;
  for (const double speed : {0.3, 0.6, 0.7}) {
    const auto o = obstacleAt({0.31, 0.01, 0.41}, Eigen::Vector3d(-speed, 0, 0), 5);
    const ReflexAssessment a = m.assess(body, {o}, kRes);
    ASSERT_EQ(a.obstacles.size(), 1u);
    EXPECT_NEAR(a.obstacles[0].distance_m, 0.25, 1e-9);
    EXPECT_NEAR(a.obstacles[0].risk, speed * speed / (1.5 * 0.25), 1e-9);
    // T = 1 ⇔ |v| ≥ √(1.5·0.25) = 0.612 m/s.
    EXPECT_EQ(a.reflexive, speed > 0.613) << speed;
    EXPECT_FALSE(a.obstacles[0].by_guard);
    EXPECT_TRUE(a.escape_direction.isApprox(Eigen::Vector3d(-1, 0, 0), 1e-6));
    EXPECT_NEAR(a.obstacles[0].nearest_obstacle_point.x(), 0.30, 1e-6);
    EXPECT_NEAR(a.obstacles[0].nearest_robot_point.x(), 0.05, 1e-6);
  }
  // A fresh track has no velocity yet: only the guards count. The new-obstacle guard (0.3 m)
  // catches it 0.25 m away, not 0.35 m away, and not once the track is older than its window.
  ReflexConfig no_new;
  no_new.new_obstacle_guard_m = 0.0;
  const auto fresh = cubeAt({0.31, 0.01, 0.41}, {-5, 0, 0}, 1);
  EXPECT_FALSE(ReflexMonitor(no_new).assess(body, {fresh}, kRes).reflexive);
  const ReflexAssessment a = m.assess(body, {fresh}, kRes);
  EXPECT_TRUE(a.reflexive);
  EXPECT_TRUE(a.obstacles[0].by_new_obstacle_guard);
  EXPECT_FALSE(a.obstacles[0].by_guard);
  EXPECT_EQ(a.obstacles[0].risk, 0.0);
  EXPECT_FALSE(m.assess(body, {cubeAt({0.41, 0.01, 0.41}, {-5, 0, 0}, 1)}, kRes).reflexive);
  auto from_the_start = fresh;  // there when tracking began: not "appeared"
  from_the_start.appeared = false;
  EXPECT_FALSE(m.assess(body, {from_the_start}, kRes).reflexive);
  auto old_unmeasured = fresh;
  old_unmeasured.observations = 4;
  old_unmeasured.last_seen_s = 0.3;  // tracked 0.3 s, its velocity never measured
  old_unmeasured.velocity.setZero();
  EXPECT_FALSE(m.assess(body, {old_unmeasured}, kRes).reflexive);
}

TEST(ReflexMonitor, NewObstacleGuardJudgesOnlyClustersSeenNowAndNotFragments) {
  const std::vector<CapsuleD> body{{{0.0, 0.025, 0.0}, {0.0, 0.025, 1.0}, 0.05}};
  const ReflexMonitor m;
  // 8 voxels appeared 0.25 m from the body on the latest update: reflexive.
  const auto hand = cubeAt({0.31, 0.01, 0.41}, {0, 0, 0}, 1);
  ASSERT_TRUE(m.assess(body, {hand}, kRes).obstacles[0].by_new_obstacle_guard);
  // Seen once, then lost: the track keeps its voxels while it ages out, but it is no new
  // obstacle in view any more.
  auto lost = hand;
  lost.seen_in_latest_update = false;
  EXPECT_FALSE(m.assess(body, {lost}, kRes).reflexive);
  // Fragments below new_obstacle_min_voxels (4): a 3-voxel cluster is not judged by it ...
  auto fragment = hand;
  fragment.voxels.resize(3);
  EXPECT_FALSE(m.assess(body, {fragment}, kRes).reflexive);
  fragment = hand;
  fragment.voxels.resize(4);
  EXPECT_TRUE(m.assess(body, {fragment}, kRes).obstacles[0].by_new_obstacle_guard);
  ReflexConfig every;
  every.new_obstacle_min_voxels = 1;
  auto single = obstacleAt({0.31, 0.01, 0.41}, {0, 0, 0}, 1);
  EXPECT_FALSE(m.assess(body, {single}, kRes).reflexive);
  EXPECT_TRUE(ReflexMonitor(every).assess(body, {single}, kRes).obstacles[0].by_new_obstacle_guard);
  // ... but the 5 cm guard still judges fragments and lost tracks alike.
  auto touching = obstacleAt({0.08, 0.01, 0.41}, {0, 0, 0}, 1);  // voxel from x = 0.05: 0 m
  touching.seen_in_latest_update = false;
  const ReflexAssessment near = m.assess(body, {touching}, kRes);
  EXPECT_TRUE(near.reflexive);
  EXPECT_TRUE(near.obstacles[0].by_guard);
  every.new_obstacle_min_voxels = 0;
  EXPECT_THROW(ReflexMonitor{every}, Error);
}

TEST(ReflexMonitor, VelocityCountsAsMeasuredFromTheConfiguredObservations) {
  ReflexConfig c;
  c.min_observations_for_velocity = 3;
  auto ob = cubeAt({0.31, 0.01, 0.41}, {0, 0, 0}, 2);  // has_velocity, 2 observations
  EXPECT_FALSE(velocityMeasured(ob, c));
  ob.observations = 3;
  EXPECT_TRUE(velocityMeasured(ob, c));
  ob.has_velocity = false;  // the tracker has none (a fragment, a changing cluster)
  EXPECT_FALSE(velocityMeasured(ob, c));
  // The new-obstacle guard judges exactly the obstacles whose velocity is not measured:
  // a still hand 0.25 m from the body that appeared on the latest update.
  const std::vector<CapsuleD> body{{{0.0, 0.025, 0.0}, {0.0, 0.025, 1.0}, 0.05}};
  ob.last_seen_s = 0.1;
  ob.has_velocity = true;
  ob.observations = 2;
  EXPECT_TRUE(ReflexMonitor(c).assess(body, {ob}, kRes).obstacles[0].by_new_obstacle_guard);
  c.min_observations_for_velocity = 2;
  EXPECT_FALSE(ReflexMonitor(c).assess(body, {ob}, kRes).reflexive);
}

TEST(ObstacleTracker, ALostTrackAgesOutUnseen) {
  ObstacleTracker tr;
  const auto box = blob({0, 0, 4}, 2);
  ASSERT_TRUE(tr.update(box, kRes, 1.0));
  ASSERT_EQ(tr.obstacles().size(), 1u);
  EXPECT_TRUE(tr.obstacles()[0].seen_in_latest_update);
  // Gone from the occupied-now layer: kept for max_track_age_s, marked unseen.
  ASSERT_TRUE(tr.update({}, kRes, 1.1));
  ASSERT_EQ(tr.obstacles().size(), 1u);
  EXPECT_FALSE(tr.obstacles()[0].seen_in_latest_update);
  EXPECT_DOUBLE_EQ(tr.obstacles()[0].last_seen_s, 1.0);
  // Back in view: the same track, seen again.
  ASSERT_TRUE(tr.update(box, kRes, 1.2));
  ASSERT_EQ(tr.obstacles().size(), 1u);
  EXPECT_TRUE(tr.obstacles()[0].seen_in_latest_update);
  EXPECT_EQ(tr.obstacles()[0].observations, 2);
  // A fragment (fewer than velocity_min_voxels = 4) that flickers off is dropped at once; the
  // box beside it, lost as well, is kept.
  std::vector<VoxelKey> both = box;
  both.push_back({10, 0, 4});
  both.push_back({11, 0, 4});
  ASSERT_TRUE(tr.update(both, kRes, 1.3));
  ASSERT_EQ(tr.obstacles().size(), 2u);
  ASSERT_TRUE(tr.update({}, kRes, 1.4));
  ASSERT_EQ(tr.obstacles().size(), 1u);
  EXPECT_EQ(tr.obstacles()[0].voxels.size(), 8u);
  EXPECT_FALSE(tr.obstacles()[0].seen_in_latest_update);
}

TEST(ReflexMonitor, ClosingSpeedCountsOnlyTheApproach) {
  const std::vector<CapsuleD> body{{{0.0, 0.025, 0.0}, {0.0, 0.025, 1.0}, 0.05}};
  ReflexConfig paper;
  paper.closing_speed = false;
  const ReflexMonitor closing, magnitude(paper);
  // 0.25 m from the surface at 1 m/s: approaching, withdrawing, passing by, and obliquely.
  const struct {
    Eigen::Vector3d v;
    double closing;
  } cases[] = {{{-1, 0, 0}, 1.0}, {{1, 0, 0}, 0.0}, {{0, 1, 0}, 0.0}, {{-0.6, 0.8, 0}, 0.6}};
  for (const auto& c : cases) {
    const auto o = obstacleAt({0.31, 0.01, 0.41}, c.v, 5);
    const ReflexAssessment a = closing.assess(body, {o}, kRes);
    const ReflexAssessment b = magnitude.assess(body, {o}, kRes);
    EXPECT_NEAR(a.obstacles[0].speed_m_s, c.closing, 1e-9) << c.v.transpose();
    EXPECT_NEAR(a.obstacles[0].risk, c.closing * c.closing / (1.5 * 0.25), 1e-9);
    EXPECT_NEAR(b.obstacles[0].speed_m_s, 1.0, 1e-9);
    EXPECT_NEAR(b.obstacles[0].risk, 1.0 / (1.5 * 0.25), 1e-9);
    EXPECT_TRUE(b.reflexive);  // |v| = 1 m/s at 0.25 m trips Eq. 3 whatever the direction
    EXPECT_EQ(a.reflexive, c.closing > 0.613) << c.v.transpose();
  }
}

TEST(ObstacleTracker, FragmentsAndChangingClustersMeasureNoVelocity) {
  // A 2-voxel fragment jumping 10 cm between updates, and a cluster that grows from 2×2×2
  // to 2×2×6 in place (more of it came into view): neither has moved.
  ObstacleTracker tr;
  for (int step = 0; step < 6; ++step) {
    std::vector<VoxelKey> now{{(step % 2) * 2, 20, 4}, {(step % 2) * 2 + 1, 20, 4}};
    const auto b = blob({-20, 0, 2}, 2);
    now.insert(now.end(), b.begin(), b.end());
    if (step >= 3) {
      for (int z = 4; z < 8; ++z) {
        for (int y = 0; y < 2; ++y) {
          for (int x = -20; x < -18; ++x) now.push_back({x, y, z});
        }
      }
    }
    ASSERT_TRUE(tr.update(now, kRes, 1.0 + 0.1 * step));
  }
  ASSERT_EQ(tr.obstacles().size(), 2u);
  for (const auto& o : tr.obstacles()) {
    EXPECT_EQ(o.observations, 6);
    EXPECT_EQ(o.velocity.norm(), 0.0) << o.voxels.size() << " voxels";
  }
  // With both checks off the same input reads as motion.
  ObstacleTrackerConfig loose;
  loose.velocity_min_voxels = 1;
  loose.velocity_size_ratio = 10.0;
  ObstacleTracker tl(loose);
  for (int step = 0; step < 6; ++step) {
    std::vector<VoxelKey> now{{(step % 2) * 2, 20, 4}, {(step % 2) * 2 + 1, 20, 4}};
    ASSERT_TRUE(tl.update(now, kRes, 1.0 + 0.1 * step));
  }
  ASSERT_EQ(tl.obstacles().size(), 1u);
  EXPECT_GT(tl.obstacles()[0].velocity.norm(), 0.3);
  ObstacleTrackerConfig bad;
  bad.velocity_size_ratio = 0.5;
  EXPECT_THROW(ObstacleTracker{bad}, Error);
}

TEST(ReflexMonitor, DistanceGuardCatchesObstaclesAtRest) {
  // The link's surface at x = 0.02 m; voxel faces lie on multiples of 5 cm.
  const std::vector<CapsuleD> body{{{-0.03, 0.025, 0.0}, {-0.03, 0.025, 1.0}, 0.05}};
  ReflexMonitor m;
  // At rest 3 cm from the surface: Eq. 2 says 0, the guard says reflexive.
  const auto near =
      m.assess(body, {obstacleAt({0.081, 0.01, 0.41}, Eigen::Vector3d::Zero(), 9)}, kRes);
  EXPECT_NEAR(near.min_distance_m, 0.03, 1e-9);
  EXPECT_TRUE(near.reflexive);
  EXPECT_TRUE(near.obstacles[0].by_guard);
  EXPECT_EQ(near.obstacles[0].risk, 0.0);
  // At rest 8 cm away: nothing.
  EXPECT_FALSE(m.assess(body, {obstacleAt({0.131, 0.01, 0.41}, Eigen::Vector3d::Zero(), 9)}, kRes)
                   .reflexive);
  // No obstacles: not reflexive, infinite distance, no escape.
  const auto none = m.assess(body, {}, kRes);
  EXPECT_FALSE(none.reflexive);
  EXPECT_TRUE(std::isinf(none.min_distance_m));
  EXPECT_EQ(none.escape_direction, Eigen::Vector3d::Zero());
  // The worst of several is the reflexive one (here overlapping the link), and the escape
  // points away from it.
  const auto two = m.assess(body,
                            {obstacleAt({0.5, 0.01, 0.41}, Eigen::Vector3d::Zero(), 9),
                             obstacleAt({-0.09, 0.01, 0.71}, Eigen::Vector3d::Zero(), 9)},
                            kRes);
  EXPECT_TRUE(two.reflexive);
  EXPECT_EQ(two.worst, 1);
  EXPECT_GT(two.escape_direction.x(), 0.99);
}

TEST(ReflexMonitor, IsoSeparationDistanceMatchesTheReferenceFigures) {
  ReflexConfig c;
  c.model = RiskModel::kIsoSsm;
  c.iso_intrusion_m = 0.2;
  ReflexMonitor m(c);
  // v_h 1.6 m/s, v_r 1 m/s, T_r 0.1 s, T_s 0.4 s, S_s 0.2 m, C 0.2 m, Z 0.06 m → 1.36 m.
  EXPECT_NEAR(m.protectiveSeparation(1.6, 1.0), 1.36, 1e-12);
  // 10 ms more reaction time adds v_h·0.01 + v_r·0.01 = 2.6 cm.
  c.iso_reaction_time_s = 0.11;
  EXPECT_NEAR(ReflexMonitor(c).protectiveSeparation(1.6, 1.0) - 1.36, 0.026, 1e-12);
  const std::vector<CapsuleD> body{{{0.0, 0.025, 0.0}, {0.0, 0.025, 1.0}, 0.05}};
  // A hand at 1.6 m/s 0.25 m away is inside S_p; at rest and 0.8 m away it is not
  // (S_p at rest = 0.2 + 0.2 + 0.06 + v_r·T_r).
  EXPECT_TRUE(
      m.assess(body, {obstacleAt({0.31, 0.01, 0.41}, {-1.6, 0, 0}, 5)}, kRes, 1.0).reflexive);
  EXPECT_FALSE(m.assess(body, {obstacleAt({0.86, 0.01, 0.41}, {0, 0, 0}, 5)}, kRes, 1.0).reflexive);
  ReflexConfig bad;
  bad.gamma = 0.0;
  EXPECT_THROW(ReflexMonitor{bad}, Error);
  bad = {};
  bad.iso_stopping_time_s = -1.0;
  EXPECT_THROW(ReflexMonitor{bad}, Error);
}

// S_p(s) of SpeedSeparationConfig's formula, written out term by term.
double protectiveAtScale(const SpeedSeparationConfig& c, double s, double v_h, double v_r,
                         double t_b) {
  const double s_h = v_h * (c.reaction_time_s + s * t_b);  // the person, reaction and braking
  const double s_r = s * v_r * c.reaction_time_s;          // the arm before it starts to brake
  const double s_s = 0.5 * (s * v_r) * (s * t_b);          // the arm braking evenly to rest
  return s_h + s_r + s_s + c.intrusion_m + c.uncertainty_m;
}

TEST(SpeedSeparation, ScaleIsTheLargestThatKeepsTheProtectiveSeparation) {
  const SpeedSeparationConfig c;  // T_r 0.1 s, C 0, Z 0.06 m
  // Far: full speed. Within v_h·T_r + C + Z even at rest: standstill.
  EXPECT_EQ(ssmSpeedScale(c, 2.0, 0.5, 1.0, 0.2), 1.0);
  EXPECT_EQ(ssmSpeedScale(c, 0.06 + 0.5 * 0.1, 0.5, 1.0, 0.2), 0.0);
  EXPECT_EQ(ssmSpeedScale(c, 0.05, 0.0, 0.0, 0.0), 0.0);
  EXPECT_EQ(ssmSpeedScale(c, std::nan(""), 0.0, 1.0, 0.2), 0.0);
  // An arm that does not move towards a still obstacle keeps its speed down to C + Z.
  EXPECT_EQ(ssmSpeedScale(c, 0.061, 0.0, 0.0, 0.3), 1.0);
  // In between, S_p at the scale is the separation, and any faster is too near.
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int between = 0;
  for (int i = 0; i < 500; ++i) {
    SpeedSeparationConfig ci;
    ci.reaction_time_s = 0.2 * u(rng);
    ci.intrusion_m = 0.1 * u(rng);
    ci.uncertainty_m = 0.1 * u(rng);
    const double d = 1.2 * u(rng), v_h = 2.0 * u(rng), v_r = 2.0 * u(rng), t_b = 0.4 * u(rng);
    const double s = ssmSpeedScale(ci, d, v_h, v_r, t_b);
    ASSERT_GE(s, 0.0);
    ASSERT_LE(s, 1.0);
    if (s > 0.0) {
      EXPECT_LE(protectiveAtScale(ci, s, v_h, v_r, t_b), d + 1e-12);
    }
    if (s < 1.0) {
      EXPECT_GT(protectiveAtScale(ci, std::min(1.0, s + 1e-6), v_h, v_r, t_b), d);
    }
    if (s > 0.0 && s < 1.0) {
      ++between;
      EXPECT_NEAR(protectiveAtScale(ci, s, v_h, v_r, t_b), d, 1e-12);
    }
  }
  EXPECT_GT(between, 50);
  // Nearer, a faster person or a faster arm: never a higher scale.
  double last = 1.0;
  for (double d = 1.0; d > 0.0; d -= 0.01) {
    const double s = ssmSpeedScale(c, d, 0.8, 1.2, 0.15);
    EXPECT_LE(s, last);
    last = s;
  }
  EXPECT_GE(ssmSpeedScale(c, 0.4, 0.5, 1.0, 0.2), ssmSpeedScale(c, 0.4, 1.0, 1.0, 0.2));
  EXPECT_GE(ssmSpeedScale(c, 0.4, 0.5, 1.0, 0.2), ssmSpeedScale(c, 0.4, 0.5, 2.0, 0.2));
  SpeedSeparationConfig bad;
  bad.reaction_time_s = -0.1;
  EXPECT_THROW(bad.validate(), Error);
  bad = {};
  bad.unmeasured_human_speed_m_s = std::numeric_limits<double>::infinity();
  EXPECT_THROW(bad.validate(), Error);
}

// The block-pruned nearest-voxel search against the plain scan of every voxel and capsule
// (an obstacle without its block grouping), on random clutter and random bodies.
TEST(ReflexMonitor, BlockSearchEqualsThePlainScan) {
  std::mt19937 rng(11);
  std::uniform_int_distribution<int> pos(-20, 20), size(1, 7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<VoxelKey> keys;
  for (int c = 0; c < 30; ++c) {
    const VoxelKey k0{pos(rng), pos(rng), pos(rng) / 2 + 10};
    const int n = size(rng);
    for (int i = 0; i < n * n; ++i) keys.push_back({k0.x + i % n, k0.y + i / n, k0.z + i % 3});
  }
  ObstacleTracker tr;
  ASSERT_TRUE(tr.update(keys, kRes, 1.0));
  for (auto& k : keys) k.x += 1;
  ASSERT_TRUE(tr.update(keys, kRes, 1.1));
  std::vector<TrackedObstacle> plain = tr.obstacles();
  for (auto& o : plain) {
    ASSERT_FALSE(o.block_begin.empty());
    o.block_voxels.clear();
    o.block_begin.clear();
    o.block_bounds.clear();
  }
  const ReflexMonitor monitor;
  for (int trial = 0; trial < 200; ++trial) {
    std::vector<CapsuleD> body;
    for (int c = 0; c < 8; ++c) {
      const Eigen::Vector3d a(u(rng), u(rng), 0.5 + 0.5 * u(rng));
      body.push_back({a, a + 0.3 * Eigen::Vector3d(u(rng), u(rng), u(rng)), 0.05});
    }
    const auto fast = monitor.assess(body, tr.obstacles(), kRes);
    const auto ref = monitor.assess(body, plain, kRes);
    ASSERT_EQ(fast.obstacles.size(), ref.obstacles.size());
    for (std::size_t i = 0; i < ref.obstacles.size(); ++i) {
      EXPECT_EQ(fast.obstacles[i].distance_m, ref.obstacles[i].distance_m) << trial << " " << i;
      EXPECT_EQ(fast.obstacles[i].reflexive, ref.obstacles[i].reflexive);
    }
    EXPECT_EQ(fast.min_distance_m, ref.min_distance_m);
  }
}

// The dense-index clustering against a plain union of 26-neighbours over a sorted list.
TEST(ObstacleTracker, ClustersOfScatteredAndFarApartKeys) {
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> pos(-15, 15);
  std::vector<VoxelKey> keys;
  for (int i = 0; i < 2000; ++i) keys.push_back({pos(rng), pos(rng), pos(rng)});
  keys.push_back({100000, 0, 0});  // far away: the keys' box is too large to index densely
  keys.push_back({100001, 1, 1});
  const auto dense = ObstacleTracker::clusters({keys.begin(), keys.end() - 2}, 1);
  const auto sparse = ObstacleTracker::clusters(keys, 1);
  std::size_t total = 0;
  for (const auto& c : dense) total += c.size();
  ASSERT_EQ(sparse.size(), dense.size() + 1);  // the far pair is one more cluster
  for (std::size_t i = 0; i < dense.size(); ++i) EXPECT_EQ(sparse[i], dense[i]);
  EXPECT_EQ(sparse.back().size(), 2u);
  std::vector<VoxelKey> unique = keys;
  std::sort(unique.begin(), unique.end());
  unique.erase(std::unique(unique.begin(), unique.end()), unique.end());
  EXPECT_EQ(total + 2, unique.size());
}

}  // namespace
}  // namespace dangermap::planners
