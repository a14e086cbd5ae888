#include "dangermap/planners/reflex_monitor.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <utility>

#include "dangermap/error.hpp"

namespace dangermap::planners {

namespace {

bool finiteNonNegative(double v) { return std::isfinite(v) && v >= 0.0; }

// Closest points between the segment a–b and the box [lo, hi]: alternating projection
// converges for two convex sets; at most 24 rounds (far below a millimetre at voxel scale),
// fewer once a round no longer moves the box point; the distance itself comes from the
// exact kernel.
void closestSegmentBoxPoints(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                             const Eigen::Vector3d& lo, const Eigen::Vector3d& hi,
                             Eigen::Vector3d& on_segment, Eigen::Vector3d& on_box) {
  on_box = (0.5 * (a + b)).cwiseMax(lo).cwiseMin(hi);
  for (int it = 0; it < 24; ++it) {
    const double t = kernels::closestSegmentParameter<double>(on_box, a, b);
    on_segment = a + t * (b - a);
    const Eigen::Vector3d next = on_segment.cwiseMax(lo).cwiseMin(hi);
    const bool settled = (next - on_box).squaredNorm() < 1e-18;
    on_box = next;
    if (settled) break;
  }
}

double segmentAabbDistance(const kernels::CapsuleD& c, const Eigen::AlignedBox3d& box) {
  const Eigen::Vector3d centre = box.center();
  const Eigen::Vector3d half = 0.5 * box.sizes();
  return kernels::segmentBoxDistance<double>(c.a - centre, c.b - centre, half) - c.radius;
}

// The voxel of `ob` nearest to the body's surface. With the obstacle's blocks, a block is
// scanned only if its box (the exact capsule–box distance is a lower bound for its voxels)
// can beat the best voxel so far, and capsules whose distance to the obstacle's box cannot
// are skipped; the distance equals that of the plain scan over every voxel and capsule.
void nearestVoxel(const std::vector<kernels::CapsuleD>& body, const TrackedObstacle& ob, double res,
                  double& best, std::size_t& best_capsule, Eigen::Vector3d& best_centre) {
  const Eigen::Vector3d half = Eigen::Vector3d::Constant(0.5 * res);
  const double half_diagonal = half.norm();
  const auto scan = [&](const kernels::VoxelKey* begin, const kernels::VoxelKey* end,
                        std::size_t c) {
    for (const kernels::VoxelKey* k = begin; k != end; ++k) {
      const Eigen::Vector3d centre = Eigen::Vector3d(k->x, k->y, k->z) * res + half;
      // The distance to the centre less the half diagonal bounds the box's from below.
      if (kernels::pointSegmentDistance<double>(centre, body[c].a, body[c].b) - half_diagonal -
              body[c].radius >=
          best) {
        continue;
      }
      const double d =
          kernels::segmentBoxDistance<double>(body[c].a - centre, body[c].b - centre, half) -
          body[c].radius;
      if (d < best) {
        best = d;
        best_capsule = c;
        best_centre = centre;
      }
    }
  };
  if (ob.block_begin.size() != ob.block_bounds.size() + 1 ||
      ob.block_voxels.size() != ob.voxels.size()) {
    for (std::size_t c = 0; c < body.size(); ++c) {
      scan(ob.voxels.data(), ob.voxels.data() + ob.voxels.size(), c);
    }
    return;
  }
  // Capsules nearest the obstacle's box first; per capsule its nearest block first, then
  // every block that can still beat the best so far.
  thread_local std::vector<std::pair<double, std::size_t>> capsule_order;
  thread_local std::vector<double> block_bound;
  capsule_order.clear();
  for (std::size_t c = 0; c < body.size(); ++c) {
    capsule_order.emplace_back(segmentAabbDistance(body[c], ob.bounds), c);
  }
  std::sort(capsule_order.begin(), capsule_order.end());
  const kernels::VoxelKey* base = ob.block_voxels.data();
  const std::size_t blocks = ob.block_bounds.size();
  block_bound.resize(blocks);
  for (const auto& [obstacle_bound, c] : capsule_order) {
    if (obstacle_bound >= best) break;
    std::size_t nearest = 0;
    for (std::size_t b = 0; b < blocks; ++b) {
      // A cheap lower bound: the segment's distance to the box centre less the half diagonal.
      const Eigen::AlignedBox3d& box = ob.block_bounds[b];
      block_bound[b] = kernels::pointSegmentDistance<double>(box.center(), body[c].a, body[c].b) -
                       0.5 * box.sizes().norm() - body[c].radius;
      if (block_bound[b] < block_bound[nearest]) nearest = b;
    }
    if (blocks == 0 || block_bound[nearest] >= best) continue;
    scan(base + ob.block_begin[nearest], base + ob.block_begin[nearest + 1], c);
    for (std::size_t b = 0; b < blocks; ++b) {
      if (b == nearest || block_bound[b] >= best) continue;
      if (segmentAabbDistance(body[c], ob.block_bounds[b]) >= best) continue;  // exact bound
      scan(base + ob.block_begin[b], base + ob.block_begin[b + 1], c);
    }
  }
}

}  // namespace

bool velocityMeasured(const TrackedObstacle& obstacle, const ReflexConfig& config) {
  return obstacle.has_velocity && obstacle.observations >= config.min_observations_for_velocity;
}

void ReflexConfig::validate() const {
  if (!(gamma > 0.0) || !std::isfinite(gamma)) {
    throw makeError("ReflexConfig: gamma must be finite and > 0, got ", gamma);
  }
  if (!(threshold > 0.0) || !std::isfinite(threshold)) {
    throw makeError("ReflexConfig: threshold must be finite and > 0, got ", threshold);
  }
  if (!finiteNonNegative(guard_distance_m)) {
    throw makeError("ReflexConfig: guard_distance_m must be finite and >= 0, got ",
                    guard_distance_m);
  }
  if (!finiteNonNegative(new_obstacle_guard_m) || !finiteNonNegative(new_obstacle_window_s)) {
    throw makeError("ReflexConfig: new_obstacle_guard_m and new_obstacle_window_s must be >= 0, ",
                    "got ", new_obstacle_guard_m, " and ", new_obstacle_window_s);
  }
  if (new_obstacle_min_voxels == 0) {
    throw makeError("ReflexConfig: new_obstacle_min_voxels must be >= 1");
  }
  if (min_observations_for_velocity < 2) {
    throw makeError("ReflexConfig: min_observations_for_velocity must be >= 2, got ",
                    min_observations_for_velocity);
  }
  for (const auto& [name, v] :
       {std::pair<const char*, double>{"iso_min_human_speed_m_s", iso_min_human_speed_m_s},
        {"iso_reaction_time_s", iso_reaction_time_s},
        {"iso_stopping_time_s", iso_stopping_time_s},
        {"iso_stopping_distance_m", iso_stopping_distance_m},
        {"iso_intrusion_m", iso_intrusion_m},
        {"iso_uncertainty_m", iso_uncertainty_m}}) {
    if (!finiteNonNegative(v)) throw makeError("ReflexConfig: ", name, " must be >= 0, got ", v);
  }
}

void SpeedSeparationConfig::validate() const {
  for (const auto& [name, v] : {std::pair<const char*, double>{"reaction_time_s", reaction_time_s},
                                {"unmeasured_human_speed_m_s", unmeasured_human_speed_m_s},
                                {"min_human_speed_m_s", min_human_speed_m_s},
                                {"intrusion_m", intrusion_m},
                                {"uncertainty_m", uncertainty_m}}) {
    if (!finiteNonNegative(v)) {
      throw makeError("SpeedSeparationConfig: ", name, " must be finite and >= 0, got ", v);
    }
  }
}

double ssmSpeedScale(const SpeedSeparationConfig& config, double distance_m, double human_speed_m_s,
                     double robot_speed_m_s, double braking_time_s) {
  const double v_h = std::max(0.0, human_speed_m_s);
  const double v_r = std::max(0.0, robot_speed_m_s);
  const double t_b = std::max(0.0, braking_time_s);
  // S_p(s) − D = a·s² + b·s + k, increasing in s ≥ 0 (a, b ≥ 0).
  const double a = 0.5 * v_r * t_b;
  const double b = v_h * t_b + v_r * config.reaction_time_s;
  const double k =
      v_h * config.reaction_time_s + config.intrusion_m + config.uncertainty_m - distance_m;
  if (!(k < 0.0)) return 0.0;  // too near even at rest (also for a NaN distance)
  if (a + b + k <= 0.0) return 1.0;
  // The positive root; b > 0 or a > 0 here. Written to avoid cancellation for small a.
  const double s = (-2.0 * k) / (b + std::sqrt(b * b - 4.0 * a * k));
  return std::clamp(s, 0.0, 1.0);
}

ReflexMonitor::ReflexMonitor(const ReflexConfig& config) : config_((config.validate(), config)) {}

double ReflexMonitor::paperRisk(double speed_m_s, double distance_m, double gamma) {
  const double v2 = speed_m_s * speed_m_s;
  if (v2 == 0.0) return 0.0;
  if (distance_m <= 0.0) return std::numeric_limits<double>::infinity();
  return v2 / (gamma * distance_m);  // Eq. 2
}

double ReflexMonitor::protectiveSeparation(double human_speed_m_s, double robot_speed_m_s) const {
  const auto& c = config_;
  const double v_h = std::max(human_speed_m_s, c.iso_min_human_speed_m_s);
  const double s_h = v_h * (c.iso_reaction_time_s + c.iso_stopping_time_s);
  const double s_r = robot_speed_m_s * c.iso_reaction_time_s;
  return s_h + s_r + c.iso_stopping_distance_m + c.iso_intrusion_m + c.iso_uncertainty_m;
}

ReflexAssessment ReflexMonitor::assess(const std::vector<kernels::CapsuleD>& body,
                                       const std::vector<TrackedObstacle>& obstacles,
                                       double resolution_m, double robot_speed_m_s) const {
  ReflexAssessment out;
  out.min_distance_m = std::numeric_limits<double>::infinity();
  const Eigen::Vector3d half = Eigen::Vector3d::Constant(0.5 * resolution_m);
  double worst_score = -1.0;
  for (const TrackedObstacle& ob : obstacles) {
    ObstacleRisk r;
    r.obstacle_id = ob.id;
    r.centroid = ob.centroid;
    r.speed_m_s =
        ob.observations >= config_.min_observations_for_velocity ? ob.velocity.norm() : 0.0;
    // D_eucl: the nearest voxel box to any capsule surface.
    double best = std::numeric_limits<double>::infinity();
    std::size_t best_capsule = 0;
    Eigen::Vector3d best_centre = Eigen::Vector3d::Zero();
    nearestVoxel(body, ob, resolution_m, best, best_capsule, best_centre);
    if (!std::isfinite(best)) continue;  // no body or an empty cluster
    r.distance_m = std::max(0.0, best);
    const kernels::CapsuleD& cap = body[best_capsule];
    Eigen::Vector3d on_axis, on_box;
    closestSegmentBoxPoints(cap.a, cap.b, best_centre - half, best_centre + half, on_axis, on_box);
    r.nearest_obstacle_point = on_box;
    Eigen::Vector3d away = on_axis - on_box;
    r.nearest_robot_point =
        away.norm() > 1e-12 ? Eigen::Vector3d(on_axis - cap.radius * away.normalized()) : on_axis;
    if (away.norm() < 1e-9) away = on_axis - ob.centroid;
    if (away.norm() > 1e-12) r.away = away.normalized();
    if (config_.closing_speed) {
      // Towards the body: along `away` (obstacle → robot).
      r.speed_m_s = ob.observations >= config_.min_observations_for_velocity
                        ? std::max(0.0, ob.velocity.dot(r.away))
                        : 0.0;
    }

    if (config_.model == RiskModel::kPaper) {
      r.risk = paperRisk(r.speed_m_s, r.distance_m, config_.gamma);
      r.reflexive = r.risk >= config_.threshold;  // Eq. 3
    } else {
      const double sp = protectiveSeparation(r.speed_m_s, robot_speed_m_s);
      r.risk = r.distance_m > 0.0 ? sp / r.distance_m : std::numeric_limits<double>::infinity();
      r.reflexive = r.risk >= 1.0;  // D ≤ S_p
    }
    if (r.distance_m < config_.guard_distance_m) {
      r.by_guard = !r.reflexive;
      r.reflexive = true;
    }
    const bool unmeasured = !velocityMeasured(ob, config_);
    // Only a cluster seen now: a lost track keeps its old voxels and first stamp while it ages
    // out, and would stay "new" for the tracker's max_track_age_s.
    if (!r.reflexive && unmeasured && ob.appeared && ob.seen_in_latest_update &&
        ob.voxels.size() >= config_.new_obstacle_min_voxels &&
        r.distance_m < config_.new_obstacle_guard_m &&
        ob.last_seen_s - ob.first_seen_s < config_.new_obstacle_window_s) {
      r.by_new_obstacle_guard = true;
      r.reflexive = true;
    }
    out.min_distance_m = std::min(out.min_distance_m, r.distance_m);
    out.max_risk = std::max(out.max_risk, r.risk);
    out.reflexive = out.reflexive || r.reflexive;
    // The worst: reflexive before not, then the higher risk, then the nearer.
    const double score = (r.reflexive ? 2.0 : 1.0) + std::atan(r.risk) / M_PI -
                         std::atan(r.distance_m) / (4.0 * M_PI);
    if (score > worst_score) {
      worst_score = score;
      out.worst = static_cast<int>(out.obstacles.size());
    }
    out.obstacles.push_back(r);
  }
  if (out.worst >= 0) {
    const ObstacleRisk& w = out.obstacles[static_cast<std::size_t>(out.worst)];
    out.escape_direction = w.away;
  }
  return out;
}

}  // namespace dangermap::planners
