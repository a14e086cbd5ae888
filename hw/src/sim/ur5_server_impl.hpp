#pragma once
// Internals of the loopback UR5 server shared by its translation units.

#include <array>
#include <atomic>
#include <chrono>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "dangermap/hw/sim/ur5_server.hpp"
#include "dangermap/hw/ur/control_script.hpp"
#include "dangermap/hw/ur/rtde_protocol.hpp"
#include "dangermap/hw/ur/tcp.hpp"

namespace dangermap::hw::sim {

inline constexpr int kRegisterCount = 48;

/// The controller state every RTDE output field is taken from.
struct ServerSample {
  double t_s = 0;
  Joint6 q{}, qd{}, target_qd{};
  RobotMode robot_mode = RobotMode::kRunning;
  SafetyMode safety_mode = SafetyMode::kNormal;
  RuntimeState runtime = RuntimeState::kStopped;
};

/// One RTDE input field: a double or an int register.
struct InputField {
  bool is_double = true;
  int index = 0;
};

/// One RTDE connection.
struct RtdeSession {
  ur::TcpSocket socket;
  std::thread thread;
  std::atomic<bool> done{false};

  // Outgoing bytes (guarded by out_mutex): replies and data packages, whole packages only.
  std::mutex out_mutex;
  std::vector<std::uint8_t> out;
  bool broken = false;

  // Recipe state (guarded by Impl::mutex).
  std::vector<std::string> output_names;
  std::vector<ur::RtdeType> output_types;
  int decimation = 1;
  bool started = false;
  std::map<std::uint8_t, std::vector<InputField>> input_recipes;
  std::uint8_t next_input_recipe = 1;

  /// Appends a package and sends what the socket takes; a droppable package is dropped
  /// (false) when the backlog is over `max_backlog`.
  bool enqueue(const std::vector<std::uint8_t>& bytes, bool droppable, std::size_t max_backlog);
};

/// One dashboard connection.
struct DashboardSession {
  ur::TcpSocket socket;
  std::thread thread;
  std::atomic<bool> done{false};
};

struct Ur5Server::Impl {
  Impl(Ur5ServerConfig config, DistanceModel distance);

  Ur5ServerConfig config;

  // The simulated robot (guarded by mutex).
  mutable std::mutex mutex;
  Ur5Controller controller;
  std::array<double, kRegisterCount> double_registers{};
  std::array<std::int32_t, kRegisterCount> int_registers{};
  std::array<const RtdeSession*, kRegisterCount> double_owner{}, int_owner{};
  std::optional<ur::ControlScriptConfig> program;
  RuntimeState runtime = RuntimeState::kStopped;
  std::int32_t program_counter = 0;
  double program_silent_s = 0;
  bool motion_pending = false;
  std::chrono::steady_clock::time_point motion_command_at;
  MotionLatencyStats latency;

  std::unique_ptr<ur::TcpListener> rtde_listener, script_listener, dashboard_listener;
  std::atomic<bool> stopping{false};
  std::thread control_thread, rtde_accept_thread, script_thread, dashboard_accept_thread;

  std::mutex sessions_mutex;  // lock before `mutex` when both are needed
  std::vector<std::unique_ptr<RtdeSession>> sessions;
  std::vector<std::unique_ptr<DashboardSession>> dashboards;
  std::atomic<std::uint64_t> rtde_accepted{0}, dropped{0};

  mutable std::mutex stats_mutex;
  std::vector<double> period_jitter, lateness;  // rings of recent cycles
  std::size_t ring_next = 0;
  std::uint64_t cycles = 0, overruns = 0;

  // ur5_server.cpp
  void controlLoop();
  void programCycle();          // under mutex
  void startProgram();          // under mutex
  ServerSample sample() const;  // under mutex
  void scriptLoop();
  void dashboardAcceptLoop();
  void dashboardSession(DashboardSession& s);
  std::string dashboardReply(const std::string& command, bool& quit);

  // ur5_server_rtde.cpp
  void rtdeAcceptLoop();
  void rtdeSession(RtdeSession& s);
  void handleRtdePackage(RtdeSession& s, const ur::RtdePackage& p);
  void releaseRegisters(const RtdeSession& s);  // under mutex
  std::vector<std::uint8_t> encodeOutputs(const RtdeSession& s, const ServerSample& x) const;
};

}  // namespace dangermap::hw::sim
