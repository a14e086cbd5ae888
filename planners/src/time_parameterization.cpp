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
  } else if (!(blend_deviation_rad >= 0.0) || !std::isfinite(blend_deviation_rad)) {
    s << "TimeParameterizationConfig: blend_deviation_rad must be >= 0, got "
      << blend_deviation_rad;
  } else {
    return;
  }
  throw Error(s.str());
}

JointTrajectory::JointTrajectory(const std::vector<Eigen::VectorXd>& path,
                                 const std::vector<double>& vmax, const std::vector<double>& amax)
    : waypoints_(path), max_velocity_(vmax), max_acceleration_(amax) {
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
  motion_s_.assign(path.size(), 0.0);
  overlap_s_.assign(path.size(), 0.0);
  for (std::size_t i = 1; i < path.size(); ++i) {
    if (static_cast<std::size_t>(path[i].size()) != n) throw Error("JointTrajectory: ragged path");
    double T = 0.0;
    for (std::size_t j = 0; j < n; ++j) {
      const double d = std::abs(path[i](static_cast<Eigen::Index>(j)) -
                                path[i - 1](static_cast<Eigen::Index>(j)));
      T = std::max({T, kPeakVelocity * d / vmax[j], std::sqrt(kPeakAcceleration * d / amax[j])});
    }
    motion_s_[i] = T;
  }
  updateTimes();
}

void JointTrajectory::updateTimes() {
  const std::size_t n = waypoints_.size();
  begin_s_.assign(n, 0.0);
  waypoint_s_.assign(n, 0.0);
  for (std::size_t i = 2; i < n; ++i) {
    begin_s_[i] = begin_s_[i - 1] + motion_s_[i - 1] - overlap_s_[i - 1];
  }
  duration_s_ = n > 1 ? begin_s_[n - 1] + motion_s_[n - 1] : 0.0;
  for (std::size_t i = 1; i + 1 < n; ++i) {
    waypoint_s_[i] = begin_s_[i + 1] + 0.5 * overlap_s_[i];
  }
  if (n > 1) waypoint_s_[n - 1] = duration_s_;
}

namespace {
// The quintic and its first two derivatives at u in [0, 1] (clamped).
struct Quintic {
  double s, sd, sdd;
};
Quintic quintic(double u) {
  u = std::clamp(u, 0.0, 1.0);
  return {u * u * u * (10.0 + u * (-15.0 + 6.0 * u)), 30.0 * u * u * (1.0 - u) * (1.0 - u),
          60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)};
}
// Adds the motion by `d` taking `T` seconds, `elapsed` seconds into it, to q, qd and qdd: its
// displacement so far, or, when `finishing` (q holds its end), what it has still to cover.
// Returns its profile there.
Quintic addMotion(const Eigen::VectorXd& d, double T, double elapsed, bool finishing,
                  Eigen::VectorXd& q, Eigen::VectorXd& qd, Eigen::VectorXd& qdd) {
  const Quintic p = quintic(elapsed / T);
  q += (finishing ? p.s - 1.0 : p.s) * d;
  qd += (p.sd / T) * d;
  qdd += (p.sdd / (T * T)) * d;
  return p;
}
}  // namespace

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
  // The last motion begun by t; the one before it may still be running (a rounded corner).
  std::size_t k = static_cast<std::size_t>(
      std::upper_bound(begin_s_.begin() + 1, begin_s_.end(), t) - begin_s_.begin());
  k = std::min(std::max<std::size_t>(k - 1, 1), waypoints_.size() - 1);
  q = waypoints_[k - 1];
  auto add = [&](std::size_t i, bool finishing) {
    const double T = motion_s_[i];
    if (!(T > 0.0)) return;  // a repeated waypoint: nothing to move
    addMotion(waypoints_[i] - waypoints_[i - 1], T, t - begin_s_[i], finishing, q, qd, qdd);
  };
  add(k, false);
  if (k >= 2 && t < begin_s_[k - 1] + motion_s_[k - 1]) add(k - 1, true);
}

Eigen::VectorXd JointTrajectory::position(double t) const {
  Eigen::VectorXd q, qd, qdd;
  sample(t, q, qd, qdd);
  return q;
}

