#include "dangermap/hw/sim/scenario.hpp"

#include <algorithm>
#include <cmath>
#include <set>
#include <string>

#include "dangermap/error.hpp"
#include "dangermap/planners/robot_model.hpp"
#include "depth_noise.hpp"

namespace dangermap::hw::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;

bool finite(const Eigen::Vector3d& v) { return v.allFinite(); }

void requirePositive(double v, const std::string& what) {
  if (!(v > 0.0) || !std::isfinite(v)) throw makeError("Scenario: ", what, " must be > 0, got ", v);
}

void requireNonNegative(double v, const std::string& what) {
  if (!(v >= 0.0) || !std::isfinite(v)) {
    throw makeError("Scenario: ", what, " must be >= 0, got ", v);
  }
}

void requireRigid(const Eigen::Isometry3d& T, const std::string& what) {
  const Eigen::Matrix3d R = T.linear();
  const double err = (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (!T.matrix().allFinite() || err > 1e-6 || R.determinant() <= 0.0) {
    throw makeError("Scenario: ", what, " must be a finite rigid pose, got matrix\n", T.matrix());
  }
}

void requireSize(const Eigen::Vector3d& size, const std::string& what) {
  if (!finite(size) || !(size.minCoeff() > 0.0)) {
    throw makeError("Scenario: ", what, " must have three positive edge lengths, got [",
                    size.transpose(), "]");
  }
}

void requireRange(double lo, double hi, const std::string& what, bool positive) {
  if (!std::isfinite(lo) || !std::isfinite(hi) || lo > hi || (positive ? !(lo > 0.0) : lo < 0.0)) {
    throw makeError("Scenario: ", what, " must be a range ", positive ? "0 < min" : "0 <= min",
                    " <= max, got [", lo, ", ", hi, "]");
  }
}

// Uniform in [0, 1) from 53 random bits: the same on every standard library.
double uniform01(std::uint64_t& state) {
  state += 0x9E3779B97F4A7C15ull;
  return static_cast<double>(detail::mix64(state) >> 11) * 0x1.0p-53;
}

double uniformIn(std::uint64_t& state, double lo, double hi) {
  return lo + (hi - lo) * uniform01(state);
}

Eigen::VectorXd toVector(const Joint6& q) {
  return Eigen::Map<const Eigen::Matrix<double, 6, 1>>(q.data());
}

Joint6 toJoint6(const Eigen::VectorXd& v) {
  Joint6 q{};
  for (int i = 0; i < 6; ++i) q[i] = v(i);
  return q;
}

// An orthonormal basis (u, v) of the plane with unit normal n: u is base x projected into the
// plane (base y when x is too close to the normal).
void planeBasis(const Eigen::Vector3d& n, Eigen::Vector3d& u, Eigen::Vector3d& v) {
  Eigen::Vector3d seed = Eigen::Vector3d::UnitX();
  if (std::abs(n.dot(seed)) > 0.9) seed = Eigen::Vector3d::UnitY();
  u = (seed - n.dot(seed) * n).normalized();
  v = n.cross(u);
}

}  // namespace

double MotionSegment::totalDuration() const noexcept {
  return kind == MotionKind::kCircle ? approach_s + period_s * turns : duration_s;
}

double MotionScript::totalDuration() const noexcept {
  double one = 0.0;
  for (const MotionSegment& s : segments) one += s.totalDuration();
  return one * repetitions;
}

double Scenario::effectiveDuration() const noexcept {
  return duration_s > 0.0 ? duration_s : motion.totalDuration();
}

