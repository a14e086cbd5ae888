// Micro-benchmarks of the point-cloud kernels: transform + crop, voxel keys, voxel-grid
// downsampling, statistical outlier removal and the flying-pixel mask, on deterministic
// synthetic clouds.

#include <benchmark/benchmark.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "dangermap/kernels/flying_pixels.hpp"
#include "dangermap/kernels/outlier_removal.hpp"
#include "dangermap/kernels/simd.hpp"
#include "dangermap/kernels/transform_crop.hpp"
#include "dangermap/kernels/voxel_downsample.hpp"
#include "dangermap/kernels/workspace_cells.hpp"

namespace {

using dangermap::kernels::PointsSoA;

// A camera-frame cloud: noisy surfaces 0.5–2.5 m ahead, 5 % invalid pixels, 3 % scattered.
PointsSoA cameraCloud(std::size_t n, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::normal_distribution<float> noise(0.0f, 0.002f);
  PointsSoA p;
  p.reserve(n);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (std::size_t i = 0; i < n; ++i) {
    const float r = u(rng);
    if (r < 0.05f) {
      p.push_back(nan, nan, nan);
    } else if (r < 0.08f) {
      p.push_back(2.0f * u(rng) - 1.0f, 2.0f * u(rng) - 1.0f, 0.5f + 2.0f * u(rng));
    } else if (r < 0.6f) {  // a tilted plane
      const float a = 2.0f * u(rng) - 1.0f, b = 2.0f * u(rng) - 1.0f;
      p.push_back(a, b, 1.5f + 0.4f * a + 0.2f * b + noise(rng));
    } else {  // a sphere
      const float zc = 2.0f * u(rng) - 1.0f, phi = 6.2831853f * u(rng);
      const float s = std::sqrt(1.0f - zc * zc), rad = 0.3f + noise(rng);
      p.push_back(rad * s * std::cos(phi), rad * s * std::sin(phi), 1.2f + rad * zc);
    }
  }
  return p;
}

Eigen::Isometry3f cameraPose() {
  Eigen::Isometry3f T = Eigen::Isometry3f::Identity();
  T.linear() = Eigen::AngleAxisf(2.2f, Eigen::Vector3f(0.3f, 1.0f, -0.4f).normalized()).matrix();
  T.translation() = Eigen::Vector3f(1.2f, 0.3f, 0.9f);
  return T;
}

// The base-frame cloud the downsample and outlier removal see: the crop of a camera cloud.
PointsSoA croppedCloud(std::size_t n) {
  PointsSoA out;
  dangermap::kernels::CropParams params;
  params.radius_m = 3.0f;
  dangermap::kernels::transformCrop(cameraCloud(n, 7), cameraPose(), params, out);
  return out;
}

// Runs a benchmark body at a SIMD level (the benchmark's last argument: 0 portable, 1 AVX2,
// 2 AVX-512), skipping levels this CPU lacks, and restores the cap afterwards.
class SimdCap {
 public:
  SimdCap(benchmark::State& state, int arg_index)
      : cap_(static_cast<dangermap::kernels::SimdLevel>(state.range(arg_index))) {
    const auto level = static_cast<dangermap::kernels::SimdLevel>(state.range(arg_index));
    if (dangermap::kernels::simdLevel() != level) state.SkipWithError("not on this CPU");
    state.SetLabel(dangermap::kernels::toString(level));
  }

