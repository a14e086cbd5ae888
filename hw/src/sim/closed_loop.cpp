#include "dangermap/hw/sim/closed_loop.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

#include "dangermap/error.hpp"
#include "dangermap/kernels/capsules.hpp"

namespace dangermap::hw::sim {

namespace {

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

Eigen::VectorXd toVector(const Joint6& q) { return Eigen::Map<const Eigen::VectorXd>(q.data(), 6); }

bool positiveFinite(double v) { return v > 0.0 && std::isfinite(v); }

}  // namespace

engine::IntegratorConfig workcellIntegratorConfig(double table_z_m, double above_table_m) {
  engine::IntegratorConfig c;
  kernels::CropParams& crop = c.preprocess.crop;
  crop.use_box = true;
  crop.box_min = Eigen::Vector3f(-crop.radius_m, -crop.radius_m,
                                 static_cast<float>(table_z_m + above_table_m));
  crop.box_max = Eigen::Vector3f::Constant(crop.radius_m);
  c.self_filter = engine::SelfFilterMode::kRayMask;
  return c;
}

void CautionConfig::validate() const {
  if (!(keep_away_m >= 0.0) || !std::isfinite(keep_away_m)) {
    throw makeError("CautionConfig: keep_away_m must be >= 0, got ", keep_away_m);
  }
  if (!positiveFinite(max_hand_speed_m_s) || !positiveFinite(step_s) ||
      !positiveFinite(history_s)) {
    throw makeError("CautionConfig: max_hand_speed_m_s, step_s and history_s must be > 0, got ",
                    max_hand_speed_m_s, ", ", step_s, ", ", history_s);
  }
}

void ClosedLoopConfig::validate() const {
  integrator.validate();
  self_filter.validate();
  supervisor.validate();
  caution.validate();
  if (!(map_latency_s >= 0.0) || !std::isfinite(map_latency_s)) {
    throw makeError("ClosedLoopConfig: map_latency_s must be >= 0, got ", map_latency_s);
  }
  if (!positiveFinite(speedj_time_s) || !positiveFinite(tool_path_period_s)) {
    throw makeError("ClosedLoopConfig: speedj_time_s and tool_path_period_s must be > 0, got ",
                    speedj_time_s, " and ", tool_path_period_s);
  }
}

// ---------------------------------------------------------------------------------------------
// CautiousHumans

CautiousHumans::CautiousHumans(const Workcell& workcell, const CautionConfig& config)
    : workcell_(workcell), config_((config.validate(), config)) {
  Sample first{0.0, {}};
  for (const HumanArm& arm : workcell_.scenario().humans) {
    first.states.push_back(humanArmAt(arm, 0.0));
  }
  history_.push_back(std::move(first));
}

HumanMotionFn CautiousHumans::motionFunction() {
  return [this](std::size_t index, double t_s) { return at(index, t_s); };
}

HumanArmState humanArmFromHand(const HumanArm& arm, const Eigen::Vector3d& hand_base,
                               const Eigen::Vector3d& velocity_base) {
  const Eigen::Vector3d dir = arm.elbow_direction_base.normalized();
  HumanArmState s;
  s.hand_centre_base = hand_base;
  s.hand_velocity_base = velocity_base;
  s.wrist_base = hand_base + arm.wrist_offset_m * dir;
  s.elbow_base = s.wrist_base + arm.forearm_length_m * dir;
  return s;
}

double CautiousHumans::clearance(std::size_t index, const HumanArmState& s,
                                 const std::vector<kernels::CapsuleD>& body) const {
  const HumanArm& arm = workcell_.scenario().humans[index];
  const kernels::CapsuleD forearm{s.wrist_base, s.elbow_base, arm.forearm_radius_m};
  double d = std::numeric_limits<double>::infinity();
  for (const auto& c : body) {
    d = std::min({d, kernels::capsuleCapsuleDistance(c, forearm),
                  kernels::capsuleSphereDistance(c, s.hand_centre_base, arm.hand_radius_m)});
  }
  return d;
}

void CautiousHumans::stepTo(double t_s) {
  const auto& humans = workcell_.scenario().humans;
  std::vector<kernels::CapsuleD> body;
  while (history_.back().t_s < t_s - 1e-12) {
    const Sample& last = history_.back();
    const double t = std::min(last.t_s + config_.step_s, t_s);
    const double dt = t - last.t_s;
    // The arm where the person last saw it: the controller's latest state.
    body = workcell_.robot().collisionCapsules(toVector(workcell_.controller().status().q));
    Sample next{t, {}};
    for (std::size_t i = 0; i < humans.size(); ++i) {
      const HumanArmState scripted = humanArmAt(humans[i], t);
      const Eigen::Vector3d& hand = last.states[i].hand_centre_base;
      Eigen::Vector3d step = scripted.hand_centre_base - hand;
      const double max_step = config_.max_hand_speed_m_s * dt;
      if (step.norm() > max_step) step *= max_step / step.norm();
      HumanArmState candidate =
          humanArmFromHand(humans[i], hand + step, dt > 0.0 ? step / dt : step);
      if (config_.keep_away_m > 0.0) {
        const double now = clearance(i, last.states[i], body);
        const double then = clearance(i, candidate, body);
        if (then < config_.keep_away_m && then < now) {
          candidate = humanArmFromHand(humans[i], hand, Eigen::Vector3d::Zero());
        }
      }
      next.states.push_back(candidate);
    }
    history_.push_back(std::move(next));
    while (history_.size() > 2 && history_.front().t_s < t - config_.history_s)
      history_.pop_front();
  }
}

HumanArmState CautiousHumans::at(std::size_t index, double t_s) {
  if (config_.keep_away_m <= 0.0) return humanArmAt(workcell_.scenario().humans[index], t_s);
  stepTo(t_s);
  if (t_s <= history_.front().t_s) return history_.front().states[index];
  const auto it = std::lower_bound(history_.begin(), history_.end(), t_s,
                                   [](const Sample& s, double t) { return s.t_s < t; });
  if (it == history_.end()) return history_.back().states[index];
  if (it == history_.begin()) return it->states[index];
  const Sample& b = *it;
  const Sample& a = *(it - 1);
  const double w = (t_s - a.t_s) / std::max(b.t_s - a.t_s, 1e-12);
  const Eigen::Vector3d hand =
      a.states[index].hand_centre_base +
      w * (b.states[index].hand_centre_base - a.states[index].hand_centre_base);
  return humanArmFromHand(workcell_.scenario().humans[index], hand,
                          b.states[index].hand_velocity_base);
}

// ---------------------------------------------------------------------------------------------
// ClosedLoop

ClosedLoop::ClosedLoop(const WorkcellConfig& workcell, const Scenario& scenario,
                       const ClosedLoopConfig& config)
    : config_((config.validate(), config)) {
  if (!scenario.motion.segments.empty()) {
    throw makeError("ClosedLoop: scenario '", scenario.name,
                    "' has a motion script; the supervisor drives the arm, so it must be empty");
  }
  workcell_ = std::make_unique<Workcell>(workcell, scenario);
  humans_ = std::make_unique<CautiousHumans>(*workcell_, config_.caution);
  if (config_.caution.keep_away_m > 0.0) workcell_->setHumanMotion(humans_->motionFunction());
  integrator_ = std::make_unique<engine::Integrator>(config_.integrator);
  self_filter_ = std::make_unique<planners::SelfFilter>(workcell_->robot(), config_.self_filter);
  integrator_->setRobotBody(self_filter_->bodyFunction());
  supervisor_ = std::make_unique<planners::Supervisor>(workcell_->robot(), config_.supervisor);
  self_filter_->addJointState(workcell_->time(), toVector(workcell_->controller().status().q));
}

ClosedLoop::~ClosedLoop() = default;

planners::RobotFeedback ClosedLoop::feedback() const {
  const auto& st = workcell_->controller().status();
  planners::RobotFeedback fb;
  fb.valid = st.robot_mode == RobotMode::kRunning && !isSafetyStop(st.safety_mode) &&
             !(st.t_s < state_lost_until_s_);
  fb.stamp_s = st.t_s;
  fb.q = toVector(st.q);
  fb.qd = toVector(st.qd);
  return fb;
}

void ClosedLoop::step() {
  Ur5Controller& controller = workcell_->controller();
  const double t_next = controller.time() + controller.cyclePeriod();
  auto t0 = Clock::now();
  workcell_->advanceTo(t_next, frames_);
  stats_.render_ms += msSince(t0);
  ++stats_.cycles;
  const double now = workcell_->time();
  self_filter_->addJointState(now, toVector(controller.status().q));

  if (!frames_.empty()) {
    t0 = Clock::now();
    const auto results = integrator_->integrateBatch(frames_);
    stats_.integrate_ms += msSince(t0);
    stats_.frames += frames_.size();
    double newest = -std::numeric_limits<double>::infinity();
    for (std::size_t i = 0; i < results.size(); ++i) {
      if (results[i].status == engine::FrameStatus::kIntegrated) {
        ++stats_.frames_integrated;
        newest = std::max(newest, frames_[i].stamp_s);
      }
    }
    if (std::isfinite(newest)) {
      in_flight_.emplace_back(newest + config_.map_latency_s, integrator_->snapshot());
    }
  }
  while (!in_flight_.empty() && in_flight_.front().first <= now + 1e-9) {
    if (!(now < maps_dropped_until_s_) && in_flight_.front().second) {
      supervisor_->onMap(in_flight_.front().second);
      deliveries_.emplace_back(now, in_flight_.front().second->latestStamp());
      ++stats_.maps;
    }
    in_flight_.pop_front();
  }

  t0 = Clock::now();
  const planners::SupervisorCommand cmd = supervisor_->tick(now, feedback());
  stats_.supervisor_ms += msSince(t0);
  if (cmd.stop || cmd.qd.size() != 6) {
    controller.stopj(cmd.acceleration, now);
  } else {
    Joint6 qd{};
    for (int j = 0; j < 6; ++j) qd[static_cast<std::size_t>(j)] = cmd.qd(j);
    controller.speedj(qd, cmd.acceleration, config_.speedj_time_s, now);
  }

  if (now >= next_tool_sample_s_ - 1e-9) {
    tool_path_.emplace_back(
        now, workcell_->robot().toolPose(toVector(controller.status().q)).translation());
    next_tool_sample_s_ += config_.tool_path_period_s;
  }
}

void ClosedLoop::advanceTo(double t_s) {
  while (workcell_->time() < t_s - 1e-9) step();
}

}  // namespace dangermap::hw::sim
