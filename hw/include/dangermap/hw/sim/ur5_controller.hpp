#pragma once
/// @file
/// A kinematic UR5 controller in simulated time: joint speeds follow `speedj`/`stopj`
/// semantics, limited in speed, acceleration and position, behind a command latency and a
/// watchdog, with a protective stop on a limit violation or a contact. Every cycle it asks an
/// injected distance model for the minimum distance between the robot and the obstacles
/// and records the minimum and the contacts.
///
/// Time is injected: the caller steps the controller (`step`, `advanceTo`) and stamps each
/// command with the simulated time it was issued; nothing here reads a clock or sleeps.

#include <cmath>
#include <cstdint>
#include <deque>
#include <functional>
#include <string>
#include <vector>

#include "dangermap/hw/robot.hpp"

namespace dangermap::hw::sim {

inline constexpr double kPi = 3.14159265358979323846;

/// Minimum distance (metres) between the robot's collision model at joint angles `q` and the
/// obstacles at simulated time `t_s`; ≤ 0 means contact. Called once per control cycle.
using DistanceModel = std::function<double(const Joint6& q, double t_s)>;

/// Settings of the simulated controller. Defaults are a UR5 (CB3 joint limits).
struct Ur5ControllerConfig {
  double rate_hz = 500.0;  ///< control rate: 500 (e-Series) or 125 (CB3)
  Joint6 q_min_rad{-2 * kPi, -2 * kPi, -2 * kPi, -2 * kPi, -2 * kPi, -2 * kPi};
  Joint6 q_max_rad{2 * kPi, 2 * kPi, 2 * kPi, 2 * kPi, 2 * kPi, 2 * kPi};
  /// Joint speed limits: 180 °/s on every joint (REFERENCE.md).
  Joint6 qd_max_rad_s{kPi, kPi, kPi, kPi, kPi, kPi};
  /// Joint acceleration limits. UR does not publish them; 15 rad/s² is the URScript
  /// manual's typical upper value for joint moves (60 % of it, 9 rad/s², is the paper's
  /// execution limit).
  Joint6 qdd_max_rad_s2{15, 15, 15, 15, 15, 15};
  /// Delay between a command's issue and its effect on the joints (servo pipeline). A
  /// command issued at t takes effect in the first cycle starting at or after t + latency.
  double command_latency_s = 0.004;
  /// A speed command not renewed within this time → controlled stop (0 disables).
  double watchdog_timeout_s = 0.1;
  double watchdog_decel_rad_s2 = 10.0;  ///< leading-axis deceleration of that stop
  /// Deceleration of a protective stop (limit violation, contact), leading axis.
  double protective_stop_decel_rad_s2 = 15.0;
  /// Distance at or below which the robot is in contact, metres.
  double contact_distance_m = 0.0;
  bool protective_stop_on_contact = true;  ///< contact while closing in → protective stop
  /// Earliest unlock after a protective stop, seconds (a real UR enforces 5 s).
  double unlock_delay_s = 0.0;
  std::size_t max_recorded_contacts = 1000;  ///< contact onsets kept (later ones counted)
  Joint6 q_initial_rad{0, -kPi / 2, kPi / 2, -kPi / 2, -kPi / 2, 0};  ///< start pose
  RobotMode initial_robot_mode = RobotMode::kRunning;                 ///< powered, brakes released

  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// Why the controller is stopping or stopped.
enum class StopCause { kNone, kCommand, kSpeedjTimeout, kWatchdog, kPositionLimit, kContact };
const char* toString(StopCause cause) noexcept;

/// One contact onset: the first cycle of a stretch with distance ≤ contact_distance_m.
struct ContactEvent {
  double t_s = 0.0;         ///< simulated time
  double distance_m = 0.0;  ///< distance reported then
  Joint6 q{};               ///< joint angles then
};

/// Everything the controller knows at the end of the last cycle.
struct Ur5ControllerStatus {
  double t_s = 0.0;  ///< simulated time
  Joint6 q{};
  Joint6 qd{};
  Joint6 target_qd{};  ///< speeds being approached
  RobotMode robot_mode = RobotMode::kRunning;
  SafetyMode safety_mode = SafetyMode::kNormal;
  StopCause last_stop_cause = StopCause::kNone;
  double last_distance_m = INFINITY;   ///< distance in the last cycle
  double min_distance_m = INFINITY;    ///< minimum over all cycles
  std::uint64_t contact_cycles = 0;    ///< cycles spent in contact
  std::uint64_t contact_onsets = 0;    ///< stretches of contact (all, recorded or not)
  std::uint64_t limited_commands = 0;  ///< commands clamped to speed/accel limits
  std::uint64_t watchdog_stops = 0;    ///< stops started by the watchdog
  std::uint64_t protective_stops = 0;  ///< protective stops
  std::uint64_t cycles = 0;            ///< cycles stepped
};

/// The simulated controller. Not thread-safe: one owner steps it and issues commands (the
/// loopback server guards it with a mutex). Implements `hw::Robot` "directly": commands are
/// stamped with the controller's current simulated time.
class Ur5Controller : public Robot {
 public:
  explicit Ur5Controller(Ur5ControllerConfig config = {}, DistanceModel distance = {});

