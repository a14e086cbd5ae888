// Rendering one frame of each simulated depth camera of the paper's rig in the default
// scene (obstacle mid-reach), on one thread and on all threads. Reports Mrays/s. Then the
// workcell: one frame per camera model with the UR5 posed from its joint state (posing and
// committing the scene included), and one controller cycle with the exact distance model.

#include <benchmark/benchmark.h>
#include <tbb/info.h>
#include <tbb/task_arena.h>

#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "dangermap/hw/sim/rig.hpp"
#include "dangermap/hw/sim/workcell.hpp"

namespace {

using dangermap::hw::sim::DefaultScene;
using dangermap::hw::sim::DepthCameraModel;
using dangermap::hw::sim::RigCamera;

/// Renders camera `index` of the paper rig; arg 1 = threads (0 = all), arg 2 = noise on.
void renderFrame(benchmark::State& state, int index) {
  DefaultScene world = dangermap::hw::sim::defaultScene();
  world.updateScene(4.0);
  const RigCamera camera = dangermap::hw::sim::paperRig(1)[index];
  DepthCameraModel model = camera.model;
  model.noise_enabled = state.range(1) != 0;
  const int threads =
      state.range(0) > 0 ? static_cast<int>(state.range(0)) : tbb::info::default_concurrency();
  tbb::task_arena arena(threads);
  dangermap::kernels::Frame frame;
  std::uint64_t k = 0;
  for (auto _ : state) {
    arena.execute([&] { model.renderDepth(world.scene, camera.T_base_cam, 0.0, k++, frame); });
    benchmark::DoNotOptimize(frame.points.z.data());
  }
  const double pixels = static_cast<double>(model.camera.width) * model.camera.height;
  state.counters["threads"] = threads;
  state.counters["Mrays/s"] =
      benchmark::Counter(pixels * 1e-6 * state.iterations(), benchmark::Counter::kIsRate);
  state.SetLabel(model.name);
}

void BM_RenderKinectV2(benchmark::State& state) { renderFrame(state, 0); }
void BM_RenderKinectV1(benchmark::State& state) { renderFrame(state, 2); }
void BM_RenderIntelF200(benchmark::State& state) { renderFrame(state, 3); }

/// Args {threads (0 = all), noise on}: one thread with and without noise, all threads.
void renderArgs(benchmark::internal::Benchmark* b) {
  b->ArgNames({"threads", "noise"})->Args({1, 1})->Args({1, 0})->Args({0, 1});
  b->Unit(benchmark::kMillisecond);
}
BENCHMARK(BM_RenderKinectV2)->Apply(renderArgs);
BENCHMARK(BM_RenderKinectV1)->Apply(renderArgs);
BENCHMARK(BM_RenderIntelF200)->Apply(renderArgs);

/// The whole rig for one simulated second (75 frames), all threads.
void BM_SimulatedRigOneSecond(benchmark::State& state) {
  std::vector<dangermap::kernels::Frame> frames;
  for (auto _ : state) {
    state.PauseTiming();
    auto rig = dangermap::hw::sim::SimulatedRig::paper(1);
    state.ResumeTiming();
    rig.framesUntil(1.0 - 1e-9, frames);
    benchmark::DoNotOptimize(frames.data());
  }
  state.counters["frames"] = static_cast<double>(frames.size());
}
BENCHMARK(BM_SimulatedRigOneSecond)->Unit(benchmark::kMillisecond);

// The repository's URDF: $DANGERMAP_SOURCE_DIR, else the source tree this file is in.
std::string urdfPath() {
  const char* dir = std::getenv("DANGERMAP_SOURCE_DIR");
  const std::filesystem::path root =
      dir ? std::filesystem::path(dir)
          : std::filesystem::path(__FILE__).parent_path().parent_path();
  return (root / "config" / "robots" / "ur5.urdf").string();
}

/// The paper workcell running the danger-map test's middle circle with the carried box and a
/// human reaching in, advanced 4 s into the run.
std::unique_ptr<dangermap::hw::sim::Workcell> busyWorkcell() {
  namespace sim = dangermap::hw::sim;
  sim::Scenario scenario;
  scenario.attached_boxes.emplace_back();
  scenario.attached_boxes.back().T_link_box.translation() = Eigen::Vector3d(0.0, 0.0, 0.06);
  sim::HumanArm human;
  human.waypoints = {{0.0, {1.15, 0.3, 0.35}}, {4.0, {0.6, 0.3, 0.3}}};
  scenario.humans.push_back(human);
  sim::StaticBox box;
  box.T_base_box.translation() = Eigen::Vector3d(0.6, -0.5, 0.05);
  scenario.static_boxes.push_back(box);
  sim::MotionSegment circle;
  circle.kind = sim::MotionKind::kCircle;
  circle.centre_base = {0.0, 0.0, 0.4};
  circle.radius_m = 0.32;
  circle.period_s = 14.69;
  circle.approach_s = 1.0;
  scenario.motion.segments.push_back(circle);
  auto cell = std::make_unique<sim::Workcell>(sim::paperWorkcell(urdfPath(), 1), scenario);
  cell->advanceTo(4.0);
  return cell;
}

/// One frame of workcell camera `index` on one thread: pose the robot, carried box and human
/// at the stamp, commit, render (noise on). Fixed cameras render as the Workcell does, with
/// a DepthRenderCache (static scene reused, only the moving solids traced); `full` renders
/// them without it.
void workcellFrame(benchmark::State& state, std::size_t index, bool full = false) {
  auto cell = busyWorkcell();
  const auto& camera = cell->cameras()[index];
  const bool cached = !full && camera.mount_link.empty();
  dangermap::hw::sim::DepthRenderCache cache;
  tbb::task_arena arena(1);
  dangermap::kernels::Frame frame;
  std::uint64_t k = 0;
  double t = 3.0;
  for (auto _ : state) {
    // A new stamp every frame (the scene is re-posed each time), within the joint history.
    t = t + 1e-3 < 4.0 ? t + 1e-3 : 3.0;
    arena.execute([&] {
      cell->poseSceneAt(t);
      if (cached) {
        camera.model.renderDepth(cell->scene(), cell->cameraPoseAt(index, t), t, k++, frame, cache);
      } else {
        camera.model.renderDepth(cell->scene(), cell->cameraPoseAt(index, t), t, k++, frame);
      }
    });
    benchmark::DoNotOptimize(frame.points.z.data());
  }
  state.SetLabel(camera.model.name + (cached                      ? " (cached static scene)"
                                      : camera.mount_link.empty() ? " (full trace)"
                                                                  : " (on the wrist)"));
}

void BM_WorkcellFrameKinectV2(benchmark::State& state) { workcellFrame(state, 0); }
void BM_WorkcellFrameKinectV1(benchmark::State& state) { workcellFrame(state, 2); }
void BM_WorkcellFrameIntelF200Wrist(benchmark::State& state) { workcellFrame(state, 3); }
void BM_WorkcellFrameKinectV2Full(benchmark::State& state) { workcellFrame(state, 0, true); }
void BM_WorkcellFrameKinectV1Full(benchmark::State& state) { workcellFrame(state, 2, true); }
BENCHMARK(BM_WorkcellFrameKinectV2)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_WorkcellFrameKinectV2Full)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_WorkcellFrameKinectV1Full)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_WorkcellFrameKinectV1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_WorkcellFrameIntelF200Wrist)->Unit(benchmark::kMillisecond);

/// One 2 ms controller cycle: the tracking law's speedj, the kinematic step with the exact
/// distance model (robot capsules vs box, forearm, hand and table), the joint history.
void BM_WorkcellControllerCycle(benchmark::State& state) {
  auto cell = busyWorkcell();
  for (auto _ : state) cell->advanceTo(cell->time() + 1e-3);
  state.counters["distance_m"] = cell->controller().status().last_distance_m;
}
BENCHMARK(BM_WorkcellControllerCycle)->Unit(benchmark::kMicrosecond);

/// The distance model alone.
void BM_WorkcellDistanceModel(benchmark::State& state) {
  auto cell = busyWorkcell();
  const dangermap::hw::Joint6 q = cell->controller().status().q;
  double t = cell->time();
  for (auto _ : state) {
    benchmark::DoNotOptimize(cell->distanceAt(q, t));
    t += 1e-6;
  }
}
BENCHMARK(BM_WorkcellDistanceModel)->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
