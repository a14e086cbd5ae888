// The UR client against the simulated UR5 over loopback TCP: handshake, state rate,
// speedj semantics, watchdogs, reconnection, protective stops, hostile byte streams and
// the command-to-motion latency. Timeouts are generous; assertions are on behaviour and on
// simulated time, never on wall-clock speed.

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <functional>
#include <iostream>
#include <thread>

#include "dangermap/hw/sim/ur5_server.hpp"
#include "dangermap/hw/ur/dashboard_client.hpp"
#include "dangermap/hw/ur/rtde_protocol.hpp"
#include "dangermap/hw/ur/tcp.hpp"
#include "dangermap/hw/ur/ur_client.hpp"

namespace dangermap::hw {
namespace {

using sim::Ur5Server;
using sim::Ur5ServerConfig;
using ur::UrClient;
using ur::UrClientConfig;

bool waitUntil(const std::function<bool()>& done, double timeout_s = 10.0) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (std::chrono::steady_clock::now() < deadline) {
    if (done()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return done();
}

bool atRest(const Joint6& qd) {
  return std::all_of(qd.begin(), qd.end(), [](double v) { return v == 0.0; });
}

Ur5ServerConfig serverConfig(double rate_hz = 500.0) {
  Ur5ServerConfig c;
  c.rtde_port = c.script_port = c.dashboard_port = 0;  // ephemeral: tests run in parallel
  c.controller.rate_hz = rate_hz;
  if (rate_hz == 125.0) c.version = {3, 15, 0, 0};
  return c;
}

UrClientConfig clientConfig(const Ur5Server& server, double frequency_hz = 500.0) {
  UrClientConfig c;
  c.rtde_port = server.rtdePort();
  c.script_port = server.scriptPort();
  c.dashboard_port = server.dashboardPort();
  c.frequency_hz = frequency_hz;
  c.state_timeout_s = 0.25;  // loaded 2-core machine, sanitizers
  c.connection_timeout_s = 2.0;
  return c;
}

// Connected, state streaming, control program playing.
bool ready(const UrClient& client, double timeout_s = 10.0) {
  return waitUntil(
      [&] {
        const RobotState s = client.state();
        return s.connected && s.runtime_state == RuntimeState::kPlaying;
      },
      timeout_s);
}

// Streams speedJ every ~4 ms until `until` holds (or the time-out).
bool streamUntil(UrClient& client, const Joint6& qd, double a, const std::function<bool()>& until,
                 double timeout_s = 10.0) {
  return waitUntil(
      [&] {
        client.speedJ(qd, a);
        std::this_thread::sleep_for(std::chrono::milliseconds(3));
        return until();
      },
      timeout_s);
}

TEST(UrLoopback, HandshakeNegotiatesAndStartsTheControlProgram) {
  Ur5Server server(serverConfig());
  UrClient client(clientConfig(server));
  ASSERT_TRUE(ready(client)) << client.stats().last_error;
  const auto stats = client.stats();
  EXPECT_EQ(stats.connects, 1u);
  EXPECT_EQ(stats.version.major, 5u);
  EXPECT_EQ(stats.version.minor, 11u);
  const RobotState s = client.state();
  EXPECT_EQ(s.robot_mode, RobotMode::kRunning);
  EXPECT_EQ(s.safety_mode, SafetyMode::kNormal);
  EXPECT_EQ(server.runtimeState(), RuntimeState::kPlaying);
  const auto st = server.status();
  for (int i = 0; i < 6; ++i) EXPECT_NEAR(s.q[i], st.q[i], 1e-12);
  EXPECT_GT(s.controller_time_s, 0.0);
  EXPECT_GT(s.sequence, 0u);
}

// Median spacing of controller timestamps over `n` consecutive samples.
double medianStateSpacing(const UrClient& client, int n) {
  std::vector<double> stamps;
  std::uint64_t seen = 0;
  waitUntil(
      [&] {
        const RobotState s = client.state();
        if (s.sequence != seen) {
          seen = s.sequence;
          stamps.push_back(s.controller_time_s);
        }
        return static_cast<int>(stamps.size()) >= n;
      },
      30.0);
  std::vector<double> d;
  for (std::size_t i = 1; i < stamps.size(); ++i) d.push_back(stamps[i] - stamps[i - 1]);
  if (d.empty()) return 0.0;
  std::nth_element(d.begin(), d.begin() + d.size() / 2, d.end());
  return d[d.size() / 2];
}

TEST(UrLoopback, StateArrivesAtTheSetRate) {
  {
    Ur5Server server(serverConfig(500.0));
    UrClient client(clientConfig(server, 500.0));
    ASSERT_TRUE(ready(client));
    EXPECT_NEAR(medianStateSpacing(client, 200), 1.0 / 500, 1e-9);
  }
  {
    Ur5Server server(serverConfig(500.0));
    UrClient client(clientConfig(server, 125.0));  // a slower subscription
    ASSERT_TRUE(ready(client));
    EXPECT_NEAR(medianStateSpacing(client, 60), 1.0 / 125, 1e-9);
  }
  {
    Ur5Server server(serverConfig(125.0));  // a CB3
    UrClient client(clientConfig(server, 125.0));
    ASSERT_TRUE(ready(client));
    EXPECT_EQ(client.stats().version.major, 3u);
    EXPECT_NEAR(medianStateSpacing(client, 60), 1.0 / 125, 1e-9);
  }
}

TEST(UrLoopback, SpeedJRampsHoldsAndStopsAsSpeedjSays) {
  Ur5Server server(serverConfig());
  UrClient client(clientConfig(server));
  ASSERT_TRUE(ready(client));
  const double a = 1.0, v = 0.3;
  // Ramp: sample the controller while joint 0 accelerates; slope = a in simulated time.
  std::vector<std::pair<double, double>> ramp;
  ASSERT_TRUE(streamUntil(client, {v, 0, 0, 0, 0, 0}, a, [&] {
    const auto st = server.status();
    if (st.qd[0] > 0 && st.qd[0] < v) ramp.emplace_back(st.t_s, st.qd[0]);
    return st.qd[0] == v;
  }));
  ASSERT_GE(ramp.size(), 2u);
  const auto& [t1, v1] = ramp.front();
  const auto& [t2, v2] = ramp.back();
  ASSERT_GT(t2, t1);
  EXPECT_NEAR((v2 - v1) / (t2 - t1), a, 1e-6);
  // Hold.
  ASSERT_TRUE(streamUntil(client, {v, 0, 0, 0, 0, 0}, a, [&] { return true; }));
  auto st = server.status();
  EXPECT_EQ(st.qd[0], v);
  for (int i = 1; i < 6; ++i) EXPECT_EQ(st.qd[i], 0.0);
  // The client sees it too.
  ASSERT_TRUE(waitUntil([&] { return client.state().qd[0] == v; }));
  // Stop at 2 rad/s²: slope −2 in simulated time.
  ASSERT_TRUE(accepted(client.stop(2.0)));
  std::vector<std::pair<double, double>> decel;
  ASSERT_TRUE(waitUntil([&] {
    const auto s = server.status();
    if (s.qd[0] > 0 && s.qd[0] < v) decel.emplace_back(s.t_s, s.qd[0]);
    return s.qd[0] == 0.0;
  }));
  ASSERT_GE(decel.size(), 2u);
  ASSERT_GT(decel.back().first, decel.front().first);
  EXPECT_NEAR(
      (decel.back().second - decel.front().second) / (decel.back().first - decel.front().first),
      -2.0, 1e-6);
}

TEST(UrLoopback, ClientSideLimitsAreHalfSpeedAndSixtyPercentAcceleration) {
  Ur5Server server(serverConfig());
  UrClient client(clientConfig(server));
  ASSERT_TRUE(ready(client));
  EXPECT_EQ(client.speedJ({3.0, 0, 0, 0, 0, 0}, 1.0), CommandStatus::kLimited);
  EXPECT_EQ(client.speedJ({0.1, 0, 0, 0, 0, 0}, 100.0), CommandStatus::kLimited);
  EXPECT_EQ(client.speedJ({0.1, 0, 0, 0, 0, 0}, 1.0), CommandStatus::kAccepted);
  EXPECT_EQ(client.speedJ({NAN, 0, 0, 0, 0, 0}, 1.0), CommandStatus::kInvalid);
  const double limit = 0.5 * 3.14159265358979;
  double peak = 0.0;
  ASSERT_TRUE(streamUntil(client, {3.0, -1.5, 0, 0, 0, 0}, 100.0, [&] {
    const auto st = server.status();
    peak = std::max(peak, st.qd[0]);
    return std::abs(st.qd[0] - limit) < 1e-9;
  }));
  const auto st = server.status();
  EXPECT_NEAR(st.qd[1], -limit / 2, 1e-9);  // direction kept
  EXPECT_LE(peak, limit + 1e-9);
  client.stop(10.0);
}

TEST(UrLoopback, ClientSilenceStopsTheArmWithinTheScriptWatchdog) {
  Ur5Server server(serverConfig());
  UrClientConfig cc = clientConfig(server);
  cc.script.watchdog_s = 0.1;
  cc.script.stop_decel_rad_s2 = 4.0;
  UrClient client(cc);
  ASSERT_TRUE(ready(client));
  // One command, then silence.
  ASSERT_EQ(client.speedJ({0, 0.2, 0, 0, 0, 0}, 2.0), CommandStatus::kAccepted);
  double t_start = -1;
  ASSERT_TRUE(waitUntil([&] {
    const auto st = server.status();
    if (t_start < 0 && st.qd[1] != 0) t_start = st.t_s;
    return t_start >= 0 && st.qd[1] == 0.0;
  }));
  const auto st = server.status();
  // Moving at most watchdog + the ramp down from ≤ 0.2 rad/s at 4 rad/s² + a few cycles.
  EXPECT_LE(st.t_s - t_start, 0.1 + 0.2 / 4.0 + 0.02);
  EXPECT_GT(st.q[1] - (-3.14159265358979 / 2), 0.0);
  EXPECT_EQ(server.runtimeState(), RuntimeState::kPlaying);  // the program waits, not ends
}

TEST(UrLoopback, DroppedConnectionStopsTheArmReconnectsAndNeverResumesByItself) {
  Ur5Server server(serverConfig());
  UrClient client(clientConfig(server));
  ASSERT_TRUE(ready(client));
  ASSERT_TRUE(
      streamUntil(client, {0.3, 0, 0, 0, 0, 0}, 3.0, [&] { return server.status().qd[0] == 0.3; }));
  server.dropRtdeConnections();
  // The client's commands stop reaching the controller: the script watchdog stops the arm.
  ASSERT_TRUE(waitUntil([&] {
    client.speedJ({0.3, 0, 0, 0, 0, 0}, 3.0);  // a naive caller keeps streaming
    return atRest(server.status().qd);
  }));
  // The client reconnects with back-off and streams state again.
  ASSERT_TRUE(waitUntil([&] { return client.stats().connects >= 2 && client.state().connected; }))
      << client.stats().last_error;
  EXPECT_GE(client.stats().connection_losses, 1u);
  ASSERT_TRUE(client.waitForState(5.0));
  EXPECT_TRUE(client.held());
  // No motion resumes by itself, even with a caller that keeps streaming.
  for (int i = 0; i < 100; ++i) {
    EXPECT_FALSE(accepted(client.speedJ({0.3, 0, 0, 0, 0, 0}, 3.0)));
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  EXPECT_TRUE(atRest(server.status().qd));
  EXPECT_TRUE(atRest(client.state().qd));
  // An explicit clear, then a new command, moves it again.
  ASSERT_TRUE(ready(client));
  ASSERT_TRUE(client.clearHold());
  EXPECT_TRUE(
      streamUntil(client, {0.1, 0, 0, 0, 0, 0}, 3.0, [&] { return server.status().qd[0] == 0.1; }));
  client.stop(5.0);
}

TEST(UrLoopback, ProtectiveStopRefusesMotionUntilDashboardUnlock) {
  Ur5Server server(serverConfig());
  UrClient client(clientConfig(server));
  ASSERT_TRUE(ready(client));
  ASSERT_TRUE(
      streamUntil(client, {0, 0, 0, 0.2, 0, 0}, 3.0, [&] { return server.status().qd[3] == 0.2; }));
  server.triggerProtectiveStop();
  ASSERT_TRUE(waitUntil([&] { return client.state().safety_mode == SafetyMode::kProtectiveStop; }));
  EXPECT_EQ(client.speedJ({0, 0, 0, 0.2, 0, 0}, 3.0), CommandStatus::kSafetyStopped);
  ASSERT_TRUE(waitUntil([&] { return atRest(server.status().qd); }));

  // Someone else unlocks at the pendant/dashboard: the client still refuses (latched).
  ur::DashboardClient dashboard;
  std::string error;
  ASSERT_TRUE(dashboard.connect("127.0.0.1", server.dashboardPort(), 5.0, error)) << error;
  ASSERT_TRUE(dashboard.unlockProtectiveStop());
  ASSERT_TRUE(waitUntil([&] { return client.state().safety_mode == SafetyMode::kNormal; }));
  EXPECT_EQ(client.speedJ({0, 0, 0, 0.2, 0, 0}, 3.0), CommandStatus::kSafetyStopped);
  EXPECT_TRUE(client.safetyLatched());
  EXPECT_TRUE(atRest(server.status().qd));

  // The explicit unlock through the client's dashboard path releases it.
  server.triggerProtectiveStop();
  ASSERT_TRUE(waitUntil([&] { return atRest(server.status().qd); }));
  std::string message;
  ASSERT_TRUE(client.unlockProtectiveStop(10.0, message)) << message;
  EXPECT_FALSE(client.safetyLatched());
  EXPECT_TRUE(
      streamUntil(client, {0, 0, 0, 0.1, 0, 0}, 3.0, [&] { return server.status().qd[3] == 0.1; }));
  client.stop(5.0);
}

TEST(UrLoopback, DashboardReportsModesAndPowerOffRefusesMotion) {
  Ur5Server server(serverConfig());
  UrClient client(clientConfig(server));
  ASSERT_TRUE(ready(client));
  ur::DashboardClient d;
  std::string error;
  ASSERT_TRUE(d.connect("127.0.0.1", server.dashboardPort(), 5.0, error)) << error;
  EXPECT_EQ(d.robotMode(), RobotMode::kRunning);
  EXPECT_EQ(d.safetyMode(), SafetyMode::kNormal);
  EXPECT_EQ(d.command("programState").text, "PLAYING dangermap_speed_control");
  EXPECT_EQ(d.command("no such command").text.rfind("could not understand", 0), 0u);
  ASSERT_TRUE(d.powerOff());
  ASSERT_TRUE(waitUntil([&] { return client.state().robot_mode == RobotMode::kPowerOff; }));
  EXPECT_EQ(client.speedJ({0.1, 0, 0, 0, 0, 0}, 1.0), CommandStatus::kNotReady);
  ASSERT_TRUE(d.powerOn());
  ASSERT_TRUE(d.brakeRelease());
  EXPECT_EQ(d.robotMode(), RobotMode::kRunning);
  ASSERT_TRUE(d.play());
  ASSERT_TRUE(ready(client));
  EXPECT_TRUE(accepted(client.speedJ({0.1, 0, 0, 0, 0, 0}, 1.0)));
  EXPECT_EQ(d.command("quit").text, "Disconnected");
}

TEST(UrLoopback, SecondClientCannotTakeTheInputRegisters) {
  Ur5Server server(serverConfig());
  UrClient first(clientConfig(server));
  ASSERT_TRUE(ready(first));
  UrClientConfig cc = clientConfig(server);
  cc.send_control_script = false;
  UrClient second(cc);
  ASSERT_TRUE(waitUntil([&] { return second.stats().failed_attempts >= 1; }));
  EXPECT_NE(second.stats().last_error.find("IN_USE"), std::string::npos)
      << second.stats().last_error;
  EXPECT_TRUE(first.state().connected);
  EXPECT_TRUE(accepted(first.speedJ({0.05, 0, 0, 0, 0, 0}, 1.0)));
}

// ---- hostile byte streams at the simulated controller ----------------------------------

struct RawRtde {
  ur::TcpSocket socket;
  ur::RtdeFramer framer;
  explicit RawRtde(std::uint16_t port) {
    std::string error;
    socket = ur::TcpSocket::connect("127.0.0.1", port, 5.0, error);
  }
  bool send(const std::vector<std::uint8_t>& bytes) {
    std::string error;
    return socket.writeAll(bytes.data(), bytes.size(), 5.0, error);
  }
  // The next package, or type 0 when the connection closed / timed out.
  ur::RtdePackage next(double timeout_s = 10.0) {
    ur::RtdePackage p;
    const auto deadline =
        std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < deadline) {
      if (framer.next(p) == ur::FrameStatus::kPackage) return p;
      std::uint8_t buf[4096];
      const ur::IoResult r = socket.readSome(buf, sizeof buf, 0.1);
      if (r.status == ur::IoStatus::kData)
        framer.feed(buf, r.bytes);
      else if (r.status != ur::IoStatus::kTimeout)
        break;
    }
    return ur::RtdePackage{};
  }
  bool closedByPeer(double timeout_s = 10.0) {
    const auto deadline =
        std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < deadline) {
      std::uint8_t buf[4096];
      const ur::IoResult r = socket.readSome(buf, sizeof buf, 0.1);
      if (r.status == ur::IoStatus::kClosed || r.status == ur::IoStatus::kError) return true;
    }
    return false;
  }
};

TEST(UrLoopback, ControllerAnswersCoalescedRequestsAndReportsBadOnes) {
  Ur5Server server(serverConfig());
  RawRtde raw(server.rtdePort());
  ASSERT_TRUE(raw.socket.valid());
  // Two requests in one write, the second split into single bytes after it.
  auto both = ur::encodeProtocolVersionRequest(2);
  const auto v = ur::encodeEmptyRequest(ur::RtdeCommand::kGetUrControlVersion);
  both.insert(both.end(), v.begin(), v.end());
  ASSERT_TRUE(raw.send(both));
  EXPECT_EQ(raw.next().type, 'V');
  EXPECT_EQ(raw.next().type, 'v');
  // Unknown type: an 'M' warning, the connection stays usable.
  ASSERT_TRUE(raw.send(ur::encodePackage(static_cast<ur::RtdeCommand>('X'), {1, 2})));
  auto m = raw.next();
  ASSERT_EQ(m.type, 'M');
  std::string error;
  auto text = ur::decodeTextMessage(m, error);
  ASSERT_TRUE(text) << error;
  EXPECT_NE(text->message.find("unknown RTDE package type"), std::string::npos);
  // Truncated request payloads: 'M' errors.
  ASSERT_TRUE(raw.send(ur::encodePackage(ur::RtdeCommand::kRequestProtocolVersion, {2})));
  EXPECT_EQ(raw.next().type, 'M');
  ASSERT_TRUE(raw.send(ur::encodePackage(ur::RtdeCommand::kDataPackage, {9, 0, 0})));
  EXPECT_EQ(raw.next().type, 'M');
  ASSERT_TRUE(raw.send(ur::encodeSetupOutputsRequest(500.0, {"timestamp", "no_such_field"})));
  const auto reply = ur::decodeSetupReply(raw.next(), error);
  ASSERT_TRUE(reply) << error;
  EXPECT_EQ(reply->types[1], "NOT_FOUND");
  EXPECT_EQ(reply->recipe_id, 0);
  // Still fine.
  ASSERT_TRUE(raw.send(ur::encodeProtocolVersionRequest(2)));
  EXPECT_EQ(raw.next().type, 'V');
  // An oversized header: an 'M' error, then the controller closes the connection.
  const std::vector<std::uint8_t> huge = {0xFF, 0xFF, 'U', 0, 0, 0};
  ASSERT_TRUE(raw.send(huge));
  m = raw.next();
  ASSERT_EQ(m.type, 'M');
  text = ur::decodeTextMessage(m, error);
  ASSERT_TRUE(text);
  EXPECT_NE(text->message.find("exceeds"), std::string::npos) << text->message;
  EXPECT_TRUE(raw.closedByPeer());
  // Garbage from another connection, then a real client still works.
  {
    RawRtde junk(server.rtdePort());
    std::vector<std::uint8_t> bytes(5000);
    for (std::size_t i = 0; i < bytes.size(); ++i)
      bytes[i] = static_cast<std::uint8_t>(i * 131 + 7);
    junk.send(bytes);
    EXPECT_TRUE(junk.closedByPeer());
  }
  UrClient client(clientConfig(server));
  EXPECT_TRUE(ready(client));
}

// A fake controller for client-side failure modes: answers the handshake (optionally
// dribbling every reply byte by byte after a text message and an unknown package in the
// same write), records the client's input packages, then hands the socket to `stream`.
class FakeController {
 public:
  using Stream = std::function<void(ur::TcpSocket&, FakeController&)>;
  FakeController(bool hostile, Stream stream)
      : listener_("127.0.0.1", 0), hostile_(hostile), stream_(std::move(stream)) {
    for (const auto& name : ur::clientOutputRecipe())
      types_.push_back(name == "timestamp"       ? ur::RtdeType::kDouble
                       : name == "robot_mode"    ? ur::RtdeType::kInt32
                       : name == "safety_mode"   ? ur::RtdeType::kInt32
                       : name == "runtime_state" ? ur::RtdeType::kUint32
                                                 : ur::RtdeType::kVector6d);
    thread_ = std::thread([this] { run(); });
  }
  ~FakeController() {
    stop_ = true;
    thread_.join();
  }
  std::uint16_t port() const { return listener_.port(); }
  bool stopping() const { return stop_; }
  int sessions() const { return sessions_; }
  int lastMode() const { return last_mode_; }
  int stopsReceived() const { return stops_; }

