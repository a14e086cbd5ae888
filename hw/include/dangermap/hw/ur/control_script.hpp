#pragma once
/// @file
/// The URScript program dangermap runs on a UR controller for velocity control, and the
/// RTDE register layout it shares with the client.
///
/// The client writes, through its RTDE input recipe:
///   input_double_register_24..29  target joint speeds qd (rad/s)
///   input_double_register_30      acceleration a of speedj / deceleration of stopj (rad/s²)
///   input_int_register_24         command counter, incremented with every command
///   input_int_register_25         mode: 1 = speedj to qd, 0 = stopj
/// Every control cycle the program calls `speedj(qd, a, steptime)` in mode 1, else
/// `stopj(a)`. Its own watchdog: when the counter has not changed for `watchdog_s` the arm
/// is stopped at `stop_decel_rad_s2` and stays stopped until a new command arrives. The
/// program starts "silent" (stopped) so stale registers from an earlier client never move it.

#include <optional>
#include <string>
#include <vector>

namespace dangermap::hw::ur {

inline constexpr int kSpeedRegister0 = 24;   ///< first of six input_double_registers (qd)
inline constexpr int kAccelRegister = 30;    ///< input_double_register with a
inline constexpr int kCounterRegister = 24;  ///< input_int_register: command counter
inline constexpr int kModeRegister = 25;     ///< input_int_register: 1 speed, 0 stop
inline constexpr const char* kControlProgramName = "dangermap_speed_control";

/// Parameters baked into the program text.
struct ControlScriptConfig {
  double watchdog_s = 0.1;         ///< client silence after which the program stops the arm
  double stop_decel_rad_s2 = 4.0;  ///< leading-axis deceleration of that stop

  /// Throws dangermap::Error for a non-positive value.
  void validate() const;
};

/// The URScript program text (send it to the secondary interface, port 30002).
std::string controlScript(const ControlScriptConfig& config);

/// The RTDE input recipe the program reads, in the order the client writes it: seven
/// input_double_registers, then the counter and mode input_int_registers.
std::vector<std::string> controlInputRecipe();

/// For the simulated controller: the parameters of a dangermap control program, or nullopt
/// for any other script.
std::optional<ControlScriptConfig> parseControlScript(const std::string& text);

}  // namespace dangermap::hw::ur
