// The loopback UR5: lifecycle, the real-time control loop, the control program, the
// secondary (script) interface and the dashboard server.

#include <algorithm>
#include <cctype>
#include <cmath>

#include "dangermap/error.hpp"
#include "ur5_server_impl.hpp"

namespace dangermap::hw::sim {
namespace {

using Clock = std::chrono::steady_clock;
constexpr std::size_t kRingSize = 1 << 16;

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  const std::size_t k = std::min(v.size() - 1, static_cast<std::size_t>(p * (v.size() - 1) + 0.5));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.pop_back();
  std::size_t b = 0;
  while (b < s.size() && std::isspace(static_cast<unsigned char>(s[b]))) ++b;
  return s.substr(b);
}

}  // namespace

void Ur5ServerConfig::validate() const {
  controller.validate();
  if (max_output_backlog_bytes < 1024)
    throw makeError("Ur5ServerConfig: max_output_backlog_bytes must be >= 1024, got ",
                    max_output_backlog_bytes);
}

Ur5Server::Impl::Impl(Ur5ServerConfig c, DistanceModel distance)
    : config(std::move(c)), controller(config.controller, std::move(distance)) {}

Ur5Server::Ur5Server(Ur5ServerConfig config, DistanceModel distance) {
  config.validate();
  impl_ = std::make_unique<Impl>(std::move(config), std::move(distance));
  Impl& m = *impl_;
  m.rtde_listener = std::make_unique<ur::TcpListener>(m.config.address, m.config.rtde_port);
  m.script_listener = std::make_unique<ur::TcpListener>(m.config.address, m.config.script_port);
  m.dashboard_listener =
      std::make_unique<ur::TcpListener>(m.config.address, m.config.dashboard_port);
  m.period_jitter.reserve(kRingSize);
  m.lateness.reserve(kRingSize);
  m.control_thread = std::thread([&m] { m.controlLoop(); });
  m.rtde_accept_thread = std::thread([&m] { m.rtdeAcceptLoop(); });
  m.script_thread = std::thread([&m] { m.scriptLoop(); });
  m.dashboard_accept_thread = std::thread([&m] { m.dashboardAcceptLoop(); });
}

Ur5Server::~Ur5Server() { shutdown(); }

void Ur5Server::shutdown() {
  if (!impl_ || impl_->stopping.exchange(true)) return;
  Impl& m = *impl_;
  for (std::thread* t :
       {&m.control_thread, &m.rtde_accept_thread, &m.script_thread, &m.dashboard_accept_thread})
    if (t->joinable()) t->join();
  std::lock_guard<std::mutex> lock(m.sessions_mutex);
  for (auto& s : m.sessions) {
    s->socket.shutdown();
    s->thread.join();
  }
  m.sessions.clear();
  for (auto& d : m.dashboards) {
    d->socket.shutdown();
    d->thread.join();
  }
  m.dashboards.clear();
}

std::uint16_t Ur5Server::rtdePort() const noexcept { return impl_->rtde_listener->port(); }
std::uint16_t Ur5Server::scriptPort() const noexcept { return impl_->script_listener->port(); }
std::uint16_t Ur5Server::dashboardPort() const noexcept {
  return impl_->dashboard_listener->port();
}

Ur5ControllerStatus Ur5Server::status() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->controller.status();
}

std::vector<ContactEvent> Ur5Server::contacts() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->controller.contacts();
}

ur::RtdeControllerVersion Ur5Server::version() const { return impl_->config.version; }

RuntimeState Ur5Server::runtimeState() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->runtime;
}

std::size_t Ur5Server::rtdeConnections() const {
  std::lock_guard<std::mutex> lock(impl_->sessions_mutex);
  return static_cast<std::size_t>(std::count_if(impl_->sessions.begin(), impl_->sessions.end(),
                                                [](const auto& s) { return !s->done; }));
}

std::uint64_t Ur5Server::rtdeConnectionsAccepted() const { return impl_->rtde_accepted; }
std::uint64_t Ur5Server::droppedPackages() const { return impl_->dropped; }

