// Rendering one frame of each simulated depth camera of the paper's rig in the default
// scene (obstacle mid-reach), on one thread and on all threads. Reports Mrays/s.

#include <benchmark/benchmark.h>
#include <tbb/info.h>
#include <tbb/task_arena.h>

#include <vector>

#include "dangermap/hw/sim/rig.hpp"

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

}  // namespace

BENCHMARK_MAIN();
