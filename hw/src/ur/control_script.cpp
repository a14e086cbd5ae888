#include "dangermap/hw/ur/control_script.hpp"

#include <cstdlib>
#include <sstream>

#include "dangermap/error.hpp"

namespace dangermap::hw::ur {
namespace {

std::optional<double> valueAfter(const std::string& text, const std::string& key) {
  const std::size_t at = text.find(key);
  if (at == std::string::npos) return std::nullopt;
  const char* begin = text.c_str() + at + key.size();
  char* end = nullptr;
  const double v = std::strtod(begin, &end);
  if (end == begin) return std::nullopt;
  return v;
}

}  // namespace

void ControlScriptConfig::validate() const {
  if (!(watchdog_s > 0) || !(stop_decel_rad_s2 > 0))
    throw makeError("ControlScriptConfig: watchdog_s ", watchdog_s, " and stop_decel_rad_s2 ",
                    stop_decel_rad_s2, " must be > 0");
}

std::string controlScript(const ControlScriptConfig& config) {
  config.validate();
  std::ostringstream s;
  s.precision(17);
  const auto f = [](int r) { return "read_input_float_register(" + std::to_string(r) + ")"; };
  const std::string counter =
      "read_input_integer_register(" + std::to_string(kCounterRegister) + ")";
  const std::string mode = "read_input_integer_register(" + std::to_string(kModeRegister) + ")";
  s << "def " << kControlProgramName << "():\n"
    << "  # dangermap velocity control, version 1: speeds from RTDE input registers\n"
    << "  textmsg(\"dangermap: speed control started\")\n"
    << "  dm_watchdog_s = " << config.watchdog_s << "\n"
    << "  dm_stop_decel = " << config.stop_decel_rad_s2 << "\n"
    << "  dm_dt = get_steptime()\n"
    << "  dm_counter = " << counter << "\n"
    << "  dm_silent_s = dm_watchdog_s\n"
    << "  while True:\n"
    << "    dm_new = " << counter << "\n"
    << "    if dm_new != dm_counter:\n"
    << "      dm_counter = dm_new\n"
    << "      dm_silent_s = 0.0\n"
    << "    else:\n"
    << "      dm_silent_s = dm_silent_s + dm_dt\n"
    << "    end\n"
    << "    dm_a = " << f(kAccelRegister) << "\n"
    << "    if " << mode << " == 1 and dm_silent_s < dm_watchdog_s:\n"
    << "      dm_qd = [" << f(kSpeedRegister0) << ", " << f(kSpeedRegister0 + 1) << ", "
    << f(kSpeedRegister0 + 2) << ", " << f(kSpeedRegister0 + 3) << ", " << f(kSpeedRegister0 + 4)
    << ", " << f(kSpeedRegister0 + 5) << "]\n"
    << "      speedj(dm_qd, dm_a, dm_dt)\n"
    << "    else:\n"
    << "      if " << mode << " == 1 or dm_a <= 0:\n"
    << "        dm_a = dm_stop_decel\n"
    << "      end\n"
    << "      stopj(dm_a)\n"
    << "      sync()\n"
    << "    end\n"
    << "  end\n"
    << "end\n";
  return s.str();
}

std::vector<std::string> controlInputRecipe() {
  std::vector<std::string> names;
  for (int i = 0; i < 6; ++i)
    names.push_back("input_double_register_" + std::to_string(kSpeedRegister0 + i));
  names.push_back("input_double_register_" + std::to_string(kAccelRegister));
  names.push_back("input_int_register_" + std::to_string(kCounterRegister));
  names.push_back("input_int_register_" + std::to_string(kModeRegister));
  return names;
}

std::optional<ControlScriptConfig> parseControlScript(const std::string& text) {
  if (text.find(std::string("def ") + kControlProgramName + "():") == std::string::npos ||
      text.find("dangermap velocity control, version 1") == std::string::npos)
    return std::nullopt;
  const auto watchdog = valueAfter(text, "dm_watchdog_s = ");
  const auto decel = valueAfter(text, "dm_stop_decel = ");
  if (!watchdog || !decel || !(*watchdog > 0) || !(*decel > 0)) return std::nullopt;
  ControlScriptConfig c;
  c.watchdog_s = *watchdog;
  c.stop_decel_rad_s2 = *decel;
  return c;
}

}  // namespace dangermap::hw::ur