void Ur5Server::triggerProtectiveStop() {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  impl_->controller.triggerProtectiveStop(StopCause::kCommand);
}

void Ur5Server::dropRtdeConnections() {
  std::lock_guard<std::mutex> lock(impl_->sessions_mutex);
  for (auto& s : impl_->sessions) s->socket.shutdown();
}

ControlLoopStats Ur5Server::loopStats() const {
  std::lock_guard<std::mutex> lock(impl_->stats_mutex);
  ControlLoopStats s;
  s.cycles = impl_->cycles;
  s.overruns = impl_->overruns;
  s.period_jitter_p50_s = percentile(impl_->period_jitter, 0.5);
  s.period_jitter_p99_s = percentile(impl_->period_jitter, 0.99);
  s.period_jitter_max_s = percentile(impl_->period_jitter, 1.0);
  s.lateness_p50_s = percentile(impl_->lateness, 0.5);
  s.lateness_p99_s = percentile(impl_->lateness, 0.99);
  s.lateness_max_s = percentile(impl_->lateness, 1.0);
  return s;
}

MotionLatencyStats Ur5Server::motionLatency() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->latency;
}

// ---- control loop and program ----------------------------------------------------------

ServerSample Ur5Server::Impl::sample() const {
  const Ur5ControllerStatus& st = controller.status();
  ServerSample x;
  x.t_s = st.t_s;
  x.q = st.q;
  x.qd = st.qd;
  x.target_qd = st.target_qd;
  x.robot_mode = st.robot_mode;
  x.safety_mode = st.safety_mode;
  x.runtime = runtime;
  return x;
}

void Ur5Server::Impl::startProgram() {
  runtime = RuntimeState::kPlaying;
  program_counter = int_registers[ur::kCounterRegister];
  // Like the URScript program: start silent, so stale registers never move the arm.
  program_silent_s = program->watchdog_s;
}

void Ur5Server::Impl::programCycle() {
  if (runtime != RuntimeState::kPlaying || !program) return;
  const Ur5ControllerStatus& st = controller.status();
  if (isSafetyStop(st.safety_mode) || st.robot_mode != RobotMode::kRunning) {
    runtime = RuntimeState::kStopped;
    return;
  }
  const double t = controller.time();
  const double dt = controller.cyclePeriod();
  const std::int32_t counter = int_registers[ur::kCounterRegister];
  if (counter != program_counter) {
    program_counter = counter;
    program_silent_s = 0.0;
  } else {
    program_silent_s += dt;
  }
  const bool speed_mode = int_registers[ur::kModeRegister] == 1;
  double a = double_registers[ur::kAccelRegister];
  if (speed_mode && program_silent_s < program->watchdog_s) {
    Joint6 qd;
    for (int i = 0; i < 6; ++i) qd[i] = double_registers[ur::kSpeedRegister0 + i];
    if (!(a > 0)) a = program->stop_decel_rad_s2;
    controller.speedj(qd, a, dt, t);
  } else {
    if (speed_mode || !(a > 0)) a = program->stop_decel_rad_s2;
    controller.stopj(a, t);
  }
}

