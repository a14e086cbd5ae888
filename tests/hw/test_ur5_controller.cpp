// The simulated UR5 controller in simulated time: speedj/stopj semantics, limits, latency,
// watchdog, protective stops and contacts.

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>

#include "dangermap/error.hpp"
#include "dangermap/hw/sim/ur5_controller.hpp"

namespace dangermap::hw::sim {
namespace {

constexpr double kEps = 1e-9;

Ur5ControllerConfig quietConfig() {
  Ur5ControllerConfig c;
  c.watchdog_timeout_s = 0.0;  // off unless a test wants it
  return c;
}

// A toy collision model: one link of the arm, a capsule of radius 5 cm from the base along
// joint 0's angle in the x-y plane (0.5 m long), and a sphere obstacle of radius 5 cm at
// 0.4 m, 0.6 rad. Distance = centre-to-segment distance minus both radii.
double oneLinkDistance(const Joint6& q, double /*t_s*/) {
  const Eigen::Vector2d a(0, 0), b(0.5 * std::cos(q[0]), 0.5 * std::sin(q[0]));
  const Eigen::Vector2d c(0.4 * std::cos(0.6), 0.4 * std::sin(0.6));
  const double s = std::clamp((c - a).dot(b - a) / (b - a).squaredNorm(), 0.0, 1.0);
  return (a + s * (b - a) - c).norm() - 0.05 - 0.05;
}

TEST(Ur5Controller, SpeedjRampsAtTheCommandedAccelerationAndHolds) {
  Ur5Controller c(quietConfig());
  const Joint6 q0 = c.status().q;
  const double a = 2.0;
  ASSERT_EQ(c.speedj({1.0, -0.5, 0, 0, 0, 0.25}, a, 0.0, 0.0), CommandStatus::kAccepted);
  const double latency = c.config().command_latency_s;
  // Nothing moves before the latency has passed.
  c.advanceTo(latency - kEps);
  EXPECT_EQ(c.status().qd[0], 0.0);
  // Leading axis at a; the others scaled to arrive at the same time (0.5 s).
  c.advanceTo(latency + 0.25);
  EXPECT_NEAR(c.status().qd[0], 0.5, 1e-9);
  EXPECT_NEAR(c.status().qd[1], -0.25, 1e-9);
  EXPECT_NEAR(c.status().qd[5], 0.125, 1e-9);
  EXPECT_NEAR(c.status().q[0] - q0[0], 0.5 * a * 0.25 * 0.25, 1e-9);
  c.advanceTo(latency + 0.5);
  EXPECT_NEAR(c.status().qd[0], 1.0, 1e-9);
  EXPECT_NEAR(c.status().qd[1], -0.5, 1e-9);
  // Hold: constant speed, position grows linearly.
  const double q_hold = c.status().q[0];
  c.advanceTo(latency + 1.5);
  EXPECT_NEAR(c.status().qd[0], 1.0, 1e-12);
  EXPECT_NEAR(c.status().q[0] - q_hold, 1.0, 1e-9);
}

TEST(Ur5Controller, StopjDeceleratesAtTheGivenRate) {
  Ur5Controller c(quietConfig());
  c.speedj({0, 0, 1.0, 0, 0, 0}, 10.0, 0.0, 0.0);
  c.advanceTo(0.5);
  ASSERT_NEAR(c.status().qd[2], 1.0, 1e-12);
  const double t0 = c.time();
  ASSERT_EQ(c.stopj(4.0, t0), CommandStatus::kAccepted);
  const double t_active = t0 + c.config().command_latency_s;
  c.advanceTo(t_active + 0.125);
  EXPECT_NEAR(c.status().qd[2], 1.0 - 4.0 * (c.time() - t_active), 1e-9);
  EXPECT_GT(c.status().qd[2], 0.0);
  c.advanceTo(t_active + 0.25 + c.cyclePeriod());
  EXPECT_EQ(c.status().qd[2], 0.0);
  EXPECT_EQ(c.status().last_stop_cause, StopCause::kCommand);
}

TEST(Ur5Controller, SpeedjStopsAfterItsTimeUnlessRenewed) {
  Ur5Controller c(quietConfig());
  c.speedj({0.5, 0, 0, 0, 0, 0}, 5.0, 0.2, 0.0);
  c.advanceTo(0.15);
  EXPECT_NEAR(c.status().qd[0], 0.5, 1e-12);
  c.advanceTo(0.2 + c.config().command_latency_s + 0.1 + 2 * c.cyclePeriod());
  EXPECT_EQ(c.status().qd[0], 0.0);
  EXPECT_EQ(c.status().last_stop_cause, StopCause::kSpeedjTimeout);

  // Renewed every cycle (as the control program does), it keeps moving.
  Ur5Controller r(quietConfig());
  for (int k = 0; k < 500; ++k) {
    r.speedj({0.5, 0, 0, 0, 0, 0}, 5.0, r.cyclePeriod(), r.time());
    r.step();
  }
  EXPECT_NEAR(r.status().qd[0], 0.5, 1e-12);
}

TEST(Ur5Controller, HonoursSpeedAndAccelerationLimits) {
  Ur5Controller c(quietConfig());
  const auto& cfg = c.config();
  // 2π rad/s on joint 0 and π on joint 1: scaled uniformly to the π rad/s limit.
  EXPECT_EQ(c.speedj({2 * kPi, kPi, 0, 0, 0, 0}, 100.0, 0.0, 0.0), CommandStatus::kLimited);
  EXPECT_EQ(c.status().limited_commands, 1u);
  c.advanceTo(cfg.command_latency_s + 0.1);
  // Acceleration capped at 15 rad/s².
  EXPECT_NEAR(c.status().qd[0], 15.0 * 0.1, 1e-9);
  c.advanceTo(2.0);
  EXPECT_NEAR(c.status().qd[0], cfg.qd_max_rad_s[0], 1e-12);
  EXPECT_NEAR(c.status().qd[1], cfg.qd_max_rad_s[1] / 2, 1e-12);
  EXPECT_EQ(c.speedj({0, 0, 0, 0, 0, NAN}, 1.0, 0.0, c.time()), CommandStatus::kInvalid);
  EXPECT_EQ(c.speedj({0, 0, 0, 0, 0, 0}, -1.0, 0.0, c.time()), CommandStatus::kInvalid);
}

TEST(Ur5Controller, PositionLimitIsAProtectiveStopUntilUnlocked) {
  Ur5ControllerConfig cfg = quietConfig();
  cfg.q_initial_rad[0] = 0.0;
  cfg.q_max_rad[0] = 0.3;
  Ur5Controller c(cfg);
  c.speedj({1.0, 0, 0, 0, 0, 0}, 5.0, 0.0, 0.0);
  c.advanceTo(1.0);
  EXPECT_EQ(c.status().safety_mode, SafetyMode::kProtectiveStop);
  EXPECT_EQ(c.status().last_stop_cause, StopCause::kPositionLimit);
  EXPECT_LE(c.status().q[0], 0.3);
  EXPECT_EQ(c.status().qd[0], 0.0);
  EXPECT_EQ(c.speedj({-0.2, 0, 0, 0, 0, 0}, 1.0, 0.0, c.time()), CommandStatus::kSafetyStopped);
  EXPECT_EQ(c.speedJ({-0.2, 0, 0, 0, 0, 0}, 1.0), CommandStatus::kSafetyStopped);
  ASSERT_TRUE(c.unlockProtectiveStop());
  EXPECT_EQ(c.speedj({-0.2, 0, 0, 0, 0, 0}, 1.0, 0.0, c.time()), CommandStatus::kAccepted);
  c.advanceTo(c.time() + 0.5);
  EXPECT_LT(c.status().q[0], 0.3);
  EXPECT_EQ(c.status().safety_mode, SafetyMode::kNormal);
}

TEST(Ur5Controller, UnlockWaitsForTheUnlockDelay) {
  Ur5ControllerConfig cfg = quietConfig();
  cfg.unlock_delay_s = 0.5;
  Ur5Controller c(cfg);
  c.triggerProtectiveStop(StopCause::kCommand);
  c.advanceTo(0.2);
  EXPECT_FALSE(c.unlockProtectiveStop());
  c.advanceTo(0.5);
  EXPECT_TRUE(c.unlockProtectiveStop());
}

TEST(Ur5Controller, WatchdogStopsTheArmWhenCommandsStop) {
  Ur5ControllerConfig cfg;
  cfg.watchdog_timeout_s = 0.1;
  cfg.watchdog_decel_rad_s2 = 10.0;
  Ur5Controller c(cfg);
  double last_command = 0;
  for (int k = 0; k < 250; ++k) {  // stream for 0.5 s
    last_command = c.time();
    c.speedj({0, 1.0, 0, 0, 0, 0}, 5.0, 0.0, last_command);
    c.step();
  }
  ASSERT_NEAR(c.status().qd[1], 1.0, 1e-12);
  // Silent: still moving until the watchdog time, stopped by timeout + v/decel + a cycle.
  c.advanceTo(last_command + 0.1 - 0.01);
  EXPECT_NEAR(c.status().qd[1], 1.0, 1e-12);
  c.advanceTo(last_command + 0.1 + 1.0 / 10.0 + 2 * c.cyclePeriod());
  EXPECT_EQ(c.status().qd[1], 0.0);
  EXPECT_EQ(c.status().last_stop_cause, StopCause::kWatchdog);
  EXPECT_EQ(c.status().watchdog_stops, 1u);
}

TEST(Ur5Controller, CapsuleDrivenThroughAnObstacleRecordsAContact) {
  Ur5ControllerConfig cfg = quietConfig();
  cfg.q_initial_rad[0] = 0.0;
  cfg.protective_stop_on_contact = false;
  Ur5Controller c(cfg, oneLinkDistance);
  EXPECT_GT(c.status().min_distance_m, 0.0);
  c.speedj({1.0, 0, 0, 0, 0, 0}, 10.0, 0.0, 0.0);
  c.advanceTo(1.5);  // sweeps 0 → ~1.45 rad, through the sphere at 0.6 rad
  ASSERT_EQ(c.contacts().size(), 1u);
  EXPECT_EQ(c.status().contact_onsets, 1u);
  EXPECT_GT(c.status().contact_cycles, 10u);
  EXPECT_LE(c.contacts()[0].distance_m, 0.0);
  EXPECT_LT(c.contacts()[0].q[0], 0.6);  // contact begins before the centre line
  EXPECT_LT(c.status().min_distance_m, -0.05);
  EXPECT_GT(c.status().last_distance_m, 0.0);  // out on the other side
  EXPECT_EQ(c.status().safety_mode, SafetyMode::kNormal);
}

TEST(Ur5Controller, ContactIsAProtectiveStopAndMovingAwayIsAllowedAfterUnlock) {
  Ur5ControllerConfig cfg = quietConfig();
  cfg.q_initial_rad[0] = 0.0;
  Ur5Controller c(cfg, oneLinkDistance);
  c.speedj({0.5, 0, 0, 0, 0, 0}, 10.0, 0.0, 0.0);
  c.advanceTo(3.0);
  EXPECT_EQ(c.status().safety_mode, SafetyMode::kProtectiveStop);
  EXPECT_EQ(c.status().last_stop_cause, StopCause::kContact);
  EXPECT_EQ(c.status().qd[0], 0.0);
  EXPECT_LT(c.status().q[0], 0.6);  // stopped short of driving through
  EXPECT_EQ(c.contacts().size(), 1u);
  EXPECT_EQ(c.speedJ({0.5, 0, 0, 0, 0, 0}, 1.0), CommandStatus::kSafetyStopped);
  ASSERT_TRUE(c.unlockProtectiveStop());
  c.speedJ({-0.5, 0, 0, 0, 0, 0}, 10.0);
  c.advanceTo(c.time() + 0.5);
  EXPECT_EQ(c.status().safety_mode, SafetyMode::kNormal);
  EXPECT_GT(c.status().last_distance_m, 0.0);
}

TEST(Ur5Controller, RunsAt125HzWithTheSameSemantics) {
  Ur5ControllerConfig cfg = quietConfig();
  cfg.rate_hz = 125.0;
  Ur5Controller c(cfg);
  EXPECT_DOUBLE_EQ(c.cyclePeriod(), 0.008);
  c.speedj({0, 0, 0, 0.4, 0, 0}, 1.0, 0.0, 0.0);
  // 4 ms latency rounds up to the next 8 ms cycle.
  c.advanceTo(0.008 + 0.2);
  EXPECT_NEAR(c.status().qd[3], 0.2, 1e-9);
  c.advanceTo(1.0);
  EXPECT_NEAR(c.status().qd[3], 0.4, 1e-12);
}

TEST(Ur5Controller, PowerOffRefusesMotion) {
  Ur5Controller c(quietConfig());
  c.setRobotMode(RobotMode::kPowerOff);
  EXPECT_EQ(c.speedJ({0.1, 0, 0, 0, 0, 0}, 1.0), CommandStatus::kNotReady);
  c.setRobotMode(RobotMode::kRunning);
  EXPECT_EQ(c.speedJ({0.1, 0, 0, 0, 0, 0}, 1.0), CommandStatus::kAccepted);
}

TEST(Ur5Controller, RejectsBadConfiguration) {
  Ur5ControllerConfig cfg;
  cfg.rate_hz = 300;
  EXPECT_THROW(Ur5Controller{cfg}, Error);
  cfg = Ur5ControllerConfig{};
  cfg.q_initial_rad[2] = 10.0;
  EXPECT_THROW(Ur5Controller{cfg}, Error);
  cfg = Ur5ControllerConfig{};
  cfg.command_latency_s = -1;
  EXPECT_THROW(Ur5Controller{cfg}, Error);
}

}  // namespace
}  // namespace dangermap::hw::sim
