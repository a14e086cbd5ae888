#pragma once
/// @file
/// Client of the UR dashboard server (TCP 29999): newline-terminated text commands, one
/// reply line each. Not thread-safe (one caller at a time).

#include <cstdint>
#include <optional>
#include <string>

#include "dangermap/hw/robot.hpp"
#include "dangermap/hw/ur/tcp.hpp"

namespace dangermap::hw::ur {

/// A reply, or the reason there was none.
struct DashboardReply {
  bool ok = false;   ///< a reply line arrived
  std::string text;  ///< the reply line (without newline) or the error
};

class DashboardClient {
 public:
  DashboardClient() = default;

  /// Connects and reads the greeting ("Connected: Universal Robots Dashboard Server").
  /// False with `error` set on failure.
  bool connect(const std::string& host, std::uint16_t port, double timeout_s, std::string& error);
  bool connected() const noexcept { return socket_.valid(); }
  void close() noexcept { socket_.close(); }

  /// Sends `command` and returns the reply line.
  DashboardReply command(const std::string& command, double timeout_s = 2.0);

  // The commands dangermap uses; each true when the reply says it was done.
  bool powerOn();
  bool powerOff();
  bool brakeRelease();
  bool play();
  bool stop();
  bool unlockProtectiveStop();
  bool closeSafetyPopup();
  std::optional<RobotMode> robotMode();
  std::optional<SafetyMode> safetyMode();

 private:
  std::optional<std::string> readLine(double timeout_s);
  TcpSocket socket_;
  std::string pending_;
};

/// The mode named in a dashboard reply ("Robotmode: RUNNING" → kRunning).
std::optional<RobotMode> parseRobotMode(const std::string& reply);
std::optional<SafetyMode> parseSafetyMode(const std::string& reply);

}  // namespace dangermap::hw::ur