void Ur5Server::Impl::controlLoop() {
  const auto dt = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(1.0 / config.controller.rate_hz));
  auto next = Clock::now();
  auto previous_wake = next;
  std::uint64_t cycle = 0;
  std::vector<std::pair<RtdeSession*, std::vector<std::uint8_t>>> outgoing;
  while (!stopping) {
    next += dt;
    std::this_thread::sleep_until(next);
    const auto wake = Clock::now();
    {
      std::lock_guard<std::mutex> lock(stats_mutex);
      const double late = std::chrono::duration<double>(wake - next).count();
      const double jitter =
          std::abs(std::chrono::duration<double>(wake - previous_wake - dt).count());
      if (period_jitter.size() < kRingSize) {
        period_jitter.push_back(jitter);
        lateness.push_back(late);
      } else {
        period_jitter[ring_next] = jitter;
        lateness[ring_next] = late;
        ring_next = (ring_next + 1) % kRingSize;
      }
      ++cycles;
      if (late > 0.05) {
        ++overruns;
        next = wake;  // re-anchor: simulated time falls behind rather than bursting
      }
    }
    previous_wake = wake;
    outgoing.clear();
    std::lock_guard<std::mutex> sessions_lock(sessions_mutex);
    {
      std::lock_guard<std::mutex> lock(mutex);
      programCycle();
      controller.step();
      const auto& st = controller.status();
      if (motion_pending) {
        const bool moving =
            std::any_of(st.qd.begin(), st.qd.end(), [](double v) { return v != 0.0; });
        const double waited =
            std::chrono::duration<double>(Clock::now() - motion_command_at).count();
        if (moving) {
          latency.last_s = waited;
          latency.min_s = latency.samples ? std::min(latency.min_s, waited) : waited;
          latency.max_s = std::max(latency.max_s, waited);
          latency.mean_s = (latency.mean_s * latency.samples + waited) / (latency.samples + 1);
          ++latency.samples;
          motion_pending = false;
        } else if (waited > 1.0) {
          motion_pending = false;  // refused or stopped before moving
        }
      }
      const ServerSample x = sample();
      for (auto& s : sessions)
        if (s->started && !s->done && cycle % static_cast<std::uint64_t>(s->decimation) == 0)
          outgoing.emplace_back(s.get(), encodeOutputs(*s, x));
    }
    for (auto& [s, bytes] : outgoing)
      if (!s->enqueue(bytes, true, config.max_output_backlog_bytes)) ++dropped;
    ++cycle;
  }
}

// ---- secondary interface (URScript) ------------------------------------------------------

void Ur5Server::Impl::scriptLoop() {
  constexpr std::size_t kMaxScriptBytes = 256 * 1024;
  while (!stopping) {
    ur::TcpSocket socket = script_listener->accept(0.05);
    if (!socket.valid()) continue;
    std::string text;
    std::uint8_t buf[4096];
    const auto started = Clock::now();
    while (!stopping && text.size() < kMaxScriptBytes &&
           Clock::now() - started < std::chrono::seconds(5)) {
      const ur::IoResult r = socket.readSome(buf, sizeof buf, text.empty() ? 1.0 : 0.3);
      if (r.status != ur::IoStatus::kData) break;  // EOF, or idle after the program
      text.append(reinterpret_cast<const char*>(buf), r.bytes);
    }
    std::lock_guard<std::mutex> lock(mutex);
    const auto parsed = ur::parseControlScript(text);
    const Ur5ControllerStatus& st = controller.status();
    if (!parsed) {
      // A program we cannot run replaces the running one: the arm stops.
      if (runtime == RuntimeState::kPlaying)
        controller.stopj(program ? program->stop_decel_rad_s2 : 4.0, controller.time());
      runtime = RuntimeState::kStopped;
      program.reset();
      continue;
    }
    program = parsed;
    if (st.robot_mode == RobotMode::kRunning && !isSafetyStop(st.safety_mode))
      startProgram();
    else
      runtime = RuntimeState::kStopped;
  }
}

// ---- dashboard ---------------------------------------------------------------------------

void Ur5Server::Impl::dashboardAcceptLoop() {
  while (!stopping) {
    ur::TcpSocket socket = dashboard_listener->accept(0.05);
    std::lock_guard<std::mutex> lock(sessions_mutex);
    for (auto it = dashboards.begin(); it != dashboards.end();) {
      if ((*it)->done) {
        (*it)->thread.join();
        it = dashboards.erase(it);
      } else {
        ++it;
      }
    }
    if (!socket.valid() || stopping) continue;
    auto d = std::make_unique<DashboardSession>();
    d->socket = std::move(socket);
    DashboardSession* p = d.get();
    dashboards.push_back(std::move(d));
    p->thread = std::thread([this, p] { dashboardSession(*p); });
  }
}

