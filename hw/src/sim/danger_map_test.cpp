#include "dangermap/hw/sim/danger_map_test.hpp"

#include <tbb/task_group.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <unordered_map>

#include "dangermap/engine/integrator.hpp"
#include "dangermap/error.hpp"

namespace dangermap::hw::sim {

using kernels::VoxelKey;

namespace {

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

constexpr std::uint8_t kTransferBit = 1u << 3;  // the object moved outside the three circles

/// Whether the box (centre `c`, rotation `R`, half extents `h`) overlaps the axis-aligned
/// cube of half edge `vh` centred at `vc`: the separating-axis test over the 15 axes.
bool boxOverlapsCube(const Eigen::Matrix3d& R, const Eigen::Vector3d& c, const Eigen::Vector3d& h,
                     const Eigen::Vector3d& vc, double vh) {
  const Eigen::Vector3d d = vc - c;
  auto separated = [&](const Eigen::Vector3d& axis) {
    const double n = axis.squaredNorm();
    if (n < 1e-18) return false;  // parallel edges: covered by the face axes
    const double r_box = h.x() * std::abs(axis.dot(R.col(0))) +
                         h.y() * std::abs(axis.dot(R.col(1))) +
                         h.z() * std::abs(axis.dot(R.col(2)));
    const double r_cube = vh * axis.cwiseAbs().sum();
    return std::abs(axis.dot(d)) > r_box + r_cube;
  };
  for (int i = 0; i < 3; ++i) {
    if (separated(Eigen::Vector3d::Unit(i)) || separated(R.col(i))) return false;
  }
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) {
      if (separated(Eigen::Vector3d::Unit(i).cross(R.col(j)))) return false;
    }
  }
  return true;
}

/// Distance of `p` from the circle of `seg` (a kCircle segment).
double distanceFromCircle(const MotionSegment& seg, const Eigen::Vector3d& p) {
  const Eigen::Vector3d n = seg.normal_base.normalized();
  const Eigen::Vector3d d = p - seg.centre_base;
  const double along = d.dot(n);
  const double radial = (d - along * n).norm();
  return std::hypot(along, radial - seg.radius_m);
}

/// Which part of the script runs at `t_s`: 1 << ring for the circle of a ring while the tool
/// is within `tolerance_m` of that circle, the transfer bit for the approach moves, for a
/// tool still on its way to the circle (the arm lags its reference at the start, most of
/// all on the first circle, which starts from the rest pose), and anything else.
std::uint8_t phaseAt(const Workcell& wc, const std::vector<int>& ring_of_segment, double t_s,
                     double tolerance_m) {
  const auto& segments = wc.scenario().motion.segments;
  const auto& starts = wc.motion().segmentStarts();
  const auto it = std::upper_bound(starts.begin(), starts.end(), t_s);
  if (it == starts.begin()) return kTransferBit;
  const std::size_t executed = static_cast<std::size_t>(it - starts.begin()) - 1;
  const std::size_t i = executed % segments.size();
  const MotionSegment& seg = segments[i];
  if (ring_of_segment[i] < 0) return kTransferBit;
  const double circle_start = starts[executed] + seg.approach_s;
  const double circle_end = circle_start + seg.turns * seg.period_s;
  if (t_s < circle_start || t_s >= circle_end) return kTransferBit;
  const Joint6 q = wc.jointStateAt(t_s);
  const Eigen::Vector3d tool =
      wc.robot().toolPose(Eigen::Map<const Eigen::VectorXd>(q.data(), 6)).translation();
  if (distanceFromCircle(seg, tool) > tolerance_m) return kTransferBit;
  return static_cast<std::uint8_t>(1u << ring_of_segment[i]);
}

void addToSummary(RingSummary& rs, float avg) {
  ++rs.voxels;
  rs.mean_cost += avg;
  rs.band_share[avg < 0.2f ? 0 : (avg < 0.5f ? 1 : 2)] += 1.0;
}

void finishSummary(RingSummary& rs) {
  if (rs.voxels == 0) return;
  rs.mean_cost /= static_cast<double>(rs.voxels);
  for (double& b : rs.band_share) b /= static_cast<double>(rs.voxels);
}

}  // namespace

