// Micro-benchmarks of the batched Eq. 1 decay kernel and of whole-frame integration.
#include <benchmark/benchmark.h>

#include <limits>
#include <random>

#include "dangermap/engine/integrator.hpp"
#include "dangermap/hw/sim/rig.hpp"
#include "dangermap/kernels/decay.hpp"

namespace {

using namespace dangermap;

// Eq. 1 over n random costs at the Kinect rate, by the given kernel.
template <std::size_t (*Decay)(float*, const float*, std::size_t, float, float) noexcept>
void decayBenchmark(benchmark::State& state) {
  const std::size_t n = static_cast<std::size_t>(state.range(0));
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> c(0.05f, 0.999f);
  std::vector<float> cost(n), dt(n, 1.0f / 15.0f), work(n);
  for (auto& v : cost) v = c(rng);
  for (auto _ : state) {
    work = cost;
    benchmark::DoNotOptimize(Decay(work.data(), dt.data(), n, 0.3f, 0.01f));
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(n));
}

void BM_DecayBatched(benchmark::State& state) { decayBenchmark<kernels::decayCosts>(state); }
BENCHMARK(BM_DecayBatched)->Arg(1000)->Arg(10000)->Arg(100000);

void BM_DecayScalarReference(benchmark::State& state) {
  decayBenchmark<kernels::decayCostsReference>(state);
}
BENCHMARK(BM_DecayScalarReference)->Arg(1000)->Arg(10000)->Arg(100000);

// One Kinect V2 frame of the simulated rig through the default pipeline, on one thread.
void BM_IntegrateKinectV2Default(benchmark::State& state) {
  auto rig = hw::sim::SimulatedRig::paper(1);
  std::vector<kernels::Frame> frames;
  rig.framesUntil(1.0, frames);
  std::vector<kernels::Frame> kv2;
  for (const auto& f : frames) {
    if (f.camera_id == 0) kv2.push_back(f);
  }
  engine::IntegratorConfig cfg;
  cfg.num_threads = 1;
  engine::Integrator integ(cfg);
  double stamp = 0.0;
  std::size_t i = 0;
  for (auto _ : state) {
    kernels::Frame f = kv2[i++ % kv2.size()];
    stamp += 1.0 / 15.0;
    f.stamp_s = stamp;
    benchmark::DoNotOptimize(integ.integrate(f));
  }
}
BENCHMARK(BM_IntegrateKinectV2Default)->Unit(benchmark::kMillisecond);

// The frames and settings of compare_mapping's discretized run: the Kinect V2 frames of the
// rig's first 4 s with the pixels beyond 1.5 m set to NaN, no downsampling or outlier removal,
// one ray per endpoint voxel, auto backend. As in compare_mapping, the map starts empty and
// takes the 61 frames in order; then it starts again (the rebuild is not timed), so that a
// long run profiles the same maps as the comparison does.
void BM_IntegrateKinectV2Comparison(benchmark::State& state) {
  auto rig = hw::sim::SimulatedRig::paper(1);
  std::vector<kernels::Frame> frames;
  rig.framesUntil(4.0, frames);
  std::vector<kernels::Frame> kv2;
  for (const auto& f : frames) {
    if (f.camera_id != 0) continue;
    kernels::Frame g = f;
    const Eigen::Isometry3f T = f.T_base_cam.cast<float>();
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (std::size_t i = 0; i < g.points.size(); ++i) {
      const Eigen::Vector3f p = T * g.points.point(i);
      if (!(p.squaredNorm() <= 1.5f * 1.5f)) g.points.x[i] = g.points.y[i] = g.points.z[i] = nan;
    }
    kv2.push_back(std::move(g));
  }
  engine::IntegratorConfig cfg;
  cfg.num_threads = static_cast<int>(state.range(0));
  cfg.preprocess.downsample = false;
  cfg.preprocess.outlier_stage = engine::OutlierStage::kOff;
  cfg.preprocess.cropped_points_clear_space = false;
  cfg.preprocess.flying_pixel_filter = false;  // as compare_mapping: both sides get every point
  auto integ = std::make_unique<engine::Integrator>(cfg);
  std::size_t i = 0;
  double pre_ms = 0.0, free_ms = 0.0, apply_ms = 0.0;
  for (auto _ : state) {
    if (i == kv2.size()) {
      state.PauseTiming();
      integ = std::make_unique<engine::Integrator>(cfg);
      i = 0;
      state.ResumeTiming();
    }
    const auto st = integ->integrate(kv2[i++]);
    pre_ms += st.preprocess_ms;
    free_ms += st.freespace_ms;
    apply_ms += st.apply_ms;
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["pre_ms"] = pre_ms / n;
  state.counters["free_ms"] = free_ms / n;
  state.counters["apply_ms"] = apply_ms / n;
}
// Argument: threads.
BENCHMARK(BM_IntegrateKinectV2Comparison)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond);
// One pass over the frames, so that instruction counts (valgrind --tool=callgrind) compare
// between builds.
BENCHMARK(BM_IntegrateKinectV2Comparison)
    ->Name("BM_IntegrateKinectV2Comparison/61frames")
    ->Arg(1)
    ->Iterations(61)
    ->Unit(benchmark::kMillisecond);

// The whole rig of compare_mapping's sustained-load run: every camera's frames in stamp order
// through the default pipeline, on one thread. One iteration is one frame; 150 frames are
// two seconds of the rig, for instruction counts that compare between builds.
void BM_IntegrateRigDefault(benchmark::State& state) {
  auto rig = hw::sim::SimulatedRig::paper(1);
  std::vector<kernels::Frame> frames;
  rig.framesUntil(2.0, frames);
  engine::IntegratorConfig cfg;
  cfg.num_threads = 1;
  engine::Integrator integ(cfg);
  std::size_t i = 0;
  for (auto _ : state) {
    if (i == frames.size()) {  // wrap: two seconds later, so that every frame is admitted
      state.PauseTiming();
      for (auto& g : frames) g.stamp_s += 2.0;
      state.ResumeTiming();
      i = 0;
    }
    benchmark::DoNotOptimize(integ.integrate(frames[i++]));
  }
}
BENCHMARK(BM_IntegrateRigDefault)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_IntegrateRigDefault)
    ->Name("BM_IntegrateRigDefault/150frames")
    ->Iterations(150)
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
