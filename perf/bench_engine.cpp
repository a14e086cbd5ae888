// Micro-benchmarks of the batched Eq. 1 decay kernel and of whole-frame integration.
#include <benchmark/benchmark.h>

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

}  // namespace

BENCHMARK_MAIN();