  // A data package at controller time t: robot RUNNING, safety NORMAL, program PLAYING.
  std::vector<std::uint8_t> data(double t) const {
    std::vector<ur::RtdeValue> values;
    int ints = 0;
    for (auto type : types_) {
      ur::RtdeValue v{type, {}};
      if (type == ur::RtdeType::kDouble) v.v[0] = t;
      if (type == ur::RtdeType::kInt32) v.v[0] = ints++ == 0 ? 7 : 1;
      if (type == ur::RtdeType::kUint32) v.v[0] = 2;
      values.push_back(v);
    }
    return ur::encodeData(1, values);
  }
  // Reads (and records) whatever the client sent within `timeout_s`; false on EOF.
  bool pump(ur::TcpSocket& s, double timeout_s) {
    std::uint8_t buf[1024];
    const ur::IoResult r = s.readSome(buf, sizeof buf, timeout_s);
    if (r.status == ur::IoStatus::kClosed || r.status == ur::IoStatus::kError) return false;
    if (r.status == ur::IoStatus::kData) framer_.feed(buf, r.bytes);
    ur::RtdePackage p;
    while (framer_.next(p) == ur::FrameStatus::kPackage) handle(s, p);
    return true;
  }

 private:
  void send(ur::TcpSocket& s, std::vector<std::uint8_t> bytes, bool preamble) {
    std::string error;
    if (hostile_ && preamble) {
      auto m = ur::encodeTextMessage({"hello", "fake", 3});
      auto x = ur::encodePackage(static_cast<ur::RtdeCommand>('Z'), {1, 2, 3, 4});
      m.insert(m.end(), x.begin(), x.end());
      bytes.insert(bytes.begin(), m.begin(), m.end());
    }
    if (!hostile_) {
      s.writeAll(bytes.data(), bytes.size(), 1.0, error);
      return;
    }
    for (std::uint8_t b : bytes) s.writeAll(&b, 1, 1.0, error);
  }
  void handle(ur::TcpSocket& s, const ur::RtdePackage& p) {
    switch (p.type) {
      case 'V':
        send(s, ur::encodeAccepted(ur::RtdeCommand::kRequestProtocolVersion, true), true);
        break;
      case 'v':
        send(s, ur::encodeControllerVersion({5, 9, 0, 0}), true);
        break;
      case 'O': {
        ur::RtdeSetupReply reply{1, {}};
        for (auto t : types_) reply.types.push_back(ur::toString(t));
        send(s, ur::encodeSetupReply(ur::RtdeCommand::kSetupOutputs, reply), false);
        break;
      }
      case 'I':
        send(s,
             ur::encodeSetupReply(ur::RtdeCommand::kSetupInputs,
                                  {1,
                                   {"DOUBLE", "DOUBLE", "DOUBLE", "DOUBLE", "DOUBLE", "DOUBLE",
                                    "DOUBLE", "INT32", "INT32"}}),
             false);
        break;
      case 'S':
        send(s, ur::encodeAccepted(ur::RtdeCommand::kStart, true), false);
        started_ = true;
        break;
      case 'U': {
        std::string error;
        std::vector<ur::RtdeType> in(7, ur::RtdeType::kDouble);
        in.push_back(ur::RtdeType::kInt32);
        in.push_back(ur::RtdeType::kInt32);
        const auto d = ur::decodeData(p, in, error);
        if (d) {
          last_mode_ = static_cast<int>(d->values[8].v[0]);
          if (last_mode_ == 0) ++stops_;
        }
        break;
      }
      default:
        break;
    }
  }
  void run() {
    while (!stop_) {
      ur::TcpSocket s = listener_.accept(0.05);
      if (!s.valid()) continue;
      ++sessions_;
      framer_.reset();
      started_ = false;
      while (!stop_ && !started_)
        if (!pump(s, 0.1)) break;
      if (started_) stream_(s, *this);
    }
  }

