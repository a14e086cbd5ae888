// `dangermap sim robot-server`: a simulated UR5 that speaks RTDE, URScript and the
// dashboard protocol on loopback, so `dangermap robot` and the whole stack can run against
// "a UR5 at 127.0.0.1".

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <iostream>
#include <thread>

#include "commands.hpp"
#include "dangermap/hw/sim/ur5_server.hpp"
#include "flags.hpp"

namespace dangermap::apps {
namespace {

std::atomic<bool> g_interrupted{false};
void onSignal(int) { g_interrupted = true; }

}  // namespace

int runSimRobotServer(int argc, char** argv) {
  hw::sim::Ur5ServerConfig config;
  double duration_s = 0.0, status_every_s = 1.0;
  bool quiet = false;
  Flags flags("sim robot-server",
              "Serves a simulated UR5 (kinematic controller in real time) on loopback until "
              "Ctrl-C or --duration.");
  flags.option("--address", "IPV4", "address to listen on (default 127.0.0.1)",
               [&](const std::string& v) { config.address = v; });
  flags.option(
      "--rtde-port", "PORT", "RTDE port (default 30004; 0 = any free port)",
      [&](const std::string& v) { config.rtde_port = static_cast<std::uint16_t>(std::stoul(v)); });
  flags.option("--script-port", "PORT", "URScript/secondary port (default 30002; 0 = any)",
               [&](const std::string& v) {
                 config.script_port = static_cast<std::uint16_t>(std::stoul(v));
               });
  flags.option("--dashboard-port", "PORT", "dashboard port (default 29999; 0 = any)",
               [&](const std::string& v) {
                 config.dashboard_port = static_cast<std::uint16_t>(std::stoul(v));
               });
  flags.option("--rate", "HZ", "control rate: 500 (e-Series, default) or 125 (CB3)",
               [&](const std::string& v) {
                 config.controller.rate_hz = std::stod(v);
                 if (config.controller.rate_hz == 125.0) config.version = {3, 15, 0, 0};
               });
  flags.option(
      "--latency-ms", "MS", "command latency inside the controller (default 4)",
      [&](const std::string& v) { config.controller.command_latency_s = std::stod(v) * 1e-3; });
  flags.option("--unlock-delay", "S", "earliest protective-stop unlock (default 0; a UR: 5)",
               [&](const std::string& v) { config.controller.unlock_delay_s = std::stod(v); });
  flags.option("--duration", "S", "exit after S seconds (default: run until Ctrl-C)",
               [&](const std::string& v) { duration_s = std::stod(v); });
  flags.option("--status-every", "S", "print the robot state every S seconds (default 1)",
               [&](const std::string& v) { status_every_s = std::stod(v); });
  flags.toggle("--quiet", "print only the ports and the final figures", [&] { quiet = true; });
  if (!flags.parse(argc, argv, 3)) return 0;

  hw::sim::Ur5Server server(config);
  std::printf("simulated UR5 on %s: rtde %u, script %u, dashboard %u, %.0f Hz, latency %.1f ms\n",
              config.address.c_str(), server.rtdePort(), server.scriptPort(),
              server.dashboardPort(), config.controller.rate_hz,
              config.controller.command_latency_s * 1e3);
  std::fflush(stdout);
  std::signal(SIGINT, onSignal);
  std::signal(SIGTERM, onSignal);
  const auto start = std::chrono::steady_clock::now();
  auto next_status = start;
  while (!g_interrupted) {
    const auto now = std::chrono::steady_clock::now();
    if (duration_s > 0 && now - start >= std::chrono::duration<double>(duration_s)) break;
    if (!quiet && status_every_s > 0 && now >= next_status) {
      const auto st = server.status();
      std::fprintf(stderr,
                   "t %8.2f s  q [%+.3f %+.3f %+.3f %+.3f %+.3f %+.3f]  %s %s %s  clients %zu\n",
                   st.t_s, st.q[0], st.q[1], st.q[2], st.q[3], st.q[4], st.q[5],
                   hw::toString(st.robot_mode), hw::toString(st.safety_mode),
                   hw::toString(server.runtimeState()), server.rtdeConnections());
      next_status = now + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                              std::chrono::duration<double>(status_every_s));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const auto loop = server.loopStats();
  const auto latency = server.motionLatency();
  const auto st = server.status();
  server.shutdown();
  std::printf(
      "control loop: %llu cycles, period jitter p50 %.1f us, p99 %.1f us, max %.1f us, "
      "%llu overruns\n",
      static_cast<unsigned long long>(loop.cycles), loop.period_jitter_p50_s * 1e6,
      loop.period_jitter_p99_s * 1e6, loop.period_jitter_max_s * 1e6,
      static_cast<unsigned long long>(loop.overruns));
  std::printf(
      "command to motion: %llu samples, mean %.2f ms, max %.2f ms; protective stops %llu, "
      "watchdog stops %llu, contacts %llu\n",
      static_cast<unsigned long long>(latency.samples), latency.mean_s * 1e3, latency.max_s * 1e3,
      static_cast<unsigned long long>(st.protective_stops),
      static_cast<unsigned long long>(st.watchdog_stops),
      static_cast<unsigned long long>(st.contact_onsets));
  return 0;
}

}  // namespace dangermap::apps