void Ur5Server::Impl::dashboardSession(DashboardSession& d) {
  std::string error;
  const std::string greeting = "Connected: Universal Robots Dashboard Server\n";
  std::string pending;
  if (d.socket.writeAll(greeting.data(), greeting.size(), 1.0, error)) {
    std::uint8_t buf[512];
    bool quit = false;
    while (!stopping && !quit) {
      const ur::IoResult r = d.socket.readSome(buf, sizeof buf, 0.1);
      if (r.status == ur::IoStatus::kTimeout) continue;
      if (r.status != ur::IoStatus::kData) break;
      pending.append(reinterpret_cast<const char*>(buf), r.bytes);
      if (pending.size() > 4096) break;  // not a dashboard client
      std::size_t nl;
      while (!quit && (nl = pending.find('\n')) != std::string::npos) {
        const std::string reply = dashboardReply(pending.substr(0, nl), quit) + "\n";
        pending.erase(0, nl + 1);
        if (!d.socket.writeAll(reply.data(), reply.size(), 1.0, error)) quit = true;
      }
    }
  }
  d.socket.shutdown();
  d.done = true;
}

std::string Ur5Server::Impl::dashboardReply(const std::string& raw, bool& quit) {
  const std::string c = lower(raw);
  std::lock_guard<std::mutex> lock(mutex);
  const Ur5ControllerStatus& st = controller.status();
  const double t = controller.time();
  const double stop_decel = config.controller.protective_stop_decel_rad_s2;
  if (c == "quit") {
    quit = true;
    return "Disconnected";
  }
  if (c == "power on") {
    if (st.robot_mode == RobotMode::kPowerOff) controller.setRobotMode(RobotMode::kIdle);
    return "Powering on";
  }
  if (c == "power off") {
    controller.setRobotMode(RobotMode::kPowerOff);
    runtime = RuntimeState::kStopped;
    return "Powering off";
  }
  if (c == "brake release") {
    if (st.robot_mode == RobotMode::kIdle || st.robot_mode == RobotMode::kPowerOn)
      controller.setRobotMode(RobotMode::kRunning);
    return "Brake releasing";
  }
  if (c == "play") {
    if (!program || st.robot_mode != RobotMode::kRunning || isSafetyStop(st.safety_mode))
      return "Failed to execute: play";
    startProgram();
    return "Starting program";
  }
  if (c == "stop") {
    if (runtime == RuntimeState::kPlaying) controller.stopj(stop_decel, t);
    runtime = RuntimeState::kStopped;
    return "Stopped";
  }
  if (c == "pause") {
    if (runtime == RuntimeState::kPlaying) controller.stopj(stop_decel, t);
    if (runtime == RuntimeState::kPlaying) runtime = RuntimeState::kPaused;
    return "Pausing program";
  }
  if (c == "unlock protective stop") {
    if (controller.unlockProtectiveStop()) return "Protective stop releasing";
    return "Cannot unlock protective stop until 5s after occurrence. Always inspect cause of "
           "protective stop before unlocking";
  }
  if (c == "close safety popup") return "closing safety popup";
  if (c == "close popup") return "closing popup";
  if (c == "robotmode") return std::string("Robotmode: ") + toString(st.robot_mode);
  if (c == "safetymode") return std::string("Safetymode: ") + toString(st.safety_mode);
  if (c == "safetystatus") return std::string("Safetystatus: ") + toString(st.safety_mode);
  if (c == "programstate")
    return std::string(toString(runtime)) + " " +
           (program ? std::string(ur::kControlProgramName) : std::string("<unnamed>"));
  if (c == "running")
    return std::string("Program running: ") +
           (runtime == RuntimeState::kPlaying ? "true" : "false");
  if (c == "is in remote control") return "true";
  if (c == "polyscopeversion")
    return "URSoftware " + std::to_string(config.version.major) + "." +
           std::to_string(config.version.minor) + " (dangermap simulated UR5)";
  return "could not understand: '" + raw + "'";
}

}  // namespace dangermap::hw::sim
