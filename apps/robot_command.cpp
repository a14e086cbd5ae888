// `dangermap robot`: connect to a UR5 (real, or `dangermap sim robot-server`), print its
// live state, jog one joint at low speed after a typed confirmation, or run a joint
// trajectory file with the velocity controller. Ctrl-C stops the arm.

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <iostream>
#include <optional>
#include <thread>

#include "commands.hpp"
#include "dangermap/error.hpp"
#include "dangermap/hw/joint_trajectory.hpp"
#include "dangermap/hw/ur/ur_client.hpp"
#include "flags.hpp"

namespace dangermap::apps {
namespace {

std::atomic<bool> g_interrupted{false};
void onSignal(int) { g_interrupted = true; }

constexpr double kMaxJogSpeed = 0.25;  // rad/s: "low speed"
constexpr double kControlPeriodS = 0.002;

void printState(const hw::RobotState& s) {
  std::printf(
      "t %9.3f  q [%+.4f %+.4f %+.4f %+.4f %+.4f %+.4f]  qd [%+.3f %+.3f %+.3f %+.3f "
      "%+.3f %+.3f]  %s %s %s\n",
      s.controller_time_s, s.q[0], s.q[1], s.q[2], s.q[3], s.q[4], s.q[5], s.qd[0], s.qd[1],
      s.qd[2], s.qd[3], s.qd[4], s.qd[5], hw::toString(s.robot_mode), hw::toString(s.safety_mode),
      hw::toString(s.runtime_state));
  std::fflush(stdout);
}

bool confirm(const std::string& what, bool assume_yes) {
  std::printf("%s\nType 'yes' to continue: ", what.c_str());
  std::fflush(stdout);
  if (assume_yes) {
    std::printf("yes (--yes)\n");
    return true;
  }
  std::string answer;
  return static_cast<bool>(std::getline(std::cin, answer)) && answer == "yes";
}

void sleepUntil(std::chrono::steady_clock::time_point t) { std::this_thread::sleep_until(t); }

// Stops the arm and waits (bounded) until it is at rest.
void stopAndWait(hw::ur::UrClient& client, double a) {
  client.stop(a);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (std::chrono::steady_clock::now() < deadline) {
    const auto s = client.state();
    if (std::all_of(s.qd.begin(), s.qd.end(), [](double v) { return std::abs(v) < 1e-6; })) return;
    client.stop(a);
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

bool refused(hw::CommandStatus s) {
  if (hw::accepted(s)) return false;
  std::fprintf(stderr, "dangermap robot: motion refused: %s\n", hw::toString(s));
  return true;
}

}  // namespace

int runRobot(int argc, char** argv) {
  hw::ur::UrClientConfig config;
  double watch_s = -1, jog_speed = 0.1, jog_duration_s = 1.0, accel = 1.0, gain = 5.0;
  int jog_joint = 0;
  std::string trajectory_path;
  bool unlock = false, assume_yes = false;
  Flags flags("robot",
              "Drives a UR5 over RTDE + URScript (the loopback simulator: 'dangermap sim "
              "robot-server').\nTrajectory files: CSV lines 't,q1,q2,q3,q4,q5,q6' (seconds, "
              "radians), '#' comments, optional header.");
  flags.option("--host", "HOST", "robot address (default 127.0.0.1)",
               [&](const std::string& v) { config.host = v; });
  flags.option("--rtde-port", "PORT", "RTDE port (default 30004)", [&](const std::string& v) {
    config.rtde_port = static_cast<std::uint16_t>(std::stoul(v));
  });
  flags.option("--script-port", "PORT", "URScript/secondary port (default 30002)",
               [&](const std::string& v) {
                 config.script_port = static_cast<std::uint16_t>(std::stoul(v));
               });
  flags.option("--dashboard-port", "PORT", "dashboard port (default 29999)",
               [&](const std::string& v) {
                 config.dashboard_port = static_cast<std::uint16_t>(std::stoul(v));
               });
  flags.option("--frequency", "HZ", "RTDE state rate: 500 e-Series (default), 125 CB3",
               [&](const std::string& v) { config.frequency_hz = std::stod(v); });
  flags.option("--state-timeout", "S",
               "stop and hold when no RTDE state arrives for S seconds (default 0.1, at most "
               "the 1 s connection timeout)",
               [&](const std::string& v) { config.state_timeout_s = std::stod(v); });
  flags.option("--watch", "S", "print the live state for S seconds (default 2 with no action)",
               [&](const std::string& v) { watch_s = std::stod(v); });
  flags.option("--jog", "JOINT", "jog joint 1..6 (after a typed confirmation)",
               [&](const std::string& v) { jog_joint = std::stoi(v); });
  flags.option("--speed", "RAD_S", "jog speed, |speed| <= 0.25 rad/s (default 0.1)",
               [&](const std::string& v) { jog_speed = std::stod(v); });
  flags.option("--duration", "S", "jog duration (default 1 s)",
               [&](const std::string& v) { jog_duration_s = std::stod(v); });
  flags.option("--trajectory", "FILE", "run a joint trajectory file (CSV, see above)",
               [&](const std::string& v) { trajectory_path = v; });
  flags.option("--accel", "RAD_S2", "acceleration of jogs and tracking (default 1.0)",
               [&](const std::string& v) { accel = std::stod(v); });
  flags.option("--gain", "1/S", "trajectory tracking gain (default 5)",
               [&](const std::string& v) { gain = std::stod(v); });
  flags.toggle("--unlock", "unlock a protective stop through the dashboard first",
               [&] { unlock = true; });
  flags.toggle("--yes", "do not ask for the typed confirmation", [&] { assume_yes = true; });
  if (!flags.parse(argc, argv, 2)) return 0;
  if (jog_joint != 0 && (jog_joint < 1 || jog_joint > 6))
    throw makeError("--jog must name a joint 1..6, got ", jog_joint);
  if (!(std::abs(jog_speed) <= kMaxJogSpeed) || !(jog_duration_s > 0 && jog_duration_s <= 30))
    throw makeError("--speed must be within ±", kMaxJogSpeed, " rad/s and --duration in (0, 30] s");
  if (!(accel > 0) || !(gain >= 0)) throw makeError("--accel must be > 0 and --gain >= 0");
  std::optional<hw::JointTrajectory> trajectory;
  if (!trajectory_path.empty()) trajectory = hw::JointTrajectory::loadCsv(trajectory_path);

  hw::ur::UrClient client(config);
  const auto ready_deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (std::chrono::steady_clock::now() < ready_deadline &&
         client.state().runtime_state != hw::RuntimeState::kPlaying)
    client.waitForState(0.1);
  if (!client.state().connected)
    throw makeError("no state from ", config.host, ":", config.rtde_port, " (",
                    client.stats().last_error, ")");
  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);
  std::printf("connected to %s (controller %u.%u.%u)\n", config.host.c_str(),
              client.stats().version.major, client.stats().version.minor,
              client.stats().version.bugfix);
  printState(client.state());

  if (unlock) {
    std::string message;
    if (!client.unlockProtectiveStop(10.0, message)) throw makeError("unlock failed: ", message);
    std::printf("%s\n", message.c_str());
  }

  int rc = 0;
  if (jog_joint != 0) {
    char what[160];
    std::snprintf(what, sizeof what, "Jog joint %d at %+.3f rad/s for %.2f s (%.3f rad)?",
                  jog_joint, jog_speed, jog_duration_s, jog_speed * jog_duration_s);
    if (!confirm(what, assume_yes)) {
      std::printf("not confirmed; nothing moved\n");
      return 1;
    }
    hw::Joint6 qd{};
    qd[jog_joint - 1] = jog_speed;
    const auto start = std::chrono::steady_clock::now();
    auto tick = start;
    while (!g_interrupted && std::chrono::steady_clock::now() - start <
                                 std::chrono::duration<double>(jog_duration_s)) {
      if (refused(client.speedJ(qd, accel))) {
        rc = 1;
        break;
      }
      tick += std::chrono::microseconds(static_cast<int>(kControlPeriodS * 1e6));
      sleepUntil(tick);
    }
    stopAndWait(client, 2 * accel);
    printState(client.state());
  }

  if (trajectory && rc == 0) {
    const hw::RobotState s = client.state();
    const hw::Joint6 q0 = trajectory->position(0.0);
    double offset = 0;
    for (int j = 0; j < 6; ++j) offset = std::max(offset, std::abs(s.q[j] - q0[j]));
    if (offset > 0.05)
      throw makeError("the robot is ", offset,
                      " rad from the trajectory's first waypoint "
                      "(limit 0.05 rad); move it there first");
    char what[200];
    std::snprintf(what, sizeof what,
                  "Run %s: %zu waypoints over %.2f s, peak joint speed %.3f rad/s?",
                  trajectory_path.c_str(), trajectory->waypoints().size(), trajectory->duration(),
                  trajectory->maxSpeed());
    if (!confirm(what, assume_yes)) {
      std::printf("not confirmed; nothing moved\n");
      return 1;
    }
    const auto start = std::chrono::steady_clock::now();
    auto tick = start;
    double max_error = 0.0, t = 0.0;
    while (!g_interrupted) {
      t = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      const hw::RobotState now = client.state();
      const hw::Joint6 ref = trajectory->position(t);
      double err = 0;
      for (int j = 0; j < 6; ++j) err = std::max(err, std::abs(ref[j] - now.q[j]));
      max_error = std::max(max_error, t <= trajectory->duration() ? err : 0.0);
      if (t > trajectory->duration() && (err < 0.002 || t > trajectory->duration() + 5.0)) break;
      if (refused(client.speedJ(hw::trackingVelocity(*trajectory, t, now.q, gain), accel))) {
        rc = 1;
        break;
      }
      tick += std::chrono::microseconds(static_cast<int>(kControlPeriodS * 1e6));
      sleepUntil(tick);
    }
    stopAndWait(client, 2 * accel);
    std::printf("trajectory %s after %.2f s; max tracking error %.4f rad\n",
                g_interrupted ? "interrupted" : (rc ? "aborted" : "done"), t, max_error);
    printState(client.state());
  }

  if (watch_s < 0 && jog_joint == 0 && !trajectory) watch_s = 2.0;
  if (watch_s > 0) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(watch_s);
    while (!g_interrupted && std::chrono::steady_clock::now() < end) {
      printState(client.state());
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
  }
  if (g_interrupted) {
    stopAndWait(client, 2 * accel);
    std::printf("interrupted: arm stopped\n");
    return 130;
  }
  return rc;
}

}  // namespace dangermap::apps