void DangerMapTestConfig::validate() const {
  integrator.validate();
  self_filter.validate();
  if (!(sample_period_s > 0.0) || !std::isfinite(sample_period_s)) {
    throw makeError("DangerMapTestConfig: sample_period_s must be > 0, got ", sample_period_s);
  }
  if (!(step_s > 0.0) || !std::isfinite(step_s)) {
    throw makeError("DangerMapTestConfig: step_s must be > 0, got ", step_s);
  }
  if (ring_radii_m.size() != 3 || !(ring_radii_m[0] > 0.0) ||
      !(ring_radii_m[0] < ring_radii_m[1] && ring_radii_m[1] < ring_radii_m[2])) {
    throw makeError("DangerMapTestConfig: ring_radii_m must be three ascending positive radii");
  }
  if (!(on_circle_tolerance_m > 0.0) || !std::isfinite(on_circle_tolerance_m)) {
    throw makeError("DangerMapTestConfig: on_circle_tolerance_m must be > 0, got ",
                    on_circle_tolerance_m);
  }
  if (!(ring_half_width_m > 0.0)) {
    throw makeError("DangerMapTestConfig: ring_half_width_m must be > 0, got ", ring_half_width_m);
  }
}

DangerMapTestResult runDangerMapTest(const WorkcellConfig& workcell_config, Scenario scenario,
                                     const DangerMapTestConfig& config, int repetitions,
                                     double max_seconds, const ProgressFn& progress) {
  config.validate();
  if (repetitions > 0) {
    scenario.motion.repetitions = repetitions;
    scenario.duration_s = 0.0;  // follow the script
  }
  const auto t_wall = Clock::now();
  Workcell wc(workcell_config, scenario);
  double total = wc.duration();
  if (max_seconds > 0.0) total = std::min(total, max_seconds);

  // The circles in order of radius are the inner, middle and outer paths.
  const auto& segments = wc.scenario().motion.segments;
  std::vector<int> ring_of_segment(segments.size(), -1);
  const bool swept = config.membership == RingMembership::kSweptFootprint;
  if (swept) {
    std::vector<std::size_t> circles;
    for (std::size_t i = 0; i < segments.size(); ++i) {
      if (segments[i].kind == MotionKind::kCircle) circles.push_back(i);
    }
    if (circles.size() != 3 || wc.scenario().attached_boxes.empty()) {
      throw makeError("runDangerMapTest: swept-footprint rings need an attached box and three ",
                      "circle segments; scenario '", wc.scenario().name, "' has ",
                      wc.scenario().attached_boxes.size(), " attached boxes and ", circles.size(),
                      " circles");
    }
    std::sort(circles.begin(), circles.end(), [&](std::size_t a, std::size_t b) {
      return segments[a].radius_m < segments[b].radius_m;
    });
    for (int r = 0; r < 3; ++r) ring_of_segment[circles[r]] = r;
  }
  std::unordered_map<VoxelKey, std::uint8_t, kernels::VoxelKeyHash> footprint;
  std::vector<std::array<Eigen::Vector3d, 8>> last_corners;
  bool lead_in_done = false;
  const double res_m = config.integrator.map.resolution_m;
  // Marks the voxels the attached boxes overlap at `t`, each box grown by the largest
  // distance a corner moved since the last step (so the sweep in between is covered).
  const auto markFootprint = [&](double t) {
    const std::uint8_t phase = phaseAt(wc, ring_of_segment, t, config.on_circle_tolerance_m);
    // The lead-in, from the rest pose until the tool first runs on a circle, happens once and
    // is not one of the test's motions: it is not marked (a voxel it crossed belongs to the
    // circles that sweep it later).
    if (!lead_in_done && phase != kTransferBit) lead_in_done = true;
    std::size_t b = 0;
    for (const ObstacleTruth& o : wc.groundTruthAt(t)) {
      if (!o.attached) continue;
      const Eigen::Matrix3d R = o.T_base_obstacle.linear();
      const Eigen::Vector3d c = o.T_base_obstacle.translation();
      std::array<Eigen::Vector3d, 8> corners;
      for (int k = 0; k < 8; ++k) {
        corners[k] =
            o.T_base_obstacle * (0.5 * Eigen::Vector3d((k & 1) ? o.size_m.x() : -o.size_m.x(),
                                                       (k & 2) ? o.size_m.y() : -o.size_m.y(),
                                                       (k & 4) ? o.size_m.z() : -o.size_m.z()));
      }
      double moved = 0.0;
      if (b < last_corners.size()) {
        for (int k = 0; k < 8; ++k)
          moved = std::max(moved, (corners[k] - last_corners[b][k]).norm());
      } else {
        last_corners.resize(b + 1);
      }
      last_corners[b] = corners;
      ++b;
      if (!lead_in_done) continue;
      const Eigen::Vector3d h = 0.5 * o.size_m + Eigen::Vector3d::Constant(moved);
      const Eigen::Vector3d reach = R.cwiseAbs() * h;
      const VoxelKey lo = kernels::pointToKey(c - reach, 1.0 / res_m);
      const VoxelKey hi = kernels::pointToKey(c + reach, 1.0 / res_m);
      for (auto x = lo.x; x <= hi.x; ++x) {
        for (auto y = lo.y; y <= hi.y; ++y) {
          for (auto z = lo.z; z <= hi.z; ++z) {
            const VoxelKey k{x, y, z};
            if (boxOverlapsCube(R, c, h, kernels::keyToPoint(k, res_m), 0.5 * res_m)) {
              footprint[k] |= phase;
            }
          }
        }
      }
    }
  };

  engine::Integrator integ(config.integrator);
  planners::SelfFilter self_filter(wc.robot(), config.self_filter);
  integ.setRobotBody(self_filter.bodyFunction());

  DangerMapTestResult out;
  out.repetitions = scenario.motion.repetitions;
  out.resolution_m = config.integrator.map.resolution_m;
  std::unordered_map<VoxelKey, double, kernels::VoxelKeyHash> sum;
  double next_sample = config.sample_period_s;
  double next_path = 0.0;
  double joints_until = -1.0;
  constexpr double kJointStep = 0.002;  // joint states for the self-filter, 500 Hz
  double next_progress = 0.0;

  // Two stages, pipelined: while the integrator takes step k's frames, another task
  // advances the workcell to step k + 1 and renders its frames (the workcell is touched by
  // that task only, the integrator and the self-filter by this thread only). The frames and
  // their order are the same as run one after the other, so is the map.
  struct Step {
    double t_s = 0.0;
    std::vector<kernels::Frame> frames;
    std::vector<std::pair<double, Joint6>> joints;  ///< for the self-filter, up to t_s
    double render_ms = 0.0;
  };
  const auto prepareStep = [&](Step& step) {
    const auto t0 = Clock::now();
    wc.advanceTo(step.t_s, step.frames);
    // The frames' stamps must be covered by joint states (the newest is held briefly).
    step.joints.clear();
    for (double t = std::max(joints_until + kJointStep, wc.historyStart()); t <= step.t_s + 1e-12;
         t += kJointStep) {
      step.joints.emplace_back(t, wc.jointStateAt(t));
    }
    if (swept) markFootprint(step.t_s);
    while (next_path <= step.t_s + 1e-9) {
      const Joint6 q = wc.jointStateAt(std::max(next_path, wc.historyStart()));
      out.tool_path.push_back(
          wc.robot().toolPose(Eigen::Map<const Eigen::VectorXd>(q.data(), 6)).translation());
      next_path += 0.1;
    }
    step.render_ms = msSince(t0);
  };
  std::vector<double> step_times;
  for (double t = config.step_s; t < total + 0.5 * config.step_s; t += config.step_s) {
    step_times.push_back(std::min(t, total));
  }
  std::array<Step, 2> steps;
  if (!step_times.empty()) {
    steps[0].t_s = step_times[0];
    prepareStep(steps[0]);
  }
  for (std::size_t i = 0; i < step_times.size(); ++i) {
    Step& now = steps[i % 2];
    for (const auto& [t, q] : now.joints) {
      self_filter.addJointState(t, Eigen::Map<const Eigen::VectorXd>(q.data(), 6));
      joints_until = t;
    }
    out.render_ms += now.render_ms;
    tbb::task_group next;
    if (i + 1 < step_times.size()) {
      steps[(i + 1) % 2].t_s = step_times[i + 1];
      next.run([&, i] { prepareStep(steps[(i + 1) % 2]); });
    }
    try {
      const auto t1 = Clock::now();
      // Frames without a valid pixel carry nothing the integrator could use.
      std::vector<const kernels::Frame*> offered;
      for (const kernels::Frame& f : now.frames) {
        const bool any = std::any_of(f.points.z.begin(), f.points.z.end(),
                                     [](float z) { return !std::isnan(z); });
        if (any) offered.push_back(&f);
      }
      out.frames += now.frames.size();
      out.frames_empty += now.frames.size() - offered.size();
      if (!offered.empty()) {
        const auto stats = integ.integrateBatch(offered);
        for (const auto& s : stats) {
          if (s.status == engine::FrameStatus::kIntegrated) ++out.frames_integrated;
          out.points_self_filtered += s.self_filtered;
        }
      }
      out.integrate_ms += msSince(t1);
      while (next_sample <= now.t_s + 1e-9) {
        integ.map().forEachCosted([&](const VoxelKey& k, float c) { sum[k] += c; });
        ++out.samples;
        next_sample += config.sample_period_s;
      }
      if (progress && now.t_s >= next_progress) {
        progress(now.t_s, total);
        next_progress += std::max(1.0, total / 50.0);
      }
    } catch (...) {
      next.wait();  // the task refers to this frame's state: let it finish first
      throw;
    }
    next.wait();
  }
  out.simulated_s = wc.time();
  if (progress) progress(out.simulated_s, total);

  // Averages and the rings.
  const double n = static_cast<double>(std::max<std::size_t>(out.samples, 1));
  for (const auto& [k, s] : sum) {
    const float avg = static_cast<float>(s / n);
    if (avg > 0.0f) out.averaged.emplace_back(k, avg);
  }
  std::sort(out.averaged.begin(), out.averaged.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  const char* names[3] = {"inner", "middle", "outer"};
  std::vector<RingSummary> by_footprint(3);
  out.rings_nearest_radius.resize(3);
  for (int r = 0; r < 3; ++r) {
    for (auto* rings : {&by_footprint, &out.rings_nearest_radius}) {
      (*rings)[r].name = names[r];
      (*rings)[r].radius_m = config.ring_radii_m[r];
    }
  }
  out.shared.name = "shared";
  out.off_path.name = "off_path";
  const double res = out.resolution_m;
  for (const auto& [k, avg] : out.averaged) {
    const Eigen::Vector3d c = kernels::keyToPoint(k, res);
    if (c.z() <= config.min_z_m) continue;
    if (swept) {
      const auto it = footprint.find(k);
      const std::uint8_t m = it == footprint.end() ? 0 : it->second;
      if (m == 1 || m == 2 || m == 4) {
        addToSummary(by_footprint[m == 1 ? 0 : (m == 2 ? 1 : 2)], avg);
      } else {
        addToSummary(m == 0 ? out.off_path : out.shared, avg);
      }
    }
    const double rho = (c.head<2>() - config.ring_centre_xy).norm();
    if (rho > config.ring_radii_m[2] + config.ring_half_width_m) continue;
    int ring = 0;
    for (int r = 1; r < 3; ++r) {
      if (std::abs(rho - config.ring_radii_m[r]) < std::abs(rho - config.ring_radii_m[ring])) {
        ring = r;
      }
    }
    addToSummary(out.rings_nearest_radius[ring], avg);
  }
  for (auto* rings : {&by_footprint, &out.rings_nearest_radius}) {
    for (RingSummary& rs : *rings) finishSummary(rs);
  }
  finishSummary(out.shared);
  finishSummary(out.off_path);
  out.rings = swept ? by_footprint : out.rings_nearest_radius;
  out.wall_s = std::chrono::duration<double>(Clock::now() - t_wall).count();
  return out;
}

}  // namespace dangermap::hw::sim
