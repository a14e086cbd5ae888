#include "dangermap/hw/sim/danger_map_test.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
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

  engine::Integrator integ(config.integrator);
  planners::SelfFilter self_filter(wc.robot(), config.self_filter);
  integ.setRobotBody(self_filter.bodyFunction());

  DangerMapTestResult out;
  out.repetitions = scenario.motion.repetitions;
  out.resolution_m = config.integrator.map.resolution_m;
  std::unordered_map<VoxelKey, double, kernels::VoxelKeyHash> sum;
  std::vector<kernels::Frame> frames;
  double next_sample = config.sample_period_s;
  double next_path = 0.0;
  double joints_until = -1.0;
  constexpr double kJointStep = 0.002;  // joint states for the self-filter, 500 Hz
  double next_progress = 0.0;
  const auto addJointStates = [&](double until) {
    double t = std::max(joints_until + kJointStep, wc.historyStart());
    for (; t <= until + 1e-12; t += kJointStep) {
      const Joint6 q = wc.jointStateAt(t);
      self_filter.addJointState(t, Eigen::Map<const Eigen::VectorXd>(q.data(), 6));
      joints_until = t;
    }
  };

  for (double t = config.step_s; t < total + 0.5 * config.step_s; t += config.step_s) {
    const double t_step = std::min(t, total);
    const auto t0 = Clock::now();
    wc.advanceTo(t_step, frames);
    out.render_ms += msSince(t0);
    addJointStates(t_step);
    // The frames' stamps must be covered by joint states (the newest is held briefly).
    const auto t1 = Clock::now();
    if (!frames.empty()) {
      const auto stats = integ.integrateBatch(frames);
      out.frames += frames.size();
      for (const auto& s : stats) {
        if (s.status == engine::FrameStatus::kIntegrated) ++out.frames_integrated;
        out.points_self_filtered += s.self_filtered;
      }
    }
    out.integrate_ms += msSince(t1);
    while (next_sample <= t_step + 1e-9) {
      integ.map().forEachCosted([&](const VoxelKey& k, float c) { sum[k] += c; });
      ++out.samples;
      next_sample += config.sample_period_s;
    }
    while (next_path <= t_step + 1e-9) {
      const Joint6 q = wc.jointStateAt(std::max(next_path, wc.historyStart()));
      out.tool_path.push_back(
          wc.robot().toolPose(Eigen::Map<const Eigen::VectorXd>(q.data(), 6)).translation());
      next_path += 0.1;
    }
    if (progress && t_step >= next_progress) {
      progress(t_step, total);
      next_progress += std::max(1.0, total / 50.0);
    }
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
  out.rings.resize(3);
  for (int r = 0; r < 3; ++r) {
    out.rings[r].name = names[r];
    out.rings[r].radius_m = config.ring_radii_m[r];
  }
  const double res = out.resolution_m;
  for (const auto& [k, avg] : out.averaged) {
    const Eigen::Vector3d c = kernels::keyToPoint(k, res);
    if (c.z() <= config.min_z_m) continue;
    const double rho = (c.head<2>() - config.ring_centre_xy).norm();
    if (rho > config.ring_radii_m[2] + config.ring_half_width_m) continue;
    int ring = 0;
    for (int r = 1; r < 3; ++r) {
      if (std::abs(rho - config.ring_radii_m[r]) < std::abs(rho - config.ring_radii_m[ring])) {
        ring = r;
      }
    }
    RingSummary& rs = out.rings[ring];
    ++rs.voxels;
    rs.mean_cost += avg;
    rs.band_share[avg < 0.2f ? 0 : (avg < 0.5f ? 1 : 2)] += 1.0;
  }
  for (RingSummary& rs : out.rings) {
    if (rs.voxels == 0) continue;
    rs.mean_cost /= static_cast<double>(rs.voxels);
    for (double& b : rs.band_share) b /= static_cast<double>(rs.voxels);
  }
  out.wall_s = std::chrono::duration<double>(Clock::now() - t_wall).count();
  return out;
}

}  // namespace dangermap::hw::sim