void Scenario::validate() const {
  for (std::size_t i = 0; i < attached_boxes.size(); ++i) {
    const AttachedBox& b = attached_boxes[i];
    const std::string at = "attached_boxes[" + std::to_string(i) + "]";
    if (b.link.empty()) throw makeError("Scenario: ", at, ".link must name a robot link");
    requireSize(b.size_m, at + ".size_m");
    requireRigid(b.T_link_box, at + ".pose");
  }
  for (std::size_t i = 0; i < static_boxes.size(); ++i) {
    const std::string at = "static_boxes[" + std::to_string(i) + "]";
    requireSize(static_boxes[i].size_m, at + ".size_m");
    requireRigid(static_boxes[i].T_base_box, at + ".pose");
  }
  for (std::size_t i = 0; i < humans.size(); ++i) {
    const HumanArm& h = humans[i];
    const std::string at = "humans[" + std::to_string(i) + "]";
    requirePositive(h.forearm_radius_m, at + ".forearm_radius_m");
    requirePositive(h.forearm_length_m, at + ".forearm_length_m");
    requirePositive(h.hand_radius_m, at + ".hand_radius_m");
    requireNonNegative(h.wrist_offset_m, at + ".wrist_offset_m");
    if (!finite(h.elbow_direction_base) || !(h.elbow_direction_base.norm() > 1e-9)) {
      throw makeError("Scenario: ", at, ".elbow_direction must be a non-zero vector, got [",
                      h.elbow_direction_base.transpose(), "]");
    }
    if (h.random_reach) {
      const RandomReach& r = *h.random_reach;
      const std::string rr = at + ".random_reach";
      if (!finite(r.rest_base) || !finite(r.target_min_base) || !finite(r.target_max_base) ||
          (r.target_max_base - r.target_min_base).minCoeff() < 0.0) {
        throw makeError(
            "Scenario: ", rr, " needs a finite rest point and target_min <= target_max, got min [",
            r.target_min_base.transpose(), "] max [", r.target_max_base.transpose(), "]");
      }
      requireRange(r.reach_s_min, r.reach_s_max, rr + ".reach_s", true);
      requireRange(r.hold_s_min, r.hold_s_max, rr + ".hold_s", false);
      requireRange(r.pause_s_min, r.pause_s_max, rr + ".pause_s", false);
      continue;
    }
    if (h.waypoints.empty()) {
      throw makeError("Scenario: ", at, " needs waypoints or random_reach");
    }
    for (std::size_t k = 0; k < h.waypoints.size(); ++k) {
      const std::string wk = at + ".waypoints[" + std::to_string(k) + "]";
      const HandWaypoint& w = h.waypoints[k];
      if (!finite(w.hand_base)) throw makeError("Scenario: ", wk, ".hand must be finite");
      requireNonNegative(w.t_s, wk + ".t_s");
      if (k > 0 && !(w.t_s > h.waypoints[k - 1].t_s)) {
        throw makeError("Scenario: ", wk, ".t_s must be later than the previous waypoint's ",
                        h.waypoints[k - 1].t_s, ", got ", w.t_s);
      }
    }
    if (h.loop && !(h.waypoints.back().t_s > 0.0)) {
      throw makeError("Scenario: ", at, ".loop needs a last waypoint later than t = 0");
    }
  }
  const MotionScript& m = motion;
  if (m.repetitions < 1) {
    throw makeError("Scenario: motion.repetitions must be >= 1, got ", m.repetitions);
  }
  if (!(m.speed_fraction > 0.0 && m.speed_fraction <= 1.0)) {
    throw makeError("Scenario: motion.speed_fraction must be in (0, 1], got ", m.speed_fraction);
  }
  if (!(m.accel_fraction > 0.0 && m.accel_fraction <= 1.0)) {
    throw makeError("Scenario: motion.accel_fraction must be in (0, 1], got ", m.accel_fraction);
  }
  requireNonNegative(m.position_gain_per_s, "motion.position_gain_per_s");
  requirePositive(m.sample_period_s, "motion.sample_period_s");
  for (std::size_t i = 0; i < m.segments.size(); ++i) {
    const MotionSegment& s = m.segments[i];
    const std::string at = "motion.segments[" + std::to_string(i) + "]";
    switch (s.kind) {
      case MotionKind::kHold:
      case MotionKind::kJoint:
        requirePositive(s.duration_s, at + ".duration_s");
        for (double q : s.q_rad) {
          if (!std::isfinite(q)) throw makeError("Scenario: ", at, ".q must be finite");
        }
        break;
      case MotionKind::kCartesian:
        requirePositive(s.duration_s, at + ".duration_s");
        requireRigid(s.T_base_tool, at + ".pose");
        break;
      case MotionKind::kCircle:
        if (!finite(s.centre_base)) throw makeError("Scenario: ", at, ".centre must be finite");
        if (!finite(s.normal_base) || !(s.normal_base.norm() > 1e-9)) {
          throw makeError("Scenario: ", at, ".normal must be a non-zero vector, got [",
                          s.normal_base.transpose(), "]");
        }
        requirePositive(s.radius_m, at + ".radius_m");
        requirePositive(s.period_s, at + ".period_s");
        requirePositive(s.turns, at + ".turns");
        requireNonNegative(s.approach_s, at + ".approach_s");
        if (s.direction < -1 || s.direction > 1) {
          throw makeError("Scenario: ", at, ".direction must be -1, 0 or 1, got ", s.direction);
        }
        if (!std::isfinite(s.start_angle_rad)) {
          throw makeError("Scenario: ", at, ".start_angle_rad must be finite");
        }
        break;
    }
  }
  std::set<int> ids;
  for (int id : active_cameras) {
    if (!ids.insert(id).second)
      throw makeError("Scenario: active_cameras lists camera ", id, " twice");
  }
  requireNonNegative(duration_s, "duration_s");
}