bool JointTrajectory::blendCorner(std::size_t i, double max_deviation,
                                  const MotionFreeFn& motion_free) {
  if (i == 0 || i + 1 >= waypoints_.size() || !(max_deviation > 0.0) || !motion_free) {
    return false;
  }
  const double T1 = motion_s_[i], T2 = motion_s_[i + 1];
  if (!(T1 > 0.0) || !(T2 > 0.0)) return false;
  const Eigen::VectorXd d1 = waypoints_[i] - waypoints_[i - 1];
  const Eigen::VectorXd d2 = waypoints_[i + 1] - waypoints_[i];
  const double len1 = d1.norm(), len2 = d2.norm();
  const auto joints = static_cast<std::size_t>(d1.size());
  // Bounds on how much velocity and acceleration can change between samples: the
  // acceleration and jerk peaks of the two profiles added (the quintic's second derivative
  // is at most 10/sqrt(3) in magnitude, its third at most 60).
  std::vector<double> acc_bound(joints), jerk_bound(joints);
  for (std::size_t j = 0; j < joints; ++j) {
    const auto jj = static_cast<Eigen::Index>(j);
    acc_bound[j] =
        kPeakAcceleration * (std::abs(d1(jj)) / (T1 * T1) + std::abs(d2(jj)) / (T2 * T2));
    jerk_bound[j] = 60.0 * (std::abs(d1(jj)) / (T1 * T1 * T1) + std::abs(d2(jj)) / (T2 * T2 * T2));
  }
  constexpr double kStep = 1e-3;   // limits sampled every millisecond of the rounding,
  constexpr int kCheckEvery = 16;  // the motion checked between every 16th sample
  double overlap = 0.5 * std::min(T1, T2);
  for (int attempt = 0; attempt < 5; ++attempt, overlap *= 0.5) {
    const int samples = std::max(16, static_cast<int>(std::ceil(overlap / kStep)));
    const double h = overlap / samples;
    bool ok = true;
    Eigen::VectorXd q_checked = waypoints_[i] + (quintic((T1 - overlap) / T1).s - 1.0) * d1;
    Eigen::VectorXd q, qd, qdd;
    for (int k = 0; k <= samples && ok; ++k) {
      // The two motions added, as sample() will run them.
      const double tau = k * h;
      q = waypoints_[i];
      qd.setZero(d1.size());
      qdd.setZero(d1.size());
      const Quintic a = addMotion(d1, T1, T1 - overlap + tau, true, q, qd, qdd);
      const Quintic b = addMotion(d2, T2, tau, false, q, qd, qdd);
      for (std::size_t j = 0; j < joints && ok; ++j) {
        const auto jj = static_cast<Eigen::Index>(j);
        ok = std::abs(qd(jj)) + 0.5 * h * acc_bound[j] <= max_velocity_[j] &&
             std::abs(qdd(jj)) + 0.5 * h * jerk_bound[j] <= max_acceleration_[j];
      }
      // The rounded point is no farther from the path than from the nearer of the two lines
      // at the points the motions have reached: what the motion into the corner has still
      // to cover, or what the motion out of it has covered.
      ok = ok && std::min((1.0 - a.s) * len1, b.s * len2) <= max_deviation;
      if (ok && k > 0 && (k % kCheckEvery == 0 || k == samples)) {
        ok = motion_free(q_checked, q);
        q_checked = q;
      }
    }
    if (ok) {
      overlap_s_[i] = overlap;
      updateTimes();
      return true;
    }
  }
  return false;
}

JointTrajectory parameterizeTime(const RobotModel& model, const std::vector<Eigen::VectorXd>& path,
                                 const TimeParameterizationConfig& config,
                                 const MotionFreeFn& motion_free) {
  config.validate();
  std::vector<double> v, a;
  for (const auto& lim : model.limits()) {
    v.push_back(config.velocity_scale * lim.velocity);
    a.push_back(config.acceleration_scale * lim.acceleration);
  }
  JointTrajectory traj(path, v, a);
  if (motion_free && config.blend_deviation_rad > 0.0) {
    for (std::size_t i = 1; i + 1 < path.size(); ++i) {
      traj.blendCorner(i, config.blend_deviation_rad, motion_free);
    }
  }
  return traj;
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
