// The reflex check of one control cycle (forward kinematics, the posed capsules and the
// ReflexMonitor's assessment of every tracked obstacle) against N occupied-now voxels, and
// the tracker's update (clustering, association) that runs once per map.
//
// The voxels: 5 cm cubes of 4×4×4 voxels (64 each) at seeded random places within 1.2 m of
// the base and above the table, one of them 10 cm from the forearm, so that both the near
// and the far obstacles are assessed.

#include <benchmark/benchmark.h>

#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "dangermap/planners/obstacle_tracker.hpp"
#include "dangermap/planners/reflex_monitor.hpp"
#include "dangermap/planners/robot_model.hpp"

namespace {

using dangermap::kernels::VoxelKey;
using namespace dangermap::planners;

constexpr double kRes = 0.05;

const RobotModel& ur5() {
  static const RobotModel model = [] {
    const char* env = std::getenv("DANGERMAP_SOURCE_DIR");
    const std::string root = env != nullptr && *env != '\0' ? env : DANGERMAP_SOURCE_DIR;
    return RobotModel::fromFile(root + "/config/robots/ur5.urdf");
  }();
  return model;
}

Eigen::VectorXd pose() {
  Eigen::VectorXd q(6);
  q << 0.3, -1.1, 1.4, -0.7, 1.2, 2.1;
  return q;
}

std::vector<VoxelKey> clutter(std::size_t voxels, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> xy(-24, 20), z(1, 16);
  std::vector<VoxelKey> out;
  // One cube next to the forearm.
  const auto caps = ur5().collisionCapsules(pose());
  const Eigen::Vector3d near = caps[3].b + Eigen::Vector3d(0.0, 0.0, 0.1 + caps[3].radius);
  const VoxelKey n0{static_cast<int>(std::floor(near.x() / kRes)),
                    static_cast<int>(std::floor(near.y() / kRes)),
                    static_cast<int>(std::floor(near.z() / kRes))};
  while (out.size() < voxels) {
    const VoxelKey k0 = out.empty() ? n0 : VoxelKey{xy(rng), xy(rng), z(rng)};
    for (int dz = 0; dz < 4 && out.size() < voxels; ++dz)
      for (int dy = 0; dy < 4 && out.size() < voxels; ++dy)
        for (int dx = 0; dx < 4 && out.size() < voxels; ++dx)
          out.push_back({k0.x + dx, k0.y + dy, k0.z + dz});
  }
  return out;
}

// Two updates 1/30 s apart, the second moved by one voxel, so every track has a velocity.
ObstacleTracker trackerFor(std::size_t voxels) {
  ObstacleTrackerConfig cfg;
  ObstacleTracker tracker(cfg);
  auto keys = clutter(voxels, 7);
  tracker.update(keys, kRes, 0.0);
  for (auto& k : keys) k.x -= 1;
  tracker.update(keys, kRes, 1.0 / 30.0);
  return tracker;
}

void BM_ReflexCycle(benchmark::State& state) {
  const RobotModel& m = ur5();
  const ObstacleTracker tracker = trackerFor(static_cast<std::size_t>(state.range(0)));
  const ReflexMonitor monitor;
  const Eigen::VectorXd q = pose();
  std::vector<Eigen::Isometry3d> poses;
  std::vector<dangermap::kernels::CapsuleD> body;
  bool reflexive = false;
  for (auto _ : state) {
    m.forwardKinematics(q, poses);
    m.collisionCapsules(poses, 0.0, body);
    const ReflexAssessment a = monitor.assess(body, tracker.obstacles(), kRes);
    reflexive = reflexive || a.reflexive;
    benchmark::DoNotOptimize(a.min_distance_m);
  }
  state.counters["obstacles"] = static_cast<double>(tracker.obstacles().size());
  state.counters["reflexive"] = reflexive ? 1.0 : 0.0;
}
BENCHMARK(BM_ReflexCycle)->Arg(500)->Arg(5000)->Unit(benchmark::kMicrosecond);

void BM_TrackerUpdate(benchmark::State& state) {
  auto keys = clutter(static_cast<std::size_t>(state.range(0)), 7);
  ObstacleTracker tracker;
  double t = 0.0;
  for (auto _ : state) {
    tracker.update(keys, kRes, t);
    t += 1.0 / 30.0;
  }
  state.counters["obstacles"] = static_cast<double>(tracker.obstacles().size());
}
BENCHMARK(BM_TrackerUpdate)->Arg(500)->Arg(5000)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
