// Micro-benchmarks of the robot model: forward kinematics of every link, the analytic IK,
// posing the collision capsules, and the self-filter kernel (AVX2 vs portable vs reference)
// on a 70k-point cloud around the UR5.

#include <benchmark/benchmark.h>

#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "dangermap/kernels/capsules.hpp"
#include "dangermap/planners/robot_model.hpp"

namespace {

using dangermap::kernels::Capsule;
using dangermap::kernels::PointsSoA;
using dangermap::planners::RobotModel;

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

void BM_ForwardKinematicsAllLinks(benchmark::State& state) {
  const RobotModel& m = ur5();
  const Eigen::VectorXd q = pose();
  std::vector<Eigen::Isometry3d> poses;
  for (auto _ : state) {
    m.forwardKinematics(q, poses);
    benchmark::DoNotOptimize(poses.data());
  }
}
BENCHMARK(BM_ForwardKinematicsAllLinks);

void BM_InverseKinematicsAllSolutions(benchmark::State& state) {
  const RobotModel& m = ur5();
  const Eigen::Isometry3d T = m.toolPose(pose());
  std::size_t n = 0;
  for (auto _ : state) {
    const auto solutions = m.inverseKinematics(T);
    n = solutions.size();
    benchmark::DoNotOptimize(solutions.data());
  }
  state.counters["solutions"] = static_cast<double>(n);
}
BENCHMARK(BM_InverseKinematicsAllSolutions);

void BM_PosedCapsules(benchmark::State& state) {
  const RobotModel& m = ur5();
  const auto poses = m.forwardKinematics(pose());
  std::vector<dangermap::kernels::CapsuleD> capsules;
  for (auto _ : state) {
    m.collisionCapsules(poses, 0.005, capsules);
    benchmark::DoNotOptimize(capsules.data());
  }
}
BENCHMARK(BM_PosedCapsules);

// 70k points: 30 % on (and just off) the robot's links, the rest in the 1.5 m crop sphere.
PointsSoA cloudAroundRobot(std::vector<Capsule>& capsules) {
  const RobotModel& m = ur5();
  capsules.clear();
  for (const auto& c : m.collisionCapsules(pose(), 0.005)) capsules.push_back(c.cast<float>());
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(-1.5f, 1.5f);
  std::uniform_real_distribution<float> t(0.0f, 1.0f);
  std::normal_distribution<float> off(0.0f, 0.01f);
  PointsSoA p;
  const std::size_t n = 70000;
  p.reserve(n);
  while (p.size() < n) {
    if (p.size() % 10 < 3) {
      const Capsule& c = capsules[p.size() % capsules.size()];
      const Eigen::Vector3f dir = Eigen::Vector3f(u(rng), u(rng), u(rng)).normalized();
      const Eigen::Vector3f q = c.a + t(rng) * (c.b - c.a) + (c.radius + off(rng)) * dir;
      p.push_back(q.x(), q.y(), q.z());
    } else {
      const Eigen::Vector3f q(u(rng), u(rng), u(rng) + 0.5f);
      if (q.norm() <= 1.5f) p.push_back(q.x(), q.y(), q.z());
    }
  }
  return p;
}

template <std::size_t (*Filter)(PointsSoA&, const Capsule*, std::size_t,
                                std::vector<std::uint32_t>*)>
void capsuleFilter(benchmark::State& state) {
  std::vector<Capsule> capsules;
  const PointsSoA input = cloudAroundRobot(capsules);
  PointsSoA work;
  std::size_t removed = 0;
  for (auto _ : state) {
    state.PauseTiming();
    work = input;
    state.ResumeTiming();
    removed = Filter(work, capsules.data(), capsules.size(), nullptr);
    benchmark::DoNotOptimize(work.x.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(input.size()));
  state.counters["removed"] = static_cast<double>(removed);
  state.counters["capsules"] = static_cast<double>(capsules.size());
}

void BM_CapsuleFilter(benchmark::State& state) {
  capsuleFilter<dangermap::kernels::removePointsInCapsules>(state);
}
BENCHMARK(BM_CapsuleFilter)->Unit(benchmark::kMicrosecond);

void BM_CapsuleFilterPortable(benchmark::State& state) {
  capsuleFilter<dangermap::kernels::detail::removePointsInCapsulesPortable>(state);
}
BENCHMARK(BM_CapsuleFilterPortable)->Unit(benchmark::kMicrosecond);

void BM_CapsuleFilterReference(benchmark::State& state) {
  capsuleFilter<dangermap::kernels::removePointsInCapsulesReference>(state);
}
BENCHMARK(BM_CapsuleFilterReference)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
