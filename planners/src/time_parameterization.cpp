#include "dangermap/planners/time_parameterization.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "dangermap/error.hpp"

namespace dangermap::planners {

namespace {
// Peaks of the quintic s(τ) = 10τ³ − 15τ⁴ + 6τ⁵: s' ≤ 15/8, |s''| ≤ 10/√3.
constexpr double kPeakVelocity = 15.0 / 8.0;
const double kPeakAcceleration = 10.0 / std::sqrt(3.0);
}  // namespace

void TimeParameterizationConfig::validate() const {
  std::ostringstream s;
  if (!(velocity_scale > 0.0 && velocity_scale <= 1.0)) {
    s << "TimeParameterizationConfig: velocity_scale must be in (0, 1], got " << velocity_scale;
  } else if (!(acceleration_scale > 0.0 && acceleration_scale <= 1.0)) {
    s << "TimeParameterizationConfig: acceleration_scale must be in (0, 1], got "
      << acceleration_scale;
  } else {
    return;
  }
  throw Error(s.str());
}

JointTrajectory::JointTrajectory(const std::vector<Eigen::VectorXd>& path,
                                 const std::vector<double>& vmax, const std::vector<double>& amax)
    : waypoints_(path) {
  if (path.empty()) throw Error("JointTrajectory: empty path");
  const auto n = static_cast<std::size_t>(path.front().size());
  if (vmax.size() != n || amax.size() != n) {
    std::ostringstream s;
    s << "JointTrajectory: " << n << " joints but " << vmax.size() << " velocity and "
      << amax.size() << " acceleration limits";
    throw Error(s.str());
  }
  for (std::size_t j = 0; j < n; ++j) {
    if (!(vmax[j] > 0.0) || !(amax[j] > 0.0)) {
      std::ostringstream s;
      s << "JointTrajectory: limits of joint " << j << " must be > 0, got " << vmax[j] << ", "
        << amax[j];
      throw Error(s.str());
    }
  }
  start_s_.push_back(0.0);
  for (std::size_t i = 1; i < path.size(); ++i) {
    if (static_cast<std::size_t>(path[i].size()) != n) throw Error("JointTrajectory: ragged path");
    double T = 0.0;
    for (std::size_t j = 0; j < n; ++j) {
      const double d = std::abs(path[i](static_cast<Eigen::Index>(j)) -
                                path[i - 1](static_cast<Eigen::Index>(j)));
      T = std::max({T, kPeakVelocity * d / vmax[j], std::sqrt(kPeakAcceleration * d / amax[j])});
    }
    start_s_.push_back(start_s_.back() + T);
  }
}

void JointTrajectory::sample(double t, Eigen::VectorXd& q, Eigen::VectorXd& qd,
                             Eigen::VectorXd& qdd) const {
  const auto n = waypoints_.front().size();
  qd.setZero(n);
  qdd.setZero(n);
  if (waypoints_.size() == 1 || t <= 0.0) {
    q = waypoints_.front();
    return;
  }
  if (t >= duration()) {
    q = waypoints_.back();
    return;
  }
  std::size_t i = static_cast<std::size_t>(std::upper_bound(start_s_.begin(), start_s_.end(), t) -
                                           start_s_.begin());
  i = std::min(std::max<std::size_t>(i, 1), waypoints_.size() - 1);
  const double T = start_s_[i] - start_s_[i - 1];
  const Eigen::VectorXd d = waypoints_[i] - waypoints_[i - 1];
  if (!(T > 0.0)) {
    q = waypoints_[i];
    return;
  }
  const double u = (t - start_s_[i - 1]) / T;
  const double s = u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
  const double sd = 30.0 * u * u * (1.0 - u) * (1.0 - u) / T;
  const double sdd = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (T * T);
  q = waypoints_[i - 1] + s * d;
  qd = sd * d;
  qdd = sdd * d;
}

Eigen::VectorXd JointTrajectory::position(double t) const {
  Eigen::VectorXd q, qd, qdd;
  sample(t, q, qd, qdd);
  return q;
}

JointTrajectory parameterizeTime(const RobotModel& model, const std::vector<Eigen::VectorXd>& path,
                                 const TimeParameterizationConfig& config) {
  config.validate();
  std::vector<double> v, a;
  for (const auto& lim : model.limits()) {
    v.push_back(config.velocity_scale * lim.velocity);
    a.push_back(config.acceleration_scale * lim.acceleration);
  }
  return JointTrajectory(path, v, a);
}

std::vector<VelocityCommand> velocityCommands(const JointTrajectory& trajectory, double rate_hz) {
  if (rate_hz != 125.0 && rate_hz != 500.0) {
    std::ostringstream s;
    s << "velocityCommands: rate_hz must be 125 or 500, got " << rate_hz;
    throw Error(s.str());
  }
  const double dt = 1.0 / rate_hz;
  const auto cycles = static_cast<std::size_t>(std::ceil(trajectory.duration() * rate_hz - 1e-9));
  std::vector<VelocityCommand> out;
  out.reserve(cycles + 1);
  Eigen::VectorXd prev_qd;
  for (std::size_t k = 0; k <= cycles; ++k) {
    VelocityCommand c;
    c.t_s = static_cast<double>(k) * dt;
    c.q = trajectory.position(c.t_s);
    c.qd = k == cycles ? Eigen::VectorXd::Zero(c.q.size())
                       : Eigen::VectorXd((trajectory.position(c.t_s + dt) - c.q) / dt);
    if (prev_qd.size() == 0) prev_qd = Eigen::VectorXd::Zero(c.q.size());
    c.acceleration = (c.qd - prev_qd).cwiseAbs().maxCoeff() * rate_hz;
    prev_qd = c.qd;
    out.push_back(std::move(c));
  }
  return out;
}

}  // namespace dangermap::planners
