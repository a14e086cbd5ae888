#pragma once
/// @file
/// `UrClient`: drives a UR5 (CB3 or e-Series, real or the loopback simulator) with joint
/// speeds over RTDE (TCP 30004) and the dangermap URScript control program (sent to the
/// secondary interface, TCP 30002), with the fail-safe behaviour dangermap relies on:
///
///  - limits: commanded speeds are scaled to `speed_fraction` of the joint limits (50 %),
///    accelerations capped at `accel_fraction` (60 %), client-side;
///  - stale state: no RTDE data for `state_timeout_s` → a stop is sent and motion is held;
///  - safety stops: a protective/safeguard/emergency stop seen in `safety_mode` latches;
///    every later motion command is refused until `unlockProtectiveStop()` (dashboard);
///  - lost connection: the control program's own watchdog stops the arm; the client
///    reconnects with exponential back-off and resumes the state stream, but motion stays
///    held until the caller calls `clearHold()` and commands again — never by itself.
///
/// Thread-safety: every public member may be called from any thread. A background thread
/// owns the connection and the state stream.

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "dangermap/hw/robot.hpp"
#include "dangermap/hw/ur/control_script.hpp"
#include "dangermap/hw/ur/rtde_protocol.hpp"
#include "dangermap/hw/ur/tcp.hpp"

namespace dangermap::hw::ur {

struct UrClientConfig {
  std::string host = "127.0.0.1";
  std::uint16_t rtde_port = 30004;       ///< RTDE
  std::uint16_t script_port = 30002;     ///< secondary interface (URScript)
  std::uint16_t dashboard_port = 29999;  ///< dashboard server
  double frequency_hz = 500.0;           ///< RTDE output rate: 500 e-Series, 125 CB3
  Joint6 qd_max_rad_s{3.14159265358979, 3.14159265358979, 3.14159265358979,
                      3.14159265358979, 3.14159265358979, 3.14159265358979};  ///< 180 °/s
  Joint6 qdd_max_rad_s2{15, 15, 15, 15, 15, 15};  ///< documented UR5 limit (not published)
  double speed_fraction = 0.5;                    ///< paper: execution at 50 % joint speed
  double accel_fraction = 0.6;                    ///< paper: 60 % acceleration
  double state_timeout_s = 0.1;  ///< no RTDE data for this long → stop and hold motion
  /// No RTDE data for this long → the connection is treated as lost and re-opened.
  double connection_timeout_s = 1.0;
  double connect_timeout_s = 2.0;     ///< per TCP connect / handshake reply
  double reconnect_initial_s = 0.05;  ///< first back-off after a failure
  double reconnect_max_s = 2.0;       ///< back-off cap (doubling)
  ControlScriptConfig script;         ///< watchdog of the control program
  bool send_control_script = true;    ///< send the program after every (re)connect

  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// Counters and facts about the connection (a copy).
struct UrClientStats {
  std::uint64_t connects = 0;           ///< successful handshakes
  std::uint64_t connection_losses = 0;  ///< connections that ended
  std::uint64_t failed_attempts = 0;    ///< connects/handshakes that failed
  std::uint64_t packages = 0;           ///< data packages received
  std::uint64_t unknown_packages = 0;   ///< packages of unknown type (ignored)
  std::uint64_t text_messages = 0;      ///< 'M' messages from the controller
  std::uint64_t stale_stops = 0;        ///< stops sent because the state went stale
  std::uint64_t commands_sent = 0;      ///< input packages written
  RtdeControllerVersion version;        ///< controller version of the last handshake
  std::string last_error;               ///< why the last connection ended or failed
  std::string last_text_message;        ///< last 'M' message text
};

class UrClient : public Robot {
 public:
  /// Starts the connection thread; returns at once (see `waitForState`).
  explicit UrClient(UrClientConfig config);
  /// Sends a stop (best effort) and closes the connection.
  ~UrClient() override;
  UrClient(const UrClient&) = delete;
  UrClient& operator=(const UrClient&) = delete;

  /// Waits until a state sample newer than the call has arrived; false on time-out.
  bool waitForState(double timeout_s) const;

  RobotState state() const override;
  /// Streams joint speeds to the control program (see the file comment for the checks).
  CommandStatus speedJ(const Joint6& qd_rad_s, double a_rad_s2) override;
  /// Sends a stop; `a_rad_s2` is capped at the full acceleration limit, not the fraction.
  CommandStatus stop(double a_rad_s2) override;

  /// Releases the hold set by a lost connection or stale state; false while still
  /// disconnected or stale.
  bool clearHold();
  /// True while motion is held after a fault.
  bool held() const;
  /// True while a safety stop is latched.
  bool safetyLatched() const;

  /// Explicit recovery from a protective stop: dashboard "unlock protective stop", wait for
  /// a NORMAL safety mode, clear the latch, restart the control program. False with
  /// `message` set when the controller refused or did not recover within `timeout_s`.
  bool unlockProtectiveStop(double timeout_s, std::string& message);

  UrClientStats stats() const;
  const UrClientConfig& config() const noexcept { return config_; }

  /// Seconds on the monotonic clock the client stamps states with.
  static double monotonicNow();

 private:
  void run();
  bool handshake(TcpSocket& socket, std::string& error);
  bool sendScript(std::string& error);
  void stream();
  bool writeInputs(int mode, const Joint6& qd, double a);  // under write_mutex_
  void handleData(const RtdePackage& p);

  UrClientConfig config_;
  std::thread thread_;
  std::atomic<bool> stop_{false};

  mutable std::mutex write_mutex_;  // guards socket_ replacement and writes
  TcpSocket socket_;
  RtdeFramer framer_;
  std::uint8_t input_recipe_id_ = 0;
  std::int32_t counter_ = 0;
  bool inputs_ready_ = false;

  mutable std::mutex mutex_;  // guards everything below
  mutable std::condition_variable cv_;
  RobotState state_;
  double last_rx_s_ = -1e9;
  bool held_ = false;
  bool latched_ = false;
  bool stale_ = false;
  std::vector<RtdeType> output_types_;
  UrClientStats stats_;
};

/// The output recipe the client asks for, in order.
std::vector<std::string> clientOutputRecipe();

}  // namespace dangermap::hw::ur