std::vector<HandWaypoint> randomReachWaypoints(const RandomReach& r, double duration_s) {
  std::uint64_t state = detail::mix64(r.seed ^ 0x3C6EF372FE94F82Bull);
  std::vector<HandWaypoint> out{{0.0, r.rest_base}};
  double t = 0.0;
  while (t <= duration_s) {
    t += uniformIn(state, r.pause_s_min, r.pause_s_max);
    out.push_back({t, r.rest_base});
    Eigen::Vector3d target;
    for (int i = 0; i < 3; ++i) {
      target[i] = uniformIn(state, r.target_min_base[i], r.target_max_base[i]);
    }
    t += uniformIn(state, r.reach_s_min, r.reach_s_max);
    out.push_back({t, target});
    t += uniformIn(state, r.hold_s_min, r.hold_s_max);
    out.push_back({t, target});
    t += uniformIn(state, r.reach_s_min, r.reach_s_max);
    out.push_back({t, r.rest_base});
  }
  // Zero-length pauses or holds would repeat a time: keep times strictly increasing.
  std::vector<HandWaypoint> strict;
  for (const HandWaypoint& w : out) {
    if (strict.empty() || w.t_s > strict.back().t_s) strict.push_back(w);
  }
  return strict;
}

HumanArmState humanArmAt(const HumanArm& arm, double t_s) {
  const std::vector<HandWaypoint>& w = arm.waypoints;
  if (w.empty()) throw makeError("humanArmAt: '", arm.name, "' has no waypoints");
  // The segment (a at ta, b at tb) containing t.
  Eigen::Vector3d a = w.front().hand_base;
  Eigen::Vector3d b = a;
  double ta = 0.0;
  double tb = 0.0;
  double t = t_s;
  if (arm.loop && w.size() >= 2) {
    const double period = w.back().t_s;
    t = std::fmod(t_s, period);
    if (t < 0.0) t += period;
    if (t < w.front().t_s) {
      a = w.back().hand_base;
      b = w.front().hand_base;
      ta = 0.0;
      tb = w.front().t_s;
    }
  }
  if (tb == 0.0) {
    if (t <= w.front().t_s) {
      a = b = w.front().hand_base;
    } else if (t >= w.back().t_s) {
      a = b = w.back().hand_base;
    } else {
      const auto it = std::upper_bound(w.begin(), w.end(), t,
                                       [](double x, const HandWaypoint& p) { return x < p.t_s; });
      a = (it - 1)->hand_base;
      b = it->hand_base;
      ta = (it - 1)->t_s;
      tb = it->t_s;
    }
  }
  HumanArmState s;
  if (tb > ta) {
    const double span = tb - ta;
    const double phase = std::clamp((t - ta) / span, 0.0, 1.0);
    s.hand_centre_base = a + 0.5 * (1.0 - std::cos(kPi * phase)) * (b - a);
    s.hand_velocity_base = (b - a) * (0.5 * kPi * std::sin(kPi * phase) / span);
  } else {
    s.hand_centre_base = a;
  }
  const Eigen::Vector3d dir = arm.elbow_direction_base.normalized();
  s.wrist_base = s.hand_centre_base + arm.wrist_offset_m * dir;
  s.elbow_base = s.wrist_base + arm.forearm_length_m * dir;
  return s;
}

