#include "dangermap/planners/self_filter.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "dangermap/error.hpp"

namespace dangermap::planners {

void SelfFilterConfig::validate() const {
  if (!(padding_m >= 0.0) || !std::isfinite(padding_m)) {
    throw makeError("SelfFilterConfig: padding_m must be finite and >= 0, got ", padding_m);
  }
  if (!(refit_threshold >= 0.0) || !std::isfinite(refit_threshold)) {
    throw makeError("SelfFilterConfig: refit_threshold must be finite and >= 0, got ",
                    refit_threshold);
  }
  if (!(max_gap_s > 0.0) || !std::isfinite(max_gap_s)) {
    throw makeError("SelfFilterConfig: max_gap_s must be finite and > 0, got ", max_gap_s);
  }
  if (history_size < 2) {
    throw makeError("SelfFilterConfig: history_size must be at least 2, got ", history_size);
  }
}

JointStateHistory::JointStateHistory(std::size_t capacity) : capacity_(capacity) {
  if (capacity == 0) throw makeError("JointStateHistory: capacity must be > 0");
}

bool JointStateHistory::add(double t_s, const Eigen::VectorXd& q) {
  if (!std::isfinite(t_s) || !q.allFinite()) return false;
  if (!states_.empty() && (t_s <= states_.back().t_s || q.size() != states_.back().q.size())) {
    return false;
  }
  if (states_.size() == capacity_) states_.pop_front();
  states_.push_back({t_s, q});
  return true;
}

double JointStateHistory::newestStamp() const noexcept {
  return states_.empty() ? -std::numeric_limits<double>::infinity() : states_.back().t_s;
}

std::optional<Eigen::VectorXd> JointStateHistory::at(double t_s, double max_gap_s) const {
  if (states_.empty() || !std::isfinite(t_s)) return std::nullopt;
  const Sample& newest = states_.back();
  if (t_s >= newest.t_s) {
    if (t_s - newest.t_s <= max_gap_s) return newest.q;
    return std::nullopt;
  }
  if (t_s < states_.front().t_s) return std::nullopt;
  // First state newer than t_s; the one before it is at or before t_s.
  const auto hi = std::upper_bound(states_.begin(), states_.end(), t_s,
                                   [](double t, const Sample& s) { return t < s.t_s; });
  const auto lo = hi - 1;
  if (lo->t_s == t_s) return lo->q;
  if (hi->t_s - lo->t_s > max_gap_s) return std::nullopt;
  const double w = (t_s - lo->t_s) / (hi->t_s - lo->t_s);
  return Eigen::VectorXd((1.0 - w) * lo->q + w * hi->q);
}

SelfFilter::SelfFilter(const RobotModel& model, const SelfFilterConfig& config)
    : model_(model), config_((config.validate(), config)), history_(config.history_size) {}

bool SelfFilter::addJointState(double t_s, const Eigen::VectorXd& q) {
  if (q.size() != model_.numJoints()) return false;
  return history_.add(t_s, q);
}

bool SelfFilter::bodyAt(double t_s, std::vector<kernels::Capsule>& out) {
  out.clear();
  const std::optional<Eigen::VectorXd> q = history_.at(t_s, config_.max_gap_s);
  if (!q) return false;
  const bool moved =
      !fitted_q_ || ((*q - *fitted_q_).cwiseAbs().maxCoeff() > config_.refit_threshold);
  if (moved) {
    model_.forwardKinematics(*q, link_poses_);
    model_.collisionCapsules(link_poses_, config_.padding_m, posed_);
    fitted_.clear();
    for (const auto& c : posed_) fitted_.push_back(c.template cast<float>());
    fitted_q_ = *q;
    ++refits_;
  } else {
    ++reuses_;
  }
  out = fitted_;
  return true;
}

engine::RobotBodyFn SelfFilter::bodyFunction() {
  return [this](double t_s, std::vector<kernels::Capsule>& out) { return bodyAt(t_s, out); };
}

}  // namespace dangermap::planners
