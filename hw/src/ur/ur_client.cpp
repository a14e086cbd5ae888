#include "dangermap/hw/ur/ur_client.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>

#include "dangermap/error.hpp"
#include "dangermap/hw/ur/dashboard_client.hpp"

namespace dangermap::hw::ur {
namespace {

// Output recipe fields and the types the controller must report for them.
const std::vector<std::pair<std::string, RtdeType>>& outputFields() {
  static const std::vector<std::pair<std::string, RtdeType>> fields = {
      {"timestamp", RtdeType::kDouble},    {"actual_q", RtdeType::kVector6d},
      {"actual_qd", RtdeType::kVector6d},  {"target_q", RtdeType::kVector6d},
      {"robot_mode", RtdeType::kInt32},    {"safety_mode", RtdeType::kInt32},
      {"runtime_state", RtdeType::kUint32}};
  return fields;
}

Joint6 toJoint6(const RtdeValue& v) {
  Joint6 j;
  for (int i = 0; i < 6; ++i) j[i] = v.v[i];
  return j;
}

bool allFinite(const Joint6& v) {
  return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
}

// Reads until a package of `type` arrives (text messages and data in between are skipped).
bool awaitReply(TcpSocket& socket, RtdeFramer& framer, RtdeCommand type, double timeout_s,
                RtdePackage& out, std::string& error,
                const std::function<void(const RtdePackage&)>& other) {
  const double deadline = UrClient::monotonicNow() + timeout_s;
  std::uint8_t buf[4096];
  while (true) {
    const FrameStatus f = framer.next(out);
    if (f == FrameStatus::kError) {
      error = framer.error();
      return false;
    }
    if (f == FrameStatus::kPackage) {
      if (out.type == static_cast<std::uint8_t>(type)) return true;
      other(out);
      continue;
    }
    const double left = deadline - UrClient::monotonicNow();
    if (left <= 0) {
      error = std::string("no reply to RTDE request '") + static_cast<char>(type) + "'";
      return false;
    }
    const IoResult r = socket.readSome(buf, sizeof buf, left);
    if (r.status == IoStatus::kData) {
      framer.feed(buf, r.bytes);
    } else if (r.status != IoStatus::kTimeout) {
      error =
          "connection closed during the RTDE handshake" + (r.error.empty() ? "" : ": " + r.error);
      return false;
    }
  }
}

}  // namespace

std::vector<std::string> clientOutputRecipe() {
  std::vector<std::string> names;
  for (const auto& f : outputFields()) names.push_back(f.first);
  return names;
}

void UrClientConfig::validate() const {
  if (host.empty()) throw makeError("UrClientConfig: host is empty");
  if (!(frequency_hz > 0 && frequency_hz <= 500))
    throw makeError("UrClientConfig: frequency_hz must be in (0, 500], got ", frequency_hz);
  if (!(speed_fraction > 0 && speed_fraction <= 1) || !(accel_fraction > 0 && accel_fraction <= 1))
    throw makeError("UrClientConfig: speed_fraction ", speed_fraction, " and accel_fraction ",
                    accel_fraction, " must be in (0, 1]");
  for (int i = 0; i < 6; ++i)
    if (!(qd_max_rad_s[i] > 0) || !(qdd_max_rad_s2[i] > 0))
      throw makeError("UrClientConfig: joint ", i, " limits must be > 0, got ", qd_max_rad_s[i],
                      ", ", qdd_max_rad_s2[i]);
  if (!(state_timeout_s > 0) || !(connection_timeout_s >= state_timeout_s) ||
      !(connect_timeout_s > 0))
    throw makeError("UrClientConfig: state_timeout_s ", state_timeout_s,
                    " must be > 0 and <= connection_timeout_s ", connection_timeout_s,
                    "; connect_timeout_s ", connect_timeout_s, " > 0");
  if (!(reconnect_initial_s > 0) || !(reconnect_max_s >= reconnect_initial_s))
    throw makeError("UrClientConfig: reconnect back-off ", reconnect_initial_s, " .. ",
                    reconnect_max_s, " is not a positive range");
  script.validate();
}

double UrClient::monotonicNow() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

UrClient::UrClient(UrClientConfig config) : config_(std::move(config)) {
  config_.validate();
  thread_ = std::thread([this] { run(); });
}

UrClient::~UrClient() {
  {
    std::lock_guard<std::mutex> w(write_mutex_);
    if (inputs_ready_) writeInputs(0, Joint6{}, config_.script.stop_decel_rad_s2);
    socket_.shutdown();
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

bool UrClient::handshake(TcpSocket& socket, std::string& error) {
  framer_.reset();
  RtdePackage reply;
  const double t = config_.connect_timeout_s;
  // Text messages and unknown packages may arrive between the replies.
  const auto other = [this](const RtdePackage& p) {
    if (p.type != static_cast<std::uint8_t>(RtdeCommand::kDataPackage)) handleData(p);
  };
  auto send = [&](const std::vector<std::uint8_t>& bytes) {
    return socket.writeAll(bytes.data(), bytes.size(), t, error);
  };
  if (!send(encodeProtocolVersionRequest(kRtdeProtocolVersion)) ||
      !awaitReply(socket, framer_, RtdeCommand::kRequestProtocolVersion, t, reply, error, other))
    return false;
  const auto accepted = decodeAccepted(reply, error);
  if (!accepted) return false;
  if (!*accepted) {
    error = "controller refused RTDE protocol version 2";
    return false;
  }
  if (!send(encodeEmptyRequest(RtdeCommand::kGetUrControlVersion)) ||
      !awaitReply(socket, framer_, RtdeCommand::kGetUrControlVersion, t, reply, error, other))
    return false;
  const auto version = decodeControllerVersion(reply, error);
  if (!version) return false;

  if (!send(encodeSetupOutputsRequest(config_.frequency_hz, clientOutputRecipe())) ||
      !awaitReply(socket, framer_, RtdeCommand::kSetupOutputs, t, reply, error, other))
    return false;
  const auto outputs = decodeSetupReply(reply, error);
  if (!outputs) return false;
  const auto& fields = outputFields();
  if (outputs->types.size() != fields.size()) {
    error = "output recipe reply lists " + std::to_string(outputs->types.size()) + " types for " +
            std::to_string(fields.size()) + " fields";
    return false;
  }
  std::vector<RtdeType> types;
  for (std::size_t i = 0; i < fields.size(); ++i) {
    const auto type = parseRtdeType(outputs->types[i]);
    if (!type || *type != fields[i].second) {
      error = "output '" + fields[i].first + "': controller reports '" + outputs->types[i] +
              "', expected " + toString(fields[i].second);
      return false;
    }
    types.push_back(*type);
  }

  const std::vector<std::string> inputs = controlInputRecipe();
  if (!send(encodeSetupInputsRequest(inputs)) ||
      !awaitReply(socket, framer_, RtdeCommand::kSetupInputs, t, reply, error, other))
    return false;
  const auto input_reply = decodeSetupReply(reply, error);
  if (!input_reply) return false;
  for (std::size_t i = 0; i < inputs.size(); ++i) {
    const std::string got = i < input_reply->types.size() ? input_reply->types[i] : "missing";
    const std::string want = i < 7 ? "DOUBLE" : "INT32";
    if (got != want) {
      error = "input '" + inputs[i] + "': controller reports '" + got + "'" +
              (got == "IN_USE" ? " (another RTDE client owns it)" : "");
      return false;
    }
  }
  if (input_reply->recipe_id == 0) {
    error = "controller gave input recipe id 0";
    return false;
  }

  {
    std::lock_guard<std::mutex> lock(mutex_);
    output_types_ = types;
    stats_.version = *version;
  }
  {
    std::lock_guard<std::mutex> w(write_mutex_);
    socket_ = std::move(socket);
    input_recipe_id_ = input_reply->recipe_id;
    inputs_ready_ = true;
    // Never resume: the first thing the registers say after a (re)connect is "stop".
    if (!writeInputs(0, Joint6{}, config_.script.stop_decel_rad_s2)) {
      error = "cannot write the RTDE inputs";
      return false;
    }
    const auto start = encodeEmptyRequest(RtdeCommand::kStart);
    if (!socket_.writeAll(start.data(), start.size(), t, error)) return false;
  }
  if (!awaitReply(socket_, framer_, RtdeCommand::kStart, t, reply, error, other)) return false;
  const auto started = decodeAccepted(reply, error);
  if (!started) return false;
  if (!*started) {
    error = "controller refused to start the RTDE stream";
    return false;
  }
  return !config_.send_control_script || sendScript(error);
}

bool UrClient::sendScript(std::string& error) {
  TcpSocket s =
      TcpSocket::connect(config_.host, config_.script_port, config_.connect_timeout_s, error);
  if (!s.valid()) return false;
  const std::string program = controlScript(config_.script);
  if (!s.writeAll(program.data(), program.size(), config_.connect_timeout_s, error)) return false;
  s.shutdown();
  return true;
}

void UrClient::run() {
  double backoff = config_.reconnect_initial_s;
  while (!stop_) {
    std::string error;
    TcpSocket socket =
        TcpSocket::connect(config_.host, config_.rtde_port, config_.connect_timeout_s, error);
    const bool ok = socket.valid() && handshake(socket, error);
    if (ok) {
      {
        std::lock_guard<std::mutex> lock(mutex_);
        ++stats_.connects;
        last_rx_s_ = monotonicNow();
        stale_ = false;
      }
      backoff = config_.reconnect_initial_s;
      stream();
      std::lock_guard<std::mutex> lock(mutex_);
      ++stats_.connection_losses;
      state_.connected = false;
      held_ = true;
      if (stats_.last_error.empty()) stats_.last_error = "connection ended";
    } else {
      std::lock_guard<std::mutex> lock(mutex_);
      ++stats_.failed_attempts;
      stats_.last_error = error;
      state_.connected = false;
    }
    {
      std::lock_guard<std::mutex> w(write_mutex_);
      inputs_ready_ = false;
      socket_.close();
    }
    if (stop_) break;
    std::unique_lock<std::mutex> lock(mutex_);
    cv_.wait_for(lock, std::chrono::duration<double>(backoff), [this] { return stop_.load(); });
    backoff = std::min(2 * backoff, config_.reconnect_max_s);
  }
}

void UrClient::stream() {
  std::uint8_t buf[4096];
  RtdePackage p;
  while (!stop_) {
    while (true) {
      const FrameStatus f = framer_.next(p);
      if (f == FrameStatus::kNeedMore) break;
      if (f == FrameStatus::kError) {
        std::lock_guard<std::mutex> lock(mutex_);
        stats_.last_error = "RTDE stream: " + framer_.error();
        return;
      }
      handleData(p);
    }
    const IoResult r = socket_.readSome(buf, sizeof buf, config_.state_timeout_s / 4);
    if (r.status == IoStatus::kData) {
      framer_.feed(buf, r.bytes);
      continue;
    }
    if (r.status == IoStatus::kClosed || r.status == IoStatus::kError) {
      std::lock_guard<std::mutex> lock(mutex_);
      stats_.last_error = "RTDE connection closed" + (r.error.empty() ? "" : ": " + r.error);
      return;
    }
    const double now = monotonicNow();
    bool send_stop = false;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      const double silent = now - last_rx_s_;
      if (silent > config_.connection_timeout_s) {
        stats_.last_error = "no RTDE data for " + std::to_string(silent) + " s";
        return;
      }
      if (silent > config_.state_timeout_s && !stale_) {
        stale_ = true;
        held_ = true;
        ++stats_.stale_stops;
        send_stop = true;
      }
    }
    if (send_stop) {
      std::lock_guard<std::mutex> w(write_mutex_);
      writeInputs(0, Joint6{}, config_.script.stop_decel_rad_s2);
    }
  }
}

void UrClient::handleData(const RtdePackage& p) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (p.type == static_cast<std::uint8_t>(RtdeCommand::kTextMessage)) {
    std::string error;
    const auto m = decodeTextMessage(p, error);
    ++stats_.text_messages;
    stats_.last_text_message = m ? m->source + ": " + m->message : error;
    return;
  }
  if (p.type != static_cast<std::uint8_t>(RtdeCommand::kDataPackage)) {
    ++stats_.unknown_packages;
    return;
  }
  std::string error;
  const auto data = decodeData(p, output_types_, error);
  if (!data) {
    stats_.last_error = "RTDE data: " + error;
    return;
  }
  RobotState s;
  s.stamp_s = monotonicNow();
  s.controller_time_s = data->values[0].v[0];
  s.q = toJoint6(data->values[1]);
  s.qd = toJoint6(data->values[2]);
  s.target_q = toJoint6(data->values[3]);
  s.robot_mode = static_cast<RobotMode>(static_cast<std::int32_t>(data->values[4].v[0]));
  s.safety_mode = static_cast<SafetyMode>(static_cast<std::int32_t>(data->values[5].v[0]));
  s.runtime_state = static_cast<RuntimeState>(static_cast<std::uint32_t>(data->values[6].v[0]));
  s.sequence = ++stats_.packages;
  s.connected = true;
  if (isSafetyStop(s.safety_mode)) latched_ = true;
  state_ = s;
  last_rx_s_ = s.stamp_s;
  stale_ = false;
  cv_.notify_all();
}

bool UrClient::waitForState(double timeout_s) const {
  std::unique_lock<std::mutex> lock(mutex_);
  const std::uint64_t seen = state_.sequence;
  return cv_.wait_for(lock, std::chrono::duration<double>(timeout_s),
                      [&] { return state_.sequence > seen && state_.connected; });
}

RobotState UrClient::state() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return state_;
}

