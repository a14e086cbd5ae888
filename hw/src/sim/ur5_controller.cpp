#include "dangermap/hw/sim/ur5_controller.hpp"

#include <algorithm>
#include <cmath>

#include "dangermap/error.hpp"

namespace dangermap::hw::sim {
namespace {

bool allFinite(const Joint6& v) {
  return std::all_of(v.begin(), v.end(), [](double x) { return std::isfinite(x); });
}

}  // namespace

const char* toString(StopCause cause) noexcept {
  switch (cause) {
    case StopCause::kNone:
      return "none";
    case StopCause::kCommand:
      return "stopj";
    case StopCause::kSpeedjTimeout:
      return "speedj time expired";
    case StopCause::kWatchdog:
      return "watchdog";
    case StopCause::kPositionLimit:
      return "position limit";
    case StopCause::kContact:
      return "contact";
  }
  return "unknown";
}

void Ur5ControllerConfig::validate() const {
  if (!(rate_hz == 500.0 || rate_hz == 125.0))
    throw makeError("Ur5ControllerConfig: rate_hz must be 500 or 125, got ", rate_hz);
  for (int i = 0; i < 6; ++i) {
    if (!(q_min_rad[i] < q_max_rad[i]))
      throw makeError("Ur5ControllerConfig: joint ", i, " q_min_rad ", q_min_rad[i],
                      " is not below q_max_rad ", q_max_rad[i]);
    if (!(qd_max_rad_s[i] > 0) || !(qdd_max_rad_s2[i] > 0))
      throw makeError("Ur5ControllerConfig: joint ", i, " speed/accel limits must be > 0, got ",
                      qd_max_rad_s[i], ", ", qdd_max_rad_s2[i]);
    if (!(q_initial_rad[i] >= q_min_rad[i] && q_initial_rad[i] <= q_max_rad[i]))
      throw makeError("Ur5ControllerConfig: joint ", i, " q_initial_rad ", q_initial_rad[i],
                      " outside its limits");
  }
  if (!(command_latency_s >= 0) || !(watchdog_timeout_s >= 0) || !(unlock_delay_s >= 0))
    throw makeError("Ur5ControllerConfig: latency ", command_latency_s, ", watchdog ",
                    watchdog_timeout_s, " and unlock delay ", unlock_delay_s, " must be >= 0");
  if (!(watchdog_decel_rad_s2 > 0) || !(protective_stop_decel_rad_s2 > 0))
    throw makeError("Ur5ControllerConfig: stop decelerations must be > 0, got ",
                    watchdog_decel_rad_s2, ", ", protective_stop_decel_rad_s2);
}

Ur5Controller::Ur5Controller(Ur5ControllerConfig config, DistanceModel distance)
    : config_(std::move(config)), distance_(std::move(distance)) {
  config_.validate();
  dt_s_ = 1.0 / config_.rate_hz;
  status_.q = config_.q_initial_rad;
  status_.robot_mode = config_.initial_robot_mode;
  if (distance_) {
    status_.last_distance_m = distance_(status_.q, 0.0);
    status_.min_distance_m = status_.last_distance_m;
  }
}

CommandStatus Ur5Controller::checkMotionAllowed() const {
  if (isSafetyStop(status_.safety_mode)) return CommandStatus::kSafetyStopped;
  if (status_.robot_mode != RobotMode::kRunning) return CommandStatus::kNotReady;
  return CommandStatus::kAccepted;
}

CommandStatus Ur5Controller::speedj(const Joint6& qd_rad_s, double a_rad_s2, double t_s,
                                    double issued_s) {
  if (!allFinite(qd_rad_s) || !std::isfinite(a_rad_s2) || !(a_rad_s2 > 0) || !std::isfinite(t_s) ||
      t_s < 0 || !std::isfinite(issued_s))
    return CommandStatus::kInvalid;
  const CommandStatus allowed = checkMotionAllowed();
  if (allowed != CommandStatus::kAccepted) return allowed;
  bool limited = false;
  // Uniform scaling keeps the joint-space direction of the commanded motion.
  double scale = 1.0;
  for (int i = 0; i < 6; ++i)
    if (std::abs(qd_rad_s[i]) > config_.qd_max_rad_s[i])
      scale = std::min(scale, config_.qd_max_rad_s[i] / std::abs(qd_rad_s[i]));
  Command c;
  for (int i = 0; i < 6; ++i) c.qd[i] = qd_rad_s[i] * scale;
  limited = scale < 1.0;
  const double a_max =
      *std::min_element(config_.qdd_max_rad_s2.begin(), config_.qdd_max_rad_s2.end());
  c.a = std::min(a_rad_s2, a_max);
  limited = limited || c.a < a_rad_s2;
  c.t_s = t_s;
  c.activate_s = issued_s + config_.command_latency_s;
  pending_.push_back(c);
  last_command_s_ = std::max(last_command_s_, issued_s);
  if (limited) ++status_.limited_commands;
  return limited ? CommandStatus::kLimited : CommandStatus::kAccepted;
}

CommandStatus Ur5Controller::stopj(double a_rad_s2, double issued_s) {
  if (!std::isfinite(a_rad_s2) || !(a_rad_s2 > 0) || !std::isfinite(issued_s))
    return CommandStatus::kInvalid;
  Command c;
  c.is_stop = true;
  const double a_max =
      *std::min_element(config_.qdd_max_rad_s2.begin(), config_.qdd_max_rad_s2.end());
  c.a = std::min(a_rad_s2, a_max);
  c.activate_s = issued_s + config_.command_latency_s;
  pending_.push_back(c);
  return c.a < a_rad_s2 ? CommandStatus::kLimited : CommandStatus::kAccepted;
}

void Ur5Controller::beginRamp(const Joint6& target, double a, bool stopping, StopCause cause) {
  // speedj/stopj: the axis with the largest speed change ramps at a; the others at the rate
  // that makes them arrive at the same instant.
  double largest = 0.0;
  for (int i = 0; i < 6; ++i) largest = std::max(largest, std::abs(target[i] - status_.qd[i]));
  for (int i = 0; i < 6; ++i)
    ramp_rate_[i] = largest > 0 ? a * std::abs(target[i] - status_.qd[i]) / largest : a;
  status_.target_qd = target;
  ramp_a_ = a;
  speed_active_ = !stopping;
  if (stopping) {
    expiry_s_ = 0.0;
    status_.last_stop_cause = cause;
  }
}

void Ur5Controller::applyDueCommands() {
  const double now = status_.t_s + 1e-9;
  while (!pending_.empty() && pending_.front().activate_s <= now) {
    const Command c = pending_.front();
    pending_.pop_front();
    if (c.is_stop) {
      if (!isSafetyStop(status_.safety_mode)) beginRamp(Joint6{}, c.a, true, StopCause::kCommand);
      continue;
    }
    // A speed command queued before a safety stop must not restart the arm.
    if (checkMotionAllowed() != CommandStatus::kAccepted) continue;
    beginRamp(c.qd, c.a, false, StopCause::kNone);
    expiry_s_ = c.t_s > 0 ? c.activate_s + c.t_s : 0.0;
  }
}

void Ur5Controller::step() {
  const double now = status_.t_s;
  applyDueCommands();
  if (speed_active_ && expiry_s_ > 0 && now >= expiry_s_ - 1e-9) {
    // speedj(qd, a, t) returned and nothing followed it: the arm stops at a.
    beginRamp(Joint6{}, ramp_a_, true, StopCause::kSpeedjTimeout);
  }
  if (speed_active_ && config_.watchdog_timeout_s > 0 &&
      now - last_command_s_ > config_.watchdog_timeout_s + 1e-9) {
    beginRamp(Joint6{}, config_.watchdog_decel_rad_s2, true, StopCause::kWatchdog);
    ++status_.watchdog_stops;
  }

  // Exact integration of a piecewise-constant acceleration over the cycle.
  for (int i = 0; i < 6; ++i) {
    const double v0 = status_.qd[i];
    const double dv_max = ramp_rate_[i] * dt_s_;
    const double dv = std::clamp(status_.target_qd[i] - v0, -dv_max, dv_max);
    const double v1 = v0 + dv;
    double q1;
    if (std::abs(status_.target_qd[i] - v0) <= dv_max && dv_max > 0) {
      const double t_ramp = std::abs(dv) / ramp_rate_[i];  // reaches the target mid-cycle
      q1 = status_.q[i] + 0.5 * (v0 + v1) * t_ramp + v1 * (dt_s_ - t_ramp);
    } else {
      q1 = status_.q[i] + 0.5 * (v0 + v1) * dt_s_;
    }
    status_.q[i] = q1;
    status_.qd[i] = v1;
  }
  status_.t_s = now + dt_s_;
  ++status_.cycles;

  // Position limits: the joint halts at the limit and the safety system stops the arm.
  bool violated = false;
  for (int i = 0; i < 6; ++i) {
    if (status_.q[i] < config_.q_min_rad[i] || status_.q[i] > config_.q_max_rad[i]) {
      status_.q[i] = std::clamp(status_.q[i], config_.q_min_rad[i], config_.q_max_rad[i]);
      status_.qd[i] = 0.0;
      violated = true;
    }
  }
  if (violated && !isSafetyStop(status_.safety_mode))
    triggerProtectiveStop(StopCause::kPositionLimit);
  checkDistance();
}

void Ur5Controller::checkDistance() {
  if (!distance_) return;
  const double previous = status_.last_distance_m;
  const double d = distance_(status_.q, status_.t_s);
  status_.last_distance_m = d;
  status_.min_distance_m = std::min(status_.min_distance_m, d);
  const bool contact = d <= config_.contact_distance_m;
  if (contact) {
    ++status_.contact_cycles;
    if (!in_contact_) {
      ++status_.contact_onsets;
      if (contacts_.size() < config_.max_recorded_contacts)
        contacts_.push_back({status_.t_s, d, status_.q});
    }
  }
  in_contact_ = contact;
  // Moving out of a contact after an unlock is allowed; closing in is not.
  const bool moving =
      std::any_of(status_.qd.begin(), status_.qd.end(), [](double v) { return v != 0.0; });
  if (contact && moving && d <= previous && config_.protective_stop_on_contact &&
      !isSafetyStop(status_.safety_mode))
    triggerProtectiveStop(StopCause::kContact);
}

void Ur5Controller::advanceTo(double t_s) {
  while (status_.t_s < t_s - 1e-9) step();
}

void Ur5Controller::triggerProtectiveStop(StopCause cause) {
  pending_.clear();
  beginRamp(Joint6{}, config_.protective_stop_decel_rad_s2, true, cause);
  status_.safety_mode = SafetyMode::kProtectiveStop;
  protective_stop_s_ = status_.t_s;
  ++status_.protective_stops;
}

bool Ur5Controller::unlockProtectiveStop() {
  if (status_.safety_mode != SafetyMode::kProtectiveStop) return false;
  const bool still =
      std::all_of(status_.qd.begin(), status_.qd.end(), [](double v) { return v == 0.0; });
  if (!still || status_.t_s - protective_stop_s_ < config_.unlock_delay_s - 1e-9) return false;
  status_.safety_mode = SafetyMode::kNormal;
  return true;
}

void Ur5Controller::setRobotMode(RobotMode mode) {
  if (mode != RobotMode::kRunning) {
    // No power or brakes engaged: the arm is held where it is.
    pending_.clear();
    status_.qd = Joint6{};
    status_.target_qd = Joint6{};
    speed_active_ = false;
  }
  status_.robot_mode = mode;
}

RobotState Ur5Controller::state() const {
  RobotState s;
  s.stamp_s = status_.t_s;
  s.controller_time_s = status_.t_s;
  s.q = status_.q;
  s.qd = status_.qd;
  s.target_q = status_.q;
  s.robot_mode = status_.robot_mode;
  s.safety_mode = status_.safety_mode;
  s.runtime_state = RuntimeState::kPlaying;
  s.sequence = status_.cycles + 1;
  s.connected = true;
  return s;
}

CommandStatus Ur5Controller::speedJ(const Joint6& qd_rad_s, double a_rad_s2) {
  return speedj(qd_rad_s, a_rad_s2, 0.0, status_.t_s);
}

CommandStatus Ur5Controller::stop(double a_rad_s2) { return stopj(a_rad_s2, status_.t_s); }

}  // namespace dangermap::hw::sim