  /// `speedj(qd, a, t)` issued at simulated time `issued_s` (normally `time()`): after the
  /// latency, accelerate at `a` (leading axis, the others scaled to arrive together) to `qd`
  /// and hold; with `t_s > 0`, stop at `a` after t seconds unless renewed. Speeds above the
  /// limits are scaled down uniformly and `a` is capped (counted in `limited_commands`).
  /// Returns kSafetyStopped/kNotReady when the safety or robot mode refuses motion.
  CommandStatus speedj(const Joint6& qd_rad_s, double a_rad_s2, double t_s, double issued_s);

  /// `stopj(a)` issued at `issued_s`: decelerate to rest, leading axis at `a`.
  CommandStatus stopj(double a_rad_s2, double issued_s);

  /// One control cycle of 1/rate_hz seconds.
  void step();

  /// Steps whole cycles until `time() >= t_s`.
  void advanceTo(double t_s);

  /// Clears a protective stop (dashboard "unlock protective stop"). False when not in a
  /// protective stop, still moving, or earlier than `unlock_delay_s` after it.
  bool unlockProtectiveStop();

  /// Forces a protective stop now (a safety input, a test).
  void triggerProtectiveStop(StopCause cause);

  /// Dashboard power/brake commands: power off stops the arm at once.
  void setRobotMode(RobotMode mode);

  double time() const noexcept { return status_.t_s; }
  double cyclePeriod() const noexcept { return dt_s_; }
  const Ur5ControllerStatus& status() const noexcept { return status_; }
  const std::vector<ContactEvent>& contacts() const noexcept { return contacts_; }
  const Ur5ControllerConfig& config() const noexcept { return config_; }

  // hw::Robot, in simulated time.
  RobotState state() const override;
  CommandStatus speedJ(const Joint6& qd_rad_s, double a_rad_s2) override;
  CommandStatus stop(double a_rad_s2) override;

 private:
  struct Command {
    bool is_stop = false;
    Joint6 qd{};
    double a = 0.0;
    double t_s = 0.0;
    double activate_s = 0.0;
  };
  CommandStatus checkMotionAllowed() const;
  void beginRamp(const Joint6& target, double a, bool stopping, StopCause cause);
  void applyDueCommands();
  void checkDistance();

  Ur5ControllerConfig config_;
  DistanceModel distance_;
  double dt_s_;
  Ur5ControllerStatus status_;
  std::deque<Command> pending_;
  Joint6 ramp_rate_{};           // per-axis |dqd/dt| of the current ramp
  double ramp_a_ = 0.0;          // leading-axis acceleration of the current ramp
  bool speed_active_ = false;    // holding/approaching a speedj target
  double expiry_s_ = 0.0;        // speedj t expiry (0 = none)
  double last_command_s_ = 0.0;  // arrival of the last speed command (watchdog)
  double protective_stop_s_ = 0.0;
  bool in_contact_ = false;
  std::vector<ContactEvent> contacts_;
};

}  // namespace dangermap::hw::sim