Scenario Scenario::expanded() const {
  Scenario copy = *this;
  const double duration = effectiveDuration();
  for (HumanArm& h : copy.humans) {
    if (!h.random_reach) continue;
    h.waypoints = randomReachWaypoints(*h.random_reach, duration);
    h.loop = false;
    h.random_reach.reset();
  }
  return copy;
}

Eigen::Isometry3d circleToolPose(const MotionSegment& c, double angle_rad) {
  const Eigen::Vector3d n = c.normal_base.normalized();
  Eigen::Vector3d u;
  Eigen::Vector3d v;
  planeBasis(n, u, v);
  const Eigen::Vector3d radial = std::cos(angle_rad) * u + std::sin(angle_rad) * v;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = c.centre_base + c.radius_m * radial;
  const Eigen::Vector3d z = -n;
  T.linear().col(0) = radial;
  T.linear().col(1) = z.cross(radial);
  T.linear().col(2) = z;
  return T;
}

ScriptedMotion::ScriptedMotion(const MotionScript& script, const planners::RobotModel& robot,
                               const Joint6& q_start)
    : dt_s_(script.sample_period_s) {
  if (!(dt_s_ > 0.0)) throw makeError("ScriptedMotion: sample_period_s must be > 0, got ", dt_s_);
  if (robot.numJoints() != 6) {
    throw makeError("ScriptedMotion: the robot must have 6 joints, '", robot.name(), "' has ",
                    robot.numJoints());
  }
  // Every piece of the reference is a function of local time on [0, span], sampled on one
  // global grid so that sample k is at k·dt.
  samples_.push_back(q_start);
  Joint6 q_cur = q_start;
  double t_end = 0.0;
  // Appends samples up to t_end + span of the piece q(τ) = f(τ), τ local time.
  auto append = [&](double span, auto&& f) {
    const double t0 = t_end;
    t_end += span;
    const auto last = static_cast<std::size_t>(std::ceil(t_end / dt_s_ - 1e-9));
    while (samples_.size() <= last) {
      const double tau = std::min(static_cast<double>(samples_.size()) * dt_s_ - t0, span);
      samples_.push_back(f(tau));
    }
  };
  auto jointMove = [&](const Joint6& q0, const Joint6& q1, double span) {
    append(span, [q0, q1, span](double tau) {
      const double w = 0.5 * (1.0 - std::cos(kPi * std::clamp(tau / span, 0.0, 1.0)));
      Joint6 q{};
      for (int i = 0; i < 6; ++i) q[i] = q0[i] + w * (q1[i] - q0[i]);
      return q;
    });
  };
  auto solve = [&](const Eigen::Isometry3d& T, const Joint6& seed, std::size_t index) {
    const std::optional<Eigen::VectorXd> q = robot.nearestInverseKinematics(T, toVector(seed));
    if (!q) {
      throw makeError("ScriptedMotion: motion.segments[", index, "]: tool pose at [",
                      T.translation().transpose(), "] is not reachable");
    }
    return toJoint6(*q);
  };
  const std::size_t n = script.segments.size();
  for (int rep = 0; rep < script.repetitions; ++rep) {
    for (std::size_t i = 0; i < n; ++i) {
      const MotionSegment& s = script.segments[i];
      segment_starts_.push_back(t_end);
      switch (s.kind) {
        case MotionKind::kHold:
          jointMove(q_cur, q_cur, s.duration_s);
          break;
        case MotionKind::kJoint:
          jointMove(q_cur, s.q_rad, s.duration_s);
          q_cur = s.q_rad;
          break;
        case MotionKind::kCartesian: {
          const Joint6 goal = solve(s.T_base_tool, q_cur, i);
          jointMove(q_cur, goal, s.duration_s);
          q_cur = goal;
          break;
        }
        case MotionKind::kCircle: {
          const Joint6 start = solve(circleToolPose(s, s.start_angle_rad), q_cur, i);
          if (s.approach_s > 0.0) jointMove(q_cur, start, s.approach_s);
          const double span = s.period_s * s.turns;
          // The turn sampled on the grid, in the first direction that keeps the IK on one
          // branch within the joint limits (a full base turn fits ±2π only one way round).
          const double t0 = t_end;
          const std::size_t first = static_cast<std::size_t>(std::ceil(t0 / dt_s_ - 1e-9));
          const std::size_t last = static_cast<std::size_t>(std::ceil((t0 + span) / dt_s_ - 1e-9));
          std::vector<int> directions = {s.direction};
          if (s.direction == 0) directions = {1, -1};
          std::string failure;
          std::vector<Joint6> turn;
          for (int direction : directions) {
            const double omega = direction * 2.0 * kPi / s.period_s;
            turn.clear();
            Joint6 seed = start;
            failure.clear();
            for (std::size_t k = std::max(first, samples_.size()); k <= last && failure.empty();
                 ++k) {
              const double tau = std::min(static_cast<double>(k) * dt_s_ - t0, span);
              const Eigen::Isometry3d T = circleToolPose(s, s.start_angle_rad + omega * tau);
              const std::optional<Eigen::VectorXd> sol =
                  robot.nearestInverseKinematics(T, toVector(seed));
              if (!sol) {
                failure = makeError("ScriptedMotion: motion.segments[", i, "]: the circle leaves ",
                                    "the reach at ", tau, " s, tool at [",
                                    T.translation().transpose(), "]")
                              .what();
                break;
              }
              const Joint6 q = toJoint6(*sol);
              for (int j = 0; j < 6 && failure.empty(); ++j) {
                if (std::abs(q[j] - seed[j]) > 0.25) {
                  failure =
                      makeError("ScriptedMotion: motion.segments[", i, "]: the circle's IK ",
                                "jumps ", std::abs(q[j] - seed[j]), " rad on joint ", j + 1, " at ",
                                tau, " s (a singularity, the reach or the joint ", "limits)")
                          .what();
                }
              }
              seed = q;
              turn.push_back(q);
            }
            if (failure.empty()) break;
          }
          if (!failure.empty()) throw Error(failure);
          samples_.insert(samples_.end(), turn.begin(), turn.end());
          t_end += span;
          if (!turn.empty()) q_cur = turn.back();
          break;
        }
      }
    }
  }
  duration_s_ = t_end;
}

Joint6 ScriptedMotion::position(double t_s) const noexcept {
  if (!(t_s > 0.0)) return samples_.front();
  const double x = t_s / dt_s_;
  const auto k = static_cast<std::size_t>(x);
  if (k + 1 >= samples_.size()) return samples_.back();
  const double w = x - static_cast<double>(k);
  Joint6 q{};
  for (int i = 0; i < 6; ++i) q[i] = samples_[k][i] + w * (samples_[k + 1][i] - samples_[k][i]);
  return q;
}

Joint6 ScriptedMotion::velocity(double t_s) const noexcept {
  Joint6 qd{};
  if (!(t_s >= 0.0)) return qd;
  const auto k = static_cast<std::size_t>(t_s / dt_s_);
  if (k + 1 >= samples_.size()) return qd;
  for (int i = 0; i < 6; ++i) qd[i] = (samples_[k + 1][i] - samples_[k][i]) / dt_s_;
  return qd;
}

}  // namespace dangermap::hw::sim
