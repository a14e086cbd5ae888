#pragma once
/// @file
/// A simulated UR5 on loopback: the kinematic `Ur5Controller` stepped in real time by its
/// own thread, behind the real protocols, so the UR client (and anything else that speaks
/// UR) can run against "a UR5 at 127.0.0.1":
///
///  - RTDE (default 30004): protocol version 2, controller version, output recipes of the
///    fields below at any rate up to the control rate, input recipes of
///    input_double_register_N / input_int_register_N (N < 48; IN_USE when another client
///    owns one), start/pause, data packages; unknown or malformed packages get an 'M'
///    error message, a broken frame closes the connection. A client that does not keep up
///    loses data packages (as on a real controller), never the connection.
///  - secondary interface (default 30002): receives URScript; the dangermap control
///    program (`ur/control_script.hpp`) is recognised and its loop is run every control
///    cycle against the RTDE registers; any other script stops the running program.
///  - dashboard (default 29999): power on/off, brake release, play, stop, pause, unlock
///    protective stop, close (safety) popup, robotmode, safetymode, safetystatus,
///    programState, running, is in remote control, polyscopeVersion, quit.
///
/// Output fields: timestamp, actual_q, actual_qd, target_q, target_qd, robot_mode,
/// safety_mode, safety_status, runtime_state, speed_scaling, target_speed_fraction.
///
/// A safety stop ends the control program (runtime state STOPPED); the client restarts it
/// after the unlock. Thread-safety: all public members may be called from any thread.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "dangermap/hw/sim/ur5_controller.hpp"
#include "dangermap/hw/ur/rtde_protocol.hpp"

namespace dangermap::hw::sim {

struct Ur5ServerConfig {
  Ur5ControllerConfig controller;  ///< kinematics, limits, latency, watchdog
  std::string address = "127.0.0.1";
  std::uint16_t rtde_port = 30004;       ///< 0 = ephemeral (see `rtdePort()`)
  std::uint16_t script_port = 30002;     ///< 0 = ephemeral
  std::uint16_t dashboard_port = 29999;  ///< 0 = ephemeral
  /// Reported controller version; 5.x for a 500 Hz e-Series, 3.x for a 125 Hz CB3.
  ur::RtdeControllerVersion version{5, 11, 0, 0};
  /// Unsent bytes kept per RTDE client before data packages are dropped.
  std::size_t max_output_backlog_bytes = 64 * 1024;

  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// Timing of the real-time control loop (seconds).
struct ControlLoopStats {
  std::uint64_t cycles = 0;
  std::uint64_t overruns = 0;  ///< times the loop fell > 50 ms behind and re-anchored
  double period_jitter_p50_s = 0, period_jitter_p99_s = 0, period_jitter_max_s = 0;
  double lateness_p50_s = 0, lateness_p99_s = 0, lateness_max_s = 0;  ///< wake − schedule
};

/// Latency inside the simulator from an RTDE input package that starts motion (a new
/// counter, mode 1, arm at rest) to the first control cycle with joint speed, wall seconds.
struct MotionLatencyStats {
  std::uint64_t samples = 0;
  double last_s = 0, min_s = 0, max_s = 0, mean_s = 0;
};

class Ur5Server {
 public:
  /// Binds the three ports and starts the control loop; throws dangermap::Error when a
  /// port cannot be bound.
  explicit Ur5Server(Ur5ServerConfig config, DistanceModel distance = {});
  ~Ur5Server();
  Ur5Server(const Ur5Server&) = delete;
  Ur5Server& operator=(const Ur5Server&) = delete;

  /// Stops the threads and closes every connection (idempotent).
  void shutdown();

  std::uint16_t rtdePort() const noexcept;
  std::uint16_t scriptPort() const noexcept;
  std::uint16_t dashboardPort() const noexcept;

  /// Copies of the controller's status and contact record.
  Ur5ControllerStatus status() const;
  std::vector<ContactEvent> contacts() const;
  ur::RtdeControllerVersion version() const;
  /// Runtime state of the control program.
  RuntimeState runtimeState() const;
  /// Number of RTDE connections open now, and accepted in total.
  std::size_t rtdeConnections() const;
  std::uint64_t rtdeConnectionsAccepted() const;
  /// Data packages dropped because a client did not read them.
  std::uint64_t droppedPackages() const;

  /// A safety input: protective stop now.
  void triggerProtectiveStop();
  /// Closes every RTDE connection from the controller side (a network loss).
  void dropRtdeConnections();

  ControlLoopStats loopStats() const;
  MotionLatencyStats motionLatency() const;

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace dangermap::hw::sim
