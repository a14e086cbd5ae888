#include "dangermap/hw/ur/dashboard_client.hpp"

#include <chrono>

namespace dangermap::hw::ur {
namespace {

bool startsWith(const std::string& s, const std::string& prefix) {
  return s.compare(0, prefix.size(), prefix) == 0;
}

double nowS() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

constexpr std::size_t kMaxLineBytes = 4096;

}  // namespace

std::optional<RobotMode> parseRobotMode(const std::string& reply) {
  const std::size_t colon = reply.find(':');
  const std::string name = colon == std::string::npos ? reply : reply.substr(colon + 2);
  for (int m = -1; m <= 8; ++m)
    if (name == toString(static_cast<RobotMode>(m))) return static_cast<RobotMode>(m);
  return std::nullopt;
}

std::optional<SafetyMode> parseSafetyMode(const std::string& reply) {
  const std::size_t colon = reply.find(':');
  const std::string name = colon == std::string::npos ? reply : reply.substr(colon + 2);
  for (int m = 1; m <= 13; ++m)
    if (name == toString(static_cast<SafetyMode>(m))) return static_cast<SafetyMode>(m);
  return std::nullopt;
}

bool DashboardClient::connect(const std::string& host, std::uint16_t port, double timeout_s,
                              std::string& error) {
  pending_.clear();
  socket_ = TcpSocket::connect(host, port, timeout_s, error);
  if (!socket_.valid()) return false;
  const auto greeting = readLine(timeout_s);
  if (!greeting || !startsWith(*greeting, "Connected: Universal Robots Dashboard Server")) {
    error = "dashboard at " + host + ":" + std::to_string(port) + " sent no greeting" +
            (greeting ? " (got '" + *greeting + "')" : "");
    socket_.close();
    return false;
  }
  return true;
}

std::optional<std::string> DashboardClient::readLine(double timeout_s) {
  const double deadline = nowS() + timeout_s;
  while (true) {
    const std::size_t nl = pending_.find('\n');
    if (nl != std::string::npos) {
      std::string line = pending_.substr(0, nl);
      pending_.erase(0, nl + 1);
      if (!line.empty() && line.back() == '\r') line.pop_back();
      return line;
    }
    if (pending_.size() > kMaxLineBytes) return std::nullopt;
    const double left = deadline - nowS();
    if (left <= 0) return std::nullopt;
    std::uint8_t buf[512];
    const IoResult r = socket_.readSome(buf, sizeof buf, left);
    if (r.status == IoStatus::kData)
      pending_.append(reinterpret_cast<const char*>(buf), r.bytes);
    else if (r.status != IoStatus::kTimeout)
      return std::nullopt;
  }
}

DashboardReply DashboardClient::command(const std::string& command, double timeout_s) {
  DashboardReply reply;
  if (!socket_.valid()) {
    reply.text = "dashboard not connected";
    return reply;
  }
  const std::string line = command + "\n";
  std::string error;
  if (!socket_.writeAll(line.data(), line.size(), timeout_s, error)) {
    reply.text = "dashboard: " + error;
    socket_.close();
    return reply;
  }
  const auto answer = readLine(timeout_s);
  if (!answer) {
    reply.text = "dashboard: no reply to '" + command + "'";
    socket_.close();
    return reply;
  }
  reply.ok = true;
  reply.text = *answer;
  return reply;
}

bool DashboardClient::powerOn() { return startsWith(command("power on").text, "Powering on"); }
bool DashboardClient::powerOff() { return startsWith(command("power off").text, "Powering off"); }
bool DashboardClient::brakeRelease() {
  return startsWith(command("brake release").text, "Brake releasing");
}
bool DashboardClient::play() { return startsWith(command("play").text, "Starting program"); }
bool DashboardClient::stop() { return startsWith(command("stop").text, "Stopped"); }
bool DashboardClient::unlockProtectiveStop() {
  return startsWith(command("unlock protective stop").text, "Protective stop releasing");
}
bool DashboardClient::closeSafetyPopup() {
  return startsWith(command("close safety popup").text, "closing safety popup");
}
std::optional<RobotMode> DashboardClient::robotMode() {
  const DashboardReply r = command("robotmode");
  return r.ok ? parseRobotMode(r.text) : std::nullopt;
}
std::optional<SafetyMode> DashboardClient::safetyMode() {
  const DashboardReply r = command("safetymode");
  return r.ok ? parseSafetyMode(r.text) : std::nullopt;
}

}  // namespace dangermap::hw::ur
