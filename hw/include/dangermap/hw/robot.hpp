#pragma once
/// @file
/// The robot interface every arm driver implements: the simulated UR5 controller (directly,
/// in simulated time) and the RTDE/URScript client of a real or simulated UR5 (over TCP).
/// Joint order is base, shoulder, elbow, wrist 1, wrist 2, wrist 3; angles in radians,
/// speeds in rad/s, accelerations in rad/s².

#include <array>
#include <cstdint>

namespace dangermap::hw {

/// Six joint values (angles, speeds or accelerations, by context).
using Joint6 = std::array<double, 6>;

/// UR robot mode (RTDE `robot_mode`, dashboard `robotmode`), UR's numbering.
enum class RobotMode : std::int32_t {
  kNoController = -1,
  kDisconnected = 0,
  kConfirmSafety = 1,
  kBooting = 2,
  kPowerOff = 3,
  kPowerOn = 4,
  kIdle = 5,
  kBackdrive = 6,
  kRunning = 7,
  kUpdatingFirmware = 8,
};

/// UR safety mode (RTDE `safety_mode`, dashboard `safetymode`), UR's numbering.
enum class SafetyMode : std::int32_t {
  kNormal = 1,
  kReduced = 2,
  kProtectiveStop = 3,
  kRecovery = 4,
  kSafeguardStop = 5,
  kSystemEmergencyStop = 6,
  kRobotEmergencyStop = 7,
  kViolation = 8,
  kFault = 9,
  kValidateJointId = 10,
  kUndefined = 11,
  kAutomaticModeSafeguardStop = 12,
  kSystemThreePositionEnablingStop = 13,
};

/// UR program runtime state (RTDE `runtime_state`), UR's numbering.
enum class RuntimeState : std::uint32_t {
  kStopping = 0,
  kStopped = 1,
  kPlaying = 2,
  kPausing = 3,
  kPaused = 4,
  kResuming = 5,
};

/// Dashboard/RTDE spelling of a mode ("RUNNING", "PROTECTIVE_STOP", …).
const char* toString(RobotMode mode) noexcept;
const char* toString(SafetyMode mode) noexcept;
const char* toString(RuntimeState state) noexcept;

/// True for the safety modes in which the arm is stopped by the safety system and motion
/// must wait for an explicit recovery (protective, safeguard and emergency stops,
/// violation, fault).
bool isSafetyStop(SafetyMode mode) noexcept;

/// One sample of the robot's state.
struct RobotState {
  double stamp_s = 0.0;            ///< monotonic time of the sample, seconds (see driver)
  double controller_time_s = 0.0;  ///< controller's own clock (RTDE `timestamp`), seconds
  Joint6 q{};                      ///< actual joint angles, rad
  Joint6 qd{};                     ///< actual joint speeds, rad/s
  Joint6 target_q{};               ///< controller's target joint angles, rad
  RobotMode robot_mode = RobotMode::kDisconnected;
  SafetyMode safety_mode = SafetyMode::kUndefined;
  RuntimeState runtime_state = RuntimeState::kStopped;
  std::uint64_t sequence = 0;  ///< count of samples received; 0 = no sample yet
  bool connected = false;      ///< the driver is talking to the controller right now
};

/// Outcome of a motion command. Refusals are ordinary results, not exceptions.
enum class CommandStatus {
  kAccepted,       ///< sent/applied unchanged
  kLimited,        ///< sent/applied with speed or acceleration reduced to the limits
  kInvalid,        ///< non-finite or non-positive values; nothing sent
  kNotConnected,   ///< no controller connection; nothing sent
  kStaleState,     ///< no fresh state within the timeout; a stop was sent instead
  kSafetyStopped,  ///< a protective/emergency stop was seen; refused until unlock
  kHeld,           ///< motion held after a fault (disconnect, stale state) until cleared
  kNotReady,       ///< robot not running or control program not playing
};

/// Name of a status for messages ("accepted", "safety stopped", …).
const char* toString(CommandStatus status) noexcept;

/// True when the command was carried out (possibly limited).
inline bool accepted(CommandStatus s) noexcept {
  return s == CommandStatus::kAccepted || s == CommandStatus::kLimited;
}

/// A robot driven by joint speeds. Implementations document their thread-safety.
class Robot {
 public:
  virtual ~Robot() = default;

  /// The latest state sample.
  virtual RobotState state() const = 0;

  /// `speedj`: accelerate at `a_rad_s2` (leading axis; the others scaled so all arrive
  /// together) to the joint speeds `qd_rad_s` and hold them. Commands must be renewed
  /// (streamed) or the controller's watchdog stops the arm.
  virtual CommandStatus speedJ(const Joint6& qd_rad_s, double a_rad_s2) = 0;

  /// `stopj`: decelerate to rest at `a_rad_s2` (leading axis). Always attempted.
  virtual CommandStatus stop(double a_rad_s2) = 0;
};

}  // namespace dangermap::hw