bool UrClient::writeInputs(int mode, const Joint6& qd, double a) {
  if (!inputs_ready_) return false;
  std::vector<RtdeValue> values(9);
  for (int i = 0; i < 6; ++i) values[i].v[0] = qd[i];
  values[6].v[0] = a;
  counter_ = counter_ == 0x7fffffff ? 1 : counter_ + 1;
  values[7].type = values[8].type = RtdeType::kInt32;
  values[7].v[0] = counter_;
  values[8].v[0] = mode;
  const auto bytes = encodeData(input_recipe_id_, values);
  std::string error;
  const bool ok = socket_.writeAll(bytes.data(), bytes.size(), 0.05, error);
  if (!ok) socket_.shutdown();  // the stream thread notices and reconnects
  std::lock_guard<std::mutex> lock(mutex_);
  if (ok) ++stats_.commands_sent;
  return ok;
}

CommandStatus UrClient::speedJ(const Joint6& qd_rad_s, double a_rad_s2) {
  if (!allFinite(qd_rad_s) || !std::isfinite(a_rad_s2) || !(a_rad_s2 > 0))
    return CommandStatus::kInvalid;
  bool stale_now = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!state_.connected || state_.sequence == 0) return CommandStatus::kNotConnected;
    if (latched_ || isSafetyStop(state_.safety_mode)) return CommandStatus::kSafetyStopped;
    if (held_) return CommandStatus::kHeld;
    if (monotonicNow() - last_rx_s_ > config_.state_timeout_s) {
      stale_now = true;
      held_ = true;
      ++stats_.stale_stops;
    } else if (state_.robot_mode != RobotMode::kRunning ||
               state_.runtime_state != RuntimeState::kPlaying) {
      return CommandStatus::kNotReady;
    }
  }
  std::lock_guard<std::mutex> w(write_mutex_);
  if (stale_now) {
    writeInputs(0, Joint6{}, config_.script.stop_decel_rad_s2);
    return CommandStatus::kStaleState;
  }
  // Uniform scaling keeps the joint-space direction (the planned path) intact.
  double scale = 1.0;
  for (int i = 0; i < 6; ++i) {
    const double limit = config_.speed_fraction * config_.qd_max_rad_s[i];
    if (std::abs(qd_rad_s[i]) > limit) scale = std::min(scale, limit / std::abs(qd_rad_s[i]));
  }
  Joint6 qd;
  for (int i = 0; i < 6; ++i) qd[i] = qd_rad_s[i] * scale;
  const double a_limit = config_.accel_fraction * *std::min_element(config_.qdd_max_rad_s2.begin(),
                                                                    config_.qdd_max_rad_s2.end());
  const double a = std::min(a_rad_s2, a_limit);
  if (!writeInputs(1, qd, a)) return CommandStatus::kNotConnected;
  return (scale < 1.0 || a < a_rad_s2) ? CommandStatus::kLimited : CommandStatus::kAccepted;
}