  ur::TcpListener listener_;
  bool hostile_;
  Stream stream_;
  std::vector<ur::RtdeType> types_;
  std::thread thread_;
  std::atomic<bool> stop_{false};
  std::atomic<int> sessions_{0}, last_mode_{-1}, stops_{0};
  ur::RtdeFramer framer_;
  bool started_ = false;
};

UrClientConfig fakeClientConfig(const FakeController& fake) {
  UrClientConfig cc;
  cc.rtde_port = fake.port();
  cc.send_control_script = false;
  cc.state_timeout_s = 0.3;
  cc.connection_timeout_s = 5.0;
  return cc;
}

TEST(UrLoopback, ClientSurvivesPartialCoalescedUnknownAndOversizedPackages) {
  FakeController fake(true, [](ur::TcpSocket& s, FakeController& f) {
    std::vector<std::uint8_t> burst;  // ten data packages in one write
    for (int k = 1; k <= 10; ++k) {
      const auto d = f.data(0.002 * k);
      burst.insert(burst.end(), d.begin(), d.end());
    }
    std::string error;
    s.writeAll(burst.data(), burst.size(), 1.0, error);
    f.pump(s, 0.05);
    const std::vector<std::uint8_t> huge = {0xF0, 0x00, 'U'};
    s.writeAll(huge.data(), huge.size(), 1.0, error);
    while (!f.stopping() && f.pump(s, 0.05)) {
    }
  });
  UrClient client(fakeClientConfig(fake));
  ASSERT_TRUE(waitUntil([&] { return client.stats().packages >= 10; }))
      << client.stats().last_error;
  EXPECT_GE(client.stats().unknown_packages, 1u);
  EXPECT_GE(client.stats().text_messages, 1u);
  // The oversized package ends the connection with a clear error; the client reconnects.
  ASSERT_TRUE(waitUntil([&] { return client.stats().connects >= 2; })) << client.stats().last_error;
  EXPECT_GE(client.stats().connection_losses, 1u);
  EXPECT_GE(fake.sessions(), 2);
  EXPECT_GT(client.state().controller_time_s, 0.0);
  EXPECT_LE(client.state().controller_time_s, 0.02 + 1e-12);
}

TEST(UrLoopback, StaleStateSendsAStopAndHoldsMotionUntilCleared) {
  std::atomic<bool> silent{false};
  FakeController fake(false, [&](ur::TcpSocket& s, FakeController& f) {
    std::string error;
    double t = 0;
    while (!f.stopping()) {
      if (!silent) {
        const auto d = f.data(t += 0.002);
        if (!s.writeAll(d.data(), d.size(), 1.0, error)) return;
      }
      if (!f.pump(s, 0.002)) return;
    }
  });
  UrClient client(fakeClientConfig(fake));
  ASSERT_TRUE(waitUntil([&] { return client.state().connected; })) << client.stats().last_error;
  ASSERT_TRUE(waitUntil([&] { return accepted(client.speedJ({0.1, 0, 0, 0, 0, 0}, 1.0)); }));
  ASSERT_TRUE(waitUntil([&] { return fake.lastMode() == 1; }));
  const int stops_before = fake.stopsReceived();
  silent = true;  // the connection stays up, the data stops
  ASSERT_TRUE(waitUntil([&] { return client.stats().stale_stops >= 1; }));
  ASSERT_TRUE(waitUntil([&] { return fake.lastMode() == 0; }));  // the stop reached it
  EXPECT_GT(fake.stopsReceived(), stops_before);
  EXPECT_NE(client.speedJ({0.1, 0, 0, 0, 0, 0}, 1.0), CommandStatus::kAccepted);
  EXPECT_FALSE(client.clearHold());  // still stale
  silent = false;
  ASSERT_TRUE(client.waitForState(5.0));
  EXPECT_EQ(client.speedJ({0.1, 0, 0, 0, 0, 0}, 1.0), CommandStatus::kHeld);
  EXPECT_EQ(client.stats().connects, 1u);  // stale, not reconnected
  ASSERT_TRUE(waitUntil([&] { return client.clearHold(); }));
  EXPECT_TRUE(accepted(client.speedJ({0.1, 0, 0, 0, 0, 0}, 1.0)));
}

// ---- figures ---------------------------------------------------------------------------

TEST(UrLoopback, CommandToMotionLatencyAndControlLoopJitter) {
  Ur5Server server(serverConfig());
  UrClient client(clientConfig(server));
  ASSERT_TRUE(ready(client));
  std::vector<double> latency_s;
  for (int trial = 0; trial < 10; ++trial) {
    ASSERT_TRUE(waitUntil([&] { return atRest(client.state().qd); }));
    const double t0 = UrClient::monotonicNow();
    ASSERT_TRUE(accepted(client.speedJ({0.05, 0, 0, 0, 0, 0}, 3.0)));
    ASSERT_TRUE(waitUntil([&] { return client.state().qd[0] != 0.0; }, 10.0));
    latency_s.push_back(UrClient::monotonicNow() - t0);
    client.stop(10.0);
  }
  std::sort(latency_s.begin(), latency_s.end());
  // Two seconds of a 500 Hz command stream (a slow sine on joint 0), recording when each
  // state sample reaches the client.
  std::vector<double> arrivals;
  std::uint64_t seen = client.state().sequence;
  const double t_begin = UrClient::monotonicNow();
  while (UrClient::monotonicNow() - t_begin < 2.0) {
    const double t = UrClient::monotonicNow() - t_begin;
    client.speedJ({0.05 * std::sin(3.0 * t), 0, 0, 0, 0, 0}, 3.0);
    const RobotState st = client.state();
    if (st.sequence != seen) {
      seen = st.sequence;
      arrivals.push_back(st.stamp_s);
    }
    std::this_thread::sleep_for(std::chrono::microseconds(500));
  }
  client.stop(10.0);
  std::vector<double> jitter;
  for (std::size_t i = 1; i < arrivals.size(); ++i)
    jitter.push_back(std::abs(arrivals[i] - arrivals[i - 1] - 0.002));
  std::sort(jitter.begin(), jitter.end());
  ASSERT_FALSE(jitter.empty());
  const auto sim = server.motionLatency();
  const auto loop = server.loopStats();
  std::cout << "[figures] client speedJ -> first moving state (round trip over loopback): "
            << "p50 " << latency_s[latency_s.size() / 2] * 1e3 << " ms, max "
            << latency_s.back() * 1e3 << " ms over " << latency_s.size() << " trials\n"
            << "[figures] simulator RTDE input -> first moving cycle: mean " << sim.mean_s * 1e3
            << " ms, max " << sim.max_s * 1e3 << " ms (" << sim.samples << " samples)\n"
            << "[figures] 500 Hz loop period jitter p50/p99/max " << loop.period_jitter_p50_s * 1e6
            << "/" << loop.period_jitter_p99_s * 1e6 << "/" << loop.period_jitter_max_s * 1e6
            << " us over " << loop.cycles << " cycles, " << loop.overruns << " overruns\n"
            << "[figures] client state arrival jitter p50/p99/max "
            << jitter[jitter.size() / 2] * 1e6 << "/" << jitter[jitter.size() * 99 / 100] * 1e6
            << "/" << jitter.back() * 1e6 << " us over " << arrivals.size()
            << " samples (client polls every 0.5 ms)\n";
  RecordProperty("latency_p50_ms", std::to_string(latency_s[latency_s.size() / 2] * 1e3));
  EXPECT_GE(sim.samples, 1u);
  EXPECT_GT(loop.cycles, 0u);
}

}  // namespace
}  // namespace dangermap::hw