 private:
  dangermap::kernels::ScopedSimdCap cap_;
};

void BM_TransformCrop(benchmark::State& state) {
  const SimdCap simd(state, 2);
  const PointsSoA in = cameraCloud(static_cast<std::size_t>(state.range(0)), 1);
  const Eigen::Isometry3f T = cameraPose();
  dangermap::kernels::CropParams params;
  params.radius_m = 1.5f;
  params.center_base = Eigen::Vector3f(0.5f, 0.0f, 0.5f);
  params.use_box = state.range(1) != 0;
  PointsSoA out;
  std::vector<std::uint32_t> index;
  for (auto _ : state) {
    out.clear();
    index.clear();
    benchmark::DoNotOptimize(dangermap::kernels::transformCrop(in, T, params, out, &index));
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
// Arguments: points, box (0/1), SIMD level.
BENCHMARK(BM_TransformCrop)->ArgsProduct({{217088}, {0, 1}, {0, 1, 2}});

void BM_TransformCropReference(benchmark::State& state) {
  const PointsSoA in = cameraCloud(static_cast<std::size_t>(state.range(0)), 1);
  const Eigen::Isometry3f T = cameraPose();
  dangermap::kernels::CropParams params;
  params.center_base = Eigen::Vector3f(0.5f, 0.0f, 0.5f);
  PointsSoA out;
  std::vector<std::uint32_t> index;
  for (auto _ : state) {
    out.clear();
    index.clear();
    benchmark::DoNotOptimize(
        dangermap::kernels::transformCropReference(in, T, params, out, &index));
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
}
BENCHMARK(BM_TransformCropReference)->Arg(217088);

void BM_ComputeKeys(benchmark::State& state) {
  const SimdCap simd(state, 1);
  const PointsSoA in = croppedCloud(static_cast<std::size_t>(state.range(0)));
  std::vector<std::int32_t> kx, ky, kz;
  for (auto _ : state) {
    dangermap::kernels::computeKeys(in, 20.0, kx, ky, kz);
    benchmark::DoNotOptimize(kx.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(in.size()));
}
// Arguments: points, SIMD level.
BENCHMARK(BM_ComputeKeys)->ArgsProduct({{217088}, {0, 1, 2}});

// The integrator's first voxelisation pass: crop sphere and workspace cell of every point of
// a cropped cloud (a 3 m cube of 5 cm cells around the base).
void BM_WorkspaceCells(benchmark::State& state) {
  const SimdCap simd(state, 1);
  const PointsSoA in = croppedCloud(static_cast<std::size_t>(state.range(0)));
  dangermap::kernels::WorkspaceCellParams p;
  p.center[0] = 0.5f;
  p.center[2] = 0.5f;
  p.radius2 = 1.5f * 1.5f;
  p.inv_resolution = 20.0;
  for (int a = 0; a < 3; ++a) {
    p.lo[a] = a == 1 ? -30 : -20;
    p.n[a] = 60;
  }
  std::vector<std::uint32_t> cell(in.size());
  for (auto _ : state) {
    dangermap::kernels::workspaceCells(in.x.data(), in.y.data(), in.z.data(), in.size(), p,
                                       cell.data());
    benchmark::DoNotOptimize(cell.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(in.size()));
}
// Arguments: points, SIMD level.
BENCHMARK(BM_WorkspaceCells)->ArgsProduct({{217088}, {0, 1, 2}});

void BM_ComputeKeysReference(benchmark::State& state) {
  const PointsSoA in = croppedCloud(static_cast<std::size_t>(state.range(0)));
  std::vector<std::int32_t> kx, ky, kz;
  for (auto _ : state) {
    dangermap::kernels::computeKeysReference(in, 20.0, kx, ky, kz);
    benchmark::DoNotOptimize(kx.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(in.size()));
}
BENCHMARK(BM_ComputeKeysReference)->Arg(217088);

void BM_VoxelDownsample(benchmark::State& state) {
  const PointsSoA in = croppedCloud(static_cast<std::size_t>(state.range(0)));
  dangermap::kernels::VoxelDownsampleParams params;
  params.leaf_m = static_cast<float>(state.range(1)) * 1e-3f;
  PointsSoA out;
  for (auto _ : state) {
    dangermap::kernels::voxelDownsample(in, params, out);
    benchmark::DoNotOptimize(out.x.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(in.size()));
}
BENCHMARK(BM_VoxelDownsample)
    ->Args({217088, 50})
    ->Args({217088, 10})
    ->Args({217088, 2})
    ->Unit(benchmark::kMicrosecond);

void BM_StatisticalOutlierMask(benchmark::State& state) {
  const PointsSoA in = croppedCloud(static_cast<std::size_t>(state.range(0)));
  dangermap::kernels::OutlierRemovalParams params;
  params.mean_k = static_cast<int>(state.range(1));
  params.parallel = state.range(2) != 0;
  std::vector<std::uint8_t> keep;
  for (auto _ : state) {
    benchmark::DoNotOptimize(dangermap::kernels::statisticalOutlierMask(in, params, keep));
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(in.size()));
}
BENCHMARK(BM_StatisticalOutlierMask)
    ->Args({50000, 20, 0})
    ->Args({217088, 20, 0})
    ->Args({217088, 8, 0})
    ->Args({217088, 20, 1})
    ->Unit(benchmark::kMillisecond);

// A Kinect V2 sized organised frame (512 × 424, camera frame): a wall 3 m away, a box 1.2 m
// away over a third of the view, 2 mm depth noise, 5 % pixels without a return.
PointsSoA organisedFrame(int w, int h, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::normal_distribution<float> noise(0.0f, 0.002f);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  PointsSoA p;
  p.reserve(static_cast<std::size_t>(w) * h);
  for (int v = 0; v < h; ++v) {
    for (int c = 0; c < w; ++c) {
      if (u(rng) < 0.05f) {
        p.push_back(nan, nan, nan);
        continue;
      }
      const bool box = c > w / 3 && c < 2 * w / 3 && v > h / 4;
      const float z = (box ? 1.2f : 3.0f) + noise(rng);
      const float x = (c - 0.5f * w) / 365.0f * z, y = (v - 0.5f * h) / 365.0f * z;
      p.push_back(x, y, z);
    }
  }
  return p;
}

void BM_MarkFlyingPixels(benchmark::State& state) {
  const int w = 512, h = 424;
  const PointsSoA p = organisedFrame(w, h, 5);
  std::vector<std::uint8_t> mask;
  for (auto _ : state) {
    benchmark::DoNotOptimize(dangermap::kernels::markFlyingPixels(p, w, h, 0.04f, 0.02f, mask));
  }
  state.SetItemsProcessed(state.iterations() * w * h);
}
BENCHMARK(BM_MarkFlyingPixels);

void BM_MarkFlyingPixelsReference(benchmark::State& state) {
  const int w = 512, h = 424;
  const PointsSoA p = organisedFrame(w, h, 5);
  std::vector<std::uint8_t> mask;
  for (auto _ : state) {
    benchmark::DoNotOptimize(
        dangermap::kernels::markFlyingPixelsReference(p, w, h, 0.04f, 0.02f, mask));
  }
  state.SetItemsProcessed(state.iterations() * w * h);
}
BENCHMARK(BM_MarkFlyingPixelsReference);

}  // namespace

BENCHMARK_MAIN();