CommandStatus UrClient::stop(double a_rad_s2) {
  if (!std::isfinite(a_rad_s2) || !(a_rad_s2 > 0)) a_rad_s2 = config_.script.stop_decel_rad_s2;
  const double a_limit =
      *std::min_element(config_.qdd_max_rad_s2.begin(), config_.qdd_max_rad_s2.end());
  const double a = std::min(a_rad_s2, a_limit);
  std::lock_guard<std::mutex> w(write_mutex_);
  if (!writeInputs(0, Joint6{}, a)) return CommandStatus::kNotConnected;
  return a < a_rad_s2 ? CommandStatus::kLimited : CommandStatus::kAccepted;
}

bool UrClient::clearHold() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!state_.connected || monotonicNow() - last_rx_s_ > config_.state_timeout_s) return false;
  held_ = false;
  return true;
}

bool UrClient::held() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return held_;
}

bool UrClient::safetyLatched() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return latched_;
}

bool UrClient::unlockProtectiveStop(double timeout_s, std::string& message) {
  const double deadline = monotonicNow() + timeout_s;
  DashboardClient dashboard;
  if (!dashboard.connect(config_.host, config_.dashboard_port, config_.connect_timeout_s, message))
    return false;
  const DashboardReply reply = dashboard.command("unlock protective stop");
  if (!reply.ok || reply.text.rfind("Protective stop releasing", 0) != 0) {
    message = "dashboard refused to unlock: " + reply.text;
    return false;
  }
  dashboard.closeSafetyPopup();
  {
    std::unique_lock<std::mutex> lock(mutex_);
    const bool normal = cv_.wait_until(
        lock,
        std::chrono::steady_clock::now() +
            std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                std::chrono::duration<double>(std::max(0.0, deadline - monotonicNow()))),
        [this] {
          return state_.connected && !isSafetyStop(state_.safety_mode) &&
                 state_.safety_mode != SafetyMode::kUndefined;
        });
    if (!normal) {
      message =
          std::string("safety mode still ") + toString(state_.safety_mode) + " after the unlock";
      return false;
    }
    latched_ = false;
  }
  {
    std::lock_guard<std::mutex> w(write_mutex_);
    writeInputs(0, Joint6{}, config_.script.stop_decel_rad_s2);
  }
  // The safety stop ended the control program; start it again (at rest: mode 0).
  if (config_.send_control_script && !sendScript(message)) return false;
  std::unique_lock<std::mutex> lock(mutex_);
  const bool playing = cv_.wait_until(
      lock,
      std::chrono::steady_clock::now() +
          std::chrono::duration_cast<std::chrono::steady_clock::duration>(
              std::chrono::duration<double>(std::max(0.05, deadline - monotonicNow()))),
      [this] { return state_.runtime_state == RuntimeState::kPlaying; });
  if (!playing) {
    message = "control program not playing after the unlock";
    return false;
  }
  message = "protective stop unlocked";
  return true;
}

UrClientStats UrClient::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

}  // namespace dangermap::hw::ur
