// Ray kernels: the 3D-DDA (per step), exact voxel spans (per span), the Embree box BVH
// (build) and its multi-hit segment query (per segment). The time_per_* counters are
// seconds (so "4.2n" is 4.2 ns); markCrossed runs on all cores, so read its real time.

#include <benchmark/benchmark.h>

#include <Eigen/Core>
#include <cmath>
#include <random>
#include <set>
#include <vector>

#include "dangermap/kernels/embree_boxes.hpp"
#include "dangermap/kernels/ray_traversal.hpp"

namespace {

using dangermap::kernels::Grid;
using dangermap::kernels::Segment;
using dangermap::kernels::VoxelBoxScene;
using dangermap::kernels::VoxelKey;

constexpr double kResolution_m = 0.05;

// Sensor-like rays in image (row-major) order, as a depth camera delivers them: from a
// camera 1.8 m off the workspace through a 74° x 74° image to depths of 1-3 m.
std::vector<Segment> cameraSegments(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> depth_m(1.0f, 3.0f);
  const Eigen::Vector3f camera(0.1f, -1.8f, 0.6f);
  const std::size_t width = static_cast<std::size_t>(std::ceil(std::sqrt(double(n))));
  std::vector<Segment> segments(n);
  for (std::size_t i = 0; i < n; ++i) {
    const float u = (static_cast<float>(i % width) + 0.5f) / static_cast<float>(width);
    const float v = (static_cast<float>(i / width) + 0.5f) / static_cast<float>(width);
    const Eigen::Vector3f ray(1.5f * u - 0.75f, 1.0f, 0.75f - 1.5f * v);
    segments[i] = {camera, camera + depth_m(rng) * ray};
  }
  return segments;
}

// Costed voxels in clusters (object and body surfaces) in the 2 m cube.
std::vector<VoxelKey> clusteredKeys(std::size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> spread(0.0, 0.12);
  const Grid grid(kResolution_m);
  std::set<VoxelKey> keys;
  while (keys.size() < n) {
    const Eigen::Vector3d c(u(rng), u(rng), u(rng));
    for (int j = 0; j < 50 && keys.size() < n; ++j) {
      keys.insert(dangermap::kernels::pointToKey(
          c + Eigen::Vector3d(spread(rng), spread(rng), spread(rng)), grid.inv_resolution));
    }
  }
  return {keys.begin(), keys.end()};
}

template <bool kFast>
void BM_ForEachRayKey(benchmark::State& state) {
  const Grid grid(kResolution_m);
  const std::vector<Segment> rays = cameraSegments(4096, 1);
  std::size_t steps = 0;
  for (auto _ : state) {
    std::int64_t sum = 0;
    for (const Segment& r : rays) {
      const auto visit = [&](const VoxelKey& k) { sum += k.x + k.y + k.z; };
      steps += kFast ? dangermap::kernels::forEachRayKeyFast(r.origin, r.end, grid, visit)
                     : dangermap::kernels::forEachRayKey(r.origin, r.end, grid, visit);
    }
    benchmark::DoNotOptimize(sum);
  }
  state.counters["time_per_step"] = benchmark::Counter(
      static_cast<double>(steps), benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK_TEMPLATE(BM_ForEachRayKey, false)->Name("BM_ForEachRayKey/reference");
BENCHMARK_TEMPLATE(BM_ForEachRayKey, true)->Name("BM_ForEachRayKey/fast");

void BM_SegmentVoxelSpans(benchmark::State& state) {
  const Grid grid(kResolution_m);
  const std::vector<Segment> rays = cameraSegments(1024, 2);
  std::vector<dangermap::kernels::VoxelSpan> spans;
  std::size_t produced = 0;
  for (auto _ : state) {
    for (const Segment& r : rays) {
      spans.clear();
      dangermap::kernels::segmentVoxelSpans(r.origin.cast<double>(), r.end.cast<double>(), grid,
                                            spans);
      produced += spans.size();
    }
    benchmark::DoNotOptimize(spans.data());
  }
  state.counters["time_per_span"] = benchmark::Counter(
      static_cast<double>(produced), benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_SegmentVoxelSpans);

void BM_EmbreeBuild(benchmark::State& state) {
  const std::vector<VoxelKey> keys = clusteredKeys(static_cast<std::size_t>(state.range(0)), 3);
  VoxelBoxScene scene;
  for (auto _ : state) scene.build(keys, kResolution_m);
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()) * state.range(0));
}
BENCHMARK(BM_EmbreeBuild)->Arg(1000)->Arg(10000)->Unit(benchmark::kMillisecond)->UseRealTime();

// args: boxes, segments.
void BM_MarkCrossed(benchmark::State& state) {
  const std::vector<VoxelKey> keys = clusteredKeys(static_cast<std::size_t>(state.range(0)), 4);
  const std::vector<Segment> segments = cameraSegments(static_cast<std::size_t>(state.range(1)), 5);
  VoxelBoxScene scene;
  scene.build(keys, kResolution_m);
  std::vector<std::uint8_t> crossed;
  for (auto _ : state) {
    crossed.assign(keys.size(), 0);
    scene.markCrossed(segments, crossed);
    benchmark::DoNotOptimize(crossed.data());
  }
  state.counters["time_per_segment"] =
      benchmark::Counter(static_cast<double>(state.iterations()) * state.range(1),
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_MarkCrossed)
    ->Args({1000, 10000})
    ->Args({10000, 10000})
    ->Args({10000, 100000})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
