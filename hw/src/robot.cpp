#include "dangermap/hw/robot.hpp"

namespace dangermap::hw {

const char* toString(RobotMode mode) noexcept {
  switch (mode) {
    case RobotMode::kNoController:
      return "NO_CONTROLLER";
    case RobotMode::kDisconnected:
      return "DISCONNECTED";
    case RobotMode::kConfirmSafety:
      return "CONFIRM_SAFETY";
    case RobotMode::kBooting:
      return "BOOTING";
    case RobotMode::kPowerOff:
      return "POWER_OFF";
    case RobotMode::kPowerOn:
      return "POWER_ON";
    case RobotMode::kIdle:
      return "IDLE";
    case RobotMode::kBackdrive:
      return "BACKDRIVE";
    case RobotMode::kRunning:
      return "RUNNING";
    case RobotMode::kUpdatingFirmware:
      return "UPDATING_FIRMWARE";
  }
  return "UNKNOWN";
}

const char* toString(SafetyMode mode) noexcept {
  switch (mode) {
    case SafetyMode::kNormal:
      return "NORMAL";
    case SafetyMode::kReduced:
      return "REDUCED";
    case SafetyMode::kProtectiveStop:
      return "PROTECTIVE_STOP";
    case SafetyMode::kRecovery:
      return "RECOVERY";
    case SafetyMode::kSafeguardStop:
      return "SAFEGUARD_STOP";
    case SafetyMode::kSystemEmergencyStop:
      return "SYSTEM_EMERGENCY_STOP";
    case SafetyMode::kRobotEmergencyStop:
      return "ROBOT_EMERGENCY_STOP";
    case SafetyMode::kViolation:
      return "VIOLATION";
    case SafetyMode::kFault:
      return "FAULT";
    case SafetyMode::kValidateJointId:
      return "VALIDATE_JOINT_ID";
    case SafetyMode::kUndefined:
      return "UNDEFINED_SAFETY_MODE";
    case SafetyMode::kAutomaticModeSafeguardStop:
      return "AUTOMATIC_MODE_SAFEGUARD_STOP";
    case SafetyMode::kSystemThreePositionEnablingStop:
      return "SYSTEM_THREE_POSITION_ENABLING_STOP";
  }
  return "UNKNOWN";
}

const char* toString(RuntimeState state) noexcept {
  switch (state) {
    case RuntimeState::kStopping:
      return "STOPPING";
    case RuntimeState::kStopped:
      return "STOPPED";
    case RuntimeState::kPlaying:
      return "PLAYING";
    case RuntimeState::kPausing:
      return "PAUSING";
    case RuntimeState::kPaused:
      return "PAUSED";
    case RuntimeState::kResuming:
      return "RESUMING";
  }
  return "UNKNOWN";
}

bool isSafetyStop(SafetyMode mode) noexcept {
  switch (mode) {
    case SafetyMode::kProtectiveStop:
    case SafetyMode::kSafeguardStop:
    case SafetyMode::kSystemEmergencyStop:
    case SafetyMode::kRobotEmergencyStop:
    case SafetyMode::kViolation:
    case SafetyMode::kFault:
    case SafetyMode::kAutomaticModeSafeguardStop:
    case SafetyMode::kSystemThreePositionEnablingStop:
      return true;
    default:
      return false;
  }
}

const char* toString(CommandStatus status) noexcept {
  switch (status) {
    case CommandStatus::kAccepted:
      return "accepted";
    case CommandStatus::kLimited:
      return "accepted with limits applied";
    case CommandStatus::kInvalid:
      return "invalid command";
    case CommandStatus::kNotConnected:
      return "not connected";
    case CommandStatus::kStaleState:
      return "stale state (stop sent)";
    case CommandStatus::kSafetyStopped:
      return "refused: safety stop until unlock";
    case CommandStatus::kHeld:
      return "refused: motion held after a fault until cleared";
    case CommandStatus::kNotReady:
      return "refused: robot not running or program not playing";
  }
  return "unknown";
}

}  // namespace dangermap::hw
