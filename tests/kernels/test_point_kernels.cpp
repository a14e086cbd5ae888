// Point-cloud kernels: fast paths against their scalar references and against PCL.

#include <gtest/gtest.h>
#include <pcl/filters/crop_box.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <set>
#include <vector>

#include "common/simd_levels.hpp"
#include "dangermap/error.hpp"
#include "dangermap/kernels/outlier_removal.hpp"
#include "dangermap/kernels/transform_crop.hpp"
#include "dangermap/kernels/voxel_downsample.hpp"

namespace dangermap::kernels {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
constexpr float kInf = std::numeric_limits<float>::infinity();

PointsSoA randomCloud(std::size_t n, float half_extent, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-half_extent, half_extent);
  PointsSoA p;
  for (std::size_t i = 0; i < n; ++i) p.push_back(u(rng), u(rng), u(rng));
  return p;
}

// Sprinkles NaN and ±inf into single coordinates of some points.
void addNonFinite(PointsSoA& p, std::size_t count, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<std::size_t> pick(0, p.size() - 1);
  const float bad[] = {kNaN, kInf, -kInf};
  for (std::size_t j = 0; j < count; ++j) {
    const std::size_t i = pick(rng);
    float* axis[] = {&p.x[i], &p.y[i], &p.z[i]};
    *axis[j % 3] = bad[(j / 3) % 3];
  }
}

// Noisy samples of two planes and a sphere plus uniformly scattered outliers: the kind of
// cloud statistical outlier removal is for.
PointsSoA noisySurfaces(std::size_t n, double outlier_fraction, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  std::normal_distribution<float> noise(0.0f, 0.002f);
  PointsSoA p;
  for (std::size_t i = 0; i < n; ++i) {
    if (u(rng) < outlier_fraction) {
      p.push_back(u(rng) * 1.2f - 0.6f, u(rng) * 1.2f - 0.6f, u(rng) * 1.2f - 0.1f);
      continue;
    }
    const float s = u(rng);
    if (s < 0.4f) {  // floor
      p.push_back(u(rng) - 0.5f, u(rng) - 0.5f, noise(rng));
    } else if (s < 0.7f) {  // wall
      p.push_back(u(rng) - 0.5f, 0.5f + noise(rng), u(rng));
    } else {  // sphere of radius 0.15 at (0.1, 0, 0.3)
      const float zc = 2.0f * u(rng) - 1.0f;
      const float phi = 6.2831853f * u(rng);
      const float rxy = std::sqrt(1.0f - zc * zc);
      const float r = 0.15f + noise(rng);
      p.push_back(0.1f + r * rxy * std::cos(phi), r * rxy * std::sin(phi), 0.3f + r * zc);
    }
  }
  return p;
}

pcl::PointCloud<pcl::PointXYZ>::Ptr toPcl(const PointsSoA& p) {
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  cloud->resize(p.size());
  bool dense = true;
  for (std::size_t i = 0; i < p.size(); ++i) {
    (*cloud)[i] = pcl::PointXYZ(p.x[i], p.y[i], p.z[i]);
    dense = dense && std::isfinite(p.x[i]) && std::isfinite(p.y[i]) && std::isfinite(p.z[i]);
  }
  cloud->width = static_cast<std::uint32_t>(p.size());
  cloud->height = 1;
  cloud->is_dense = dense;
  return cloud;
}

void expectSameCloud(const PointsSoA& a, const PointsSoA& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    // Bitwise: the fast paths promise identical output, not close output.
    ASSERT_EQ(std::memcmp(&a.x[i], &b.x[i], sizeof(float)), 0) << i;
    ASSERT_EQ(std::memcmp(&a.y[i], &b.y[i], sizeof(float)), 0) << i;
    ASSERT_EQ(std::memcmp(&a.z[i], &b.z[i], sizeof(float)), 0) << i;
  }
}

void expectSameStats(const CropStats& a, const CropStats& b) {
  EXPECT_EQ(a.input, b.input);
  EXPECT_EQ(a.non_finite, b.non_finite);
  EXPECT_EQ(a.out_of_range, b.out_of_range);
  EXPECT_EQ(a.masked, b.masked);
  EXPECT_EQ(a.cropped, b.cropped);
  EXPECT_EQ(a.kept, b.kept);
  EXPECT_EQ(a.input, a.non_finite + a.out_of_range + a.masked + a.cropped + a.kept);
}

// Runs both crop paths and checks they agree on everything.
CropStats cropBothWays(const PointsSoA& in, const Eigen::Isometry3f& T, const CropParams& params,
                       PointsSoA& out, std::vector<std::uint32_t>& index,
                       const std::uint8_t* drop = nullptr) {
  PointsSoA out_ref, out_portable;
  std::vector<std::uint32_t> index_ref, index_portable;
  const CropStats fast = transformCrop(in, T, params, out, &index, drop);
  const CropStats ref = transformCropReference(in, T, params, out_ref, &index_ref, drop);
  // Every SIMD path this CPU has (the call above took the widest).
  for (const SimdLevel level : test::simdLevelsOnThisCpu()) {
    const test::ScopedSimdCap cap(level);
    PointsSoA out_level;
    std::vector<std::uint32_t> index_level;
    const CropStats at_level = transformCrop(in, T, params, out_level, &index_level, drop);
    SCOPED_TRACE(toString(level));
    expectSameStats(at_level, ref);
    expectSameCloud(out_level, out_ref);
    EXPECT_EQ(index_level, index_ref);
  }
  const CropStats portable =
      detail::transformCropPortable(in, T, params, out_portable, &index_portable, drop);
  expectSameStats(fast, ref);
  expectSameStats(portable, ref);
  expectSameCloud(out, out_ref);
  expectSameCloud(out_portable, out_ref);
  EXPECT_EQ(index, index_ref);
  EXPECT_EQ(index_portable, index_ref);
  EXPECT_EQ(fast.kept, out.size());
  return fast;
}

Eigen::Isometry3f somePose(float angle, const Eigen::Vector3f& axis, const Eigen::Vector3f& t) {
  Eigen::Isometry3f T = Eigen::Isometry3f::Identity();
  T.linear() = Eigen::AngleAxisf(angle, axis.normalized()).toRotationMatrix();
  T.translation() = t;
  return T;
}

// ------------------------------------------------------------------------------------------
// transformCrop

TEST(TransformCropTest, RunsOfInvalidPixelsMatchReference) {
  // Depth images hold invalid pixels in runs; the SIMD path skips blocks of eight at once.
  // Runs of every length from 1 to 40 at every phase against the block boundaries.
  PointsSoA in = randomCloud(4000, 2.0f, 9);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  std::size_t i = 3, len = 1;
  while (i < in.size()) {
    for (std::size_t j = i; j < std::min(in.size(), i + len); ++j) {
      in.x[j] = j % 5 == 0 ? inf : nan;  // some runs mix NaN and inf (and one valid axis)
      if (j % 7 != 0) in.z[j] = nan;
    }
    i += len + len % 9 + 1;
    len = len % 40 + 1;
  }
  for (const float radius : {0.0f, 1.5f}) {
    CropParams params;
    params.radius_m = radius;
    PointsSoA out;
    std::vector<std::uint32_t> index;
    const CropStats s = cropBothWays(in, somePose(0.4f, {0.0f, 1.0f, 1.0f}, {0.2f, 0.1f, 0.5f}),
                                     params, out, index);
    EXPECT_GT(s.non_finite, 1000u);
    EXPECT_GT(s.kept, 100u);
  }
}

TEST(TransformCropTest, RandomCloudsMatchReference) {
  const Eigen::Isometry3f poses[] = {
      Eigen::Isometry3f::Identity(),
      somePose(0.7f, {1.0f, 2.0f, -0.5f}, {0.3f, -0.2f, 0.9f}),
      somePose(-2.1f, {0.0f, 0.0f, 1.0f}, {-1.0f, 0.5f, 0.1f}),
  };
  for (std::uint32_t seed = 1; seed <= 6; ++seed) {
    // Sizes that are not multiples of the SIMD width or the block size.
    PointsSoA in = randomCloud(1000 * seed + seed * 7, 2.5f, seed);
    addNonFinite(in, 50 * seed, seed + 100);
    for (const Eigen::Isometry3f& T : poses) {
      CropParams params;
      params.center_base = Eigen::Vector3f(0.1f, -0.2f, 0.3f);
      params.radius_m = 1.5f;
      params.min_range_m = seed % 2 == 0 ? 0.3f : 0.0f;
      params.max_range_m = seed % 3 == 0 ? 3.0f : 1e9f;
      params.use_box = seed % 2 == 1;
      params.box_min = Eigen::Vector3f(-1.0f, -1.2f, -0.5f);
      params.box_max = Eigen::Vector3f(1.0f, 0.8f, 1.4f);
      PointsSoA out;
      std::vector<std::uint32_t> index;
      const CropStats s = cropBothWays(in, T, params, out, index);
      EXPECT_GT(s.kept, 0u);
      EXPECT_GT(s.cropped, 0u);
      EXPECT_GT(s.non_finite, 0u);
      if (params.min_range_m > 0.0f || params.max_range_m < 1e3f) {
        EXPECT_GT(s.out_of_range, 0u);
      }

      params.radius_m = 0.0f;  // sphere off, box only (or nothing)
      out.clear();
      index.clear();
      cropBothWays(in, T, params, out, index);
    }
  }
}

// The drop mask: a masked point that passes the finite and range checks is counted as
// masked, never kept; the others are classified as without the mask.
TEST(TransformCropTest, DropMaskRemovesMarkedPointsOnEveryPath) {
  PointsSoA in = randomCloud(10007, 2.5f, 21);
  addNonFinite(in, 200, 23);
  const Eigen::Isometry3f T = somePose(0.3f, {1.0f, 0.2f, 0.1f}, {0.1f, -0.2f, 0.4f});
  CropParams params;
  params.radius_m = 1.5f;
  params.max_range_m = 3.5f;
  std::mt19937 rng(5);
  std::vector<std::uint8_t> drop(in.size(), 0);
  // Runs of marks and single marks, with byte values other than 1.
  for (std::size_t i = 0; i < drop.size(); ++i) {
    if (rng() % 7 == 0) drop[i] = static_cast<std::uint8_t>(1 + rng() % 255);
  }
  std::fill(drop.begin() + 3000, drop.begin() + 3100, std::uint8_t{1});
  PointsSoA out;
  std::vector<std::uint32_t> index;
  const CropStats s = cropBothWays(in, T, params, out, index, drop.data());
  EXPECT_GT(s.masked, 1000u);
  for (const std::uint32_t i : index) EXPECT_EQ(drop[i], 0) << i;
  // Without the mask, the kept points are those of the masked run plus the masked ones.
  PointsSoA all_out;
  std::vector<std::uint32_t> all_index;
  const CropStats unmasked = cropBothWays(in, T, params, all_out, all_index);
  EXPECT_EQ(unmasked.non_finite, s.non_finite);
  EXPECT_EQ(unmasked.out_of_range, s.out_of_range);
  std::vector<std::uint32_t> expected;
  for (const std::uint32_t i : all_index) {
    if (drop[i] == 0) expected.push_back(i);
  }
  EXPECT_EQ(index, expected);
  // The finite, in-range points are the same; the mask only moves some of them to `masked`.
  EXPECT_EQ(s.masked + s.cropped + s.kept, unmasked.cropped + unmasked.kept);
  EXPECT_LT(s.cropped, unmasked.cropped);
  // Ranges take the mask counted from the start of the input.
  PointsSoA part;
  std::vector<std::uint32_t> part_index;
  const CropStats tail =
      transformCropRange(in, 2990, in.size(), T, params, part, &part_index, drop.data());
  std::vector<std::uint32_t> tail_expected;
  for (const std::uint32_t i : index) {
    if (i >= 2990) tail_expected.push_back(i);
  }
  EXPECT_EQ(part_index, tail_expected);
  EXPECT_GT(tail.masked, 100u);
}

TEST(TransformCropTest, RangesConcatenateToTheWholeFrame) {
  PointsSoA in = randomCloud(20011, 2.5f, 9);
  addNonFinite(in, 300, 19);
  const Eigen::Isometry3f T = somePose(0.4f, {0.3f, 1.0f, 0.2f}, {0.2f, 0.1f, -0.3f});
  CropParams params;
  params.radius_m = 1.5f;
  PointsSoA whole;
  std::vector<std::uint32_t> whole_index;
  const CropStats all = transformCropReference(in, T, params, whole, &whole_index);
  for (const std::size_t step :
       {std::size_t{1}, std::size_t{7}, std::size_t{4096}, std::size_t{5000}, std::size_t{30000}}) {
    PointsSoA joined;
    std::vector<std::uint32_t> joined_index;
    CropStats sum;
    for (std::size_t b = 0; b < in.size(); b += step) {
      PointsSoA part;  // each range into its own output, as threads would
      std::vector<std::uint32_t> part_index;
      const CropStats st = transformCropRange(in, b, b + step, T, params, part, &part_index);
      EXPECT_EQ(st.input, std::min(step, in.size() - b));
      sum.input += st.input;
      sum.non_finite += st.non_finite;
      sum.out_of_range += st.out_of_range;
      sum.cropped += st.cropped;
      sum.kept += st.kept;
      joined.x.insert(joined.x.end(), part.x.begin(), part.x.end());
      joined.y.insert(joined.y.end(), part.y.begin(), part.y.end());
      joined.z.insert(joined.z.end(), part.z.begin(), part.z.end());
      joined_index.insert(joined_index.end(), part_index.begin(), part_index.end());
    }
    expectSameStats(sum, all);
    expectSameCloud(joined, whole);
    EXPECT_EQ(joined_index, whole_index) << "step " << step;
  }
  PointsSoA none;
  EXPECT_EQ(transformCropRange(in, in.size() + 5, in.size() + 9, T, params, none).input, 0u);
  EXPECT_TRUE(none.empty());
}

TEST(TransformCropTest, NonFiniteCountedBeforeRangeAndCrop) {
  PointsSoA in;
  in.push_back(kNaN, 0.0f, 0.0f);
  in.push_back(0.0f, kInf, 0.0f);
  in.push_back(0.0f, 0.0f, -kInf);
  in.push_back(100.0f, 0.0f, 0.0f);  // out of range
  in.push_back(0.0f, 0.0f, 1.2f);    // in range, outside the sphere
  in.push_back(0.0f, 0.0f, 0.5f);    // kept
  CropParams params;
  params.radius_m = 1.0f;
  params.max_range_m = 10.0f;
  PointsSoA out;
  std::vector<std::uint32_t> index;
  const CropStats s = cropBothWays(in, Eigen::Isometry3f::Identity(), params, out, index);
  EXPECT_EQ(s.non_finite, 3u);
  EXPECT_EQ(s.out_of_range, 1u);
  EXPECT_EQ(s.cropped, 1u);
  EXPECT_EQ(s.kept, 1u);
  EXPECT_EQ(index, std::vector<std::uint32_t>{5});
}

TEST(TransformCropTest, BoundaryPointsAreInclusive) {
  // Points exactly on the sphere and on the box faces are kept; the next float out is not.
  // Repeated so that both the SIMD body and the scalar tail see them.
  PointsSoA in;
  std::vector<bool> expect_kept;
  const float out1 = std::nextafter(1.0f, 2.0f);
  for (int rep = 0; rep < 5; ++rep) {
    for (const float s : {1.0f, -1.0f}) {
      in.push_back(s, 0.0f, 0.0f);
      expect_kept.push_back(true);
      in.push_back(0.0f, s, 0.0f);
      expect_kept.push_back(true);
      in.push_back(0.0f, 0.0f, s * 0.75f);  // on the box face z = ±0.75
      expect_kept.push_back(true);
      in.push_back(s * out1, 0.0f, 0.0f);
      expect_kept.push_back(false);
      in.push_back(0.0f, 0.0f, s * std::nextafter(0.75f, 1.0f));
      expect_kept.push_back(false);
    }
    in.push_back(0.6f, 0.8f, 0.0f);  // |p| rounds to exactly 1 in float
    expect_kept.push_back(true);
  }
  CropParams params;
  params.radius_m = 1.0f;
  params.use_box = true;
  params.box_min = Eigen::Vector3f(-1.0f, -1.0f, -0.75f);
  params.box_max = Eigen::Vector3f(1.0f, 1.0f, 0.75f);
  PointsSoA out;
  std::vector<std::uint32_t> index;
  cropBothWays(in, Eigen::Isometry3f::Identity(), params, out, index);
  std::vector<bool> kept(in.size(), false);
  for (const std::uint32_t i : index) kept[i] = true;
  for (std::size_t i = 0; i < in.size(); ++i) {
    // (0.6, 0.8, 0) is decided by float rounding; only the agreement above matters there.
    if (i % 11 == 10) continue;
    EXPECT_EQ(kept[i], expect_kept[i]) << "point " << i;
  }

  // Range bounds are inclusive too.
  PointsSoA ranged;
  ranged.push_back(0.0f, 0.0f, 0.5f);
  ranged.push_back(0.0f, 0.0f, 2.0f);
  ranged.push_back(0.0f, 0.0f, std::nextafter(0.5f, 0.0f));
  ranged.push_back(0.0f, 0.0f, std::nextafter(2.0f, 3.0f));
  CropParams range_params;
  range_params.radius_m = 0.0f;
  range_params.min_range_m = 0.5f;
  range_params.max_range_m = 2.0f;
  out.clear();
  index.clear();
  const CropStats s = cropBothWays(ranged, Eigen::Isometry3f::Identity(), range_params, out, index);
  EXPECT_EQ(s.out_of_range, 2u);
  EXPECT_EQ(index, (std::vector<std::uint32_t>{0, 1}));
}

TEST(TransformCropTest, EmptyAndAllDroppedInput) {
  PointsSoA empty;
  PointsSoA out;
  std::vector<std::uint32_t> index;
  const CropStats s = cropBothWays(empty, Eigen::Isometry3f::Identity(), CropParams{}, out, index);
  EXPECT_EQ(s.input, 0u);
  EXPECT_TRUE(out.empty());

  PointsSoA nan_cloud;
  for (int i = 0; i < 37; ++i) nan_cloud.push_back(kNaN, kNaN, kNaN);
  const CropStats all_nan =
      cropBothWays(nan_cloud, Eigen::Isometry3f::Identity(), CropParams{}, out, index);
  EXPECT_EQ(all_nan.non_finite, 37u);
  EXPECT_TRUE(out.empty());
  EXPECT_TRUE(index.empty());

  const PointsSoA far = randomCloud(1001, 1.0f, 3);
  const Eigen::Isometry3f T = somePose(0.3f, {1.0f, 0.0f, 0.0f}, {10.0f, 0.0f, 0.0f});
  const CropStats all_cropped = cropBothWays(far, T, CropParams{}, out, index);
  EXPECT_EQ(all_cropped.cropped, 1001u);
  EXPECT_TRUE(out.empty());
}

TEST(TransformCropTest, KeptIndexPointsAtTheTransformedInput) {
  const PointsSoA in = randomCloud(3001, 2.0f, 11);
  const Eigen::Isometry3f T = somePose(1.1f, {0.2f, -1.0f, 0.4f}, {0.1f, 0.2f, 0.3f});
  PointsSoA out;
  out.push_back(7.0f, 8.0f, 9.0f);  // existing content is appended to, not replaced
  std::vector<std::uint32_t> index{42};
  const CropStats s = transformCrop(in, T, CropParams{}, out, &index);
  ASSERT_EQ(out.size(), s.kept + 1);
  ASSERT_EQ(index.size(), s.kept + 1);
  EXPECT_EQ(out.x[0], 7.0f);
  EXPECT_EQ(index[0], 42u);
  for (std::size_t j = 1; j < out.size(); ++j) {
    const Eigen::Vector3f expected = T * in.point(index[j]);
    EXPECT_NEAR(out.x[j], expected.x(), 1e-5f);
    EXPECT_NEAR(out.y[j], expected.y(), 1e-5f);
    EXPECT_NEAR(out.z[j], expected.z(), 1e-5f);
    EXPECT_LE(expected.norm(), 1.5f + 1e-5f);
    if (j > 1) {
      EXPECT_LT(index[j - 1], index[j]);
    }
  }
  // Without kept_index the points are the same.
  PointsSoA out2;
  transformCrop(in, T, CropParams{}, out2);
  EXPECT_EQ(out2.size(), s.kept);
}

TEST(TransformCropTest, BoxMatchesPclCropBox) {
  PointsSoA in = randomCloud(20011, 2.0f, 5);
  addNonFinite(in, 100, 6);
  const Eigen::Isometry3f T = somePose(0.9f, {1.0f, 1.0f, 0.0f}, {0.2f, -0.1f, 0.4f});
  CropParams params;
  params.radius_m = 0.0f;
  params.use_box = true;
  params.box_min = Eigen::Vector3f(-0.7f, -1.0f, -0.2f);
  params.box_max = Eigen::Vector3f(0.9f, 0.5f, 1.1f);
  PointsSoA out;
  std::vector<std::uint32_t> index;
  cropBothWays(in, T, params, out, index);

  pcl::CropBox<pcl::PointXYZ> box;
  box.setInputCloud(toPcl(in));
  box.setTransform(Eigen::Affine3f(T.matrix()));
  box.setMin(Eigen::Vector4f(params.box_min.x(), params.box_min.y(), params.box_min.z(), 1.0f));
  box.setMax(Eigen::Vector4f(params.box_max.x(), params.box_max.y(), params.box_max.z(), 1.0f));
  pcl::Indices pcl_kept;
  box.filter(pcl_kept);
  ASSERT_EQ(pcl_kept.size(), index.size());
  for (std::size_t i = 0; i < index.size(); ++i) {
    EXPECT_EQ(static_cast<std::uint32_t>(pcl_kept[i]), index[i]);
  }
}

// ------------------------------------------------------------------------------------------
// computeKeys

void expectSameKeys(const PointsSoA& p, double inv) {
  std::vector<std::int32_t> kx, ky, kz, rx, ry, rz, px, py, pz;
  computeKeys(p, inv, kx, ky, kz);
  computeKeysReference(p, inv, rx, ry, rz);
  detail::computeKeysPortable(p, inv, px, py, pz);
  for (const SimdLevel level : test::simdLevelsOnThisCpu()) {
    const test::ScopedSimdCap cap(level);
    std::vector<std::int32_t> lx, ly, lz;
    computeKeys(p, inv, lx, ly, lz);
    SCOPED_TRACE(toString(level));
    EXPECT_EQ(lx, rx);
    EXPECT_EQ(ly, ry);
    EXPECT_EQ(lz, rz);
  }
  ASSERT_EQ(kx.size(), p.size());
  EXPECT_EQ(kx, rx);
  EXPECT_EQ(ky, ry);
  EXPECT_EQ(kz, rz);
  EXPECT_EQ(px, rx);
  EXPECT_EQ(py, ry);
  EXPECT_EQ(pz, rz);
}

TEST(ComputeKeysTest, MatchesReferenceOnRandomPoints) {
  for (std::uint32_t seed = 1; seed <= 4; ++seed) {
    const PointsSoA p = randomCloud(4099 + seed, 10.0f, seed);  // negative coordinates too
    expectSameKeys(p, 20.0);
    expectSameKeys(p, 1.0 / 0.03);
    std::vector<std::int32_t> kx, ky, kz;
    computeKeys(p, 20.0, kx, ky, kz);
    for (std::size_t i = 0; i < p.size(); ++i) {
      ASSERT_EQ(kx[i], coordToIndex(p.x[i], 20.0));
      ASSERT_EQ(kz[i], coordToIndex(p.z[i], 20.0));
    }
  }
}

TEST(ComputeKeysTest, ExactMultiplesOfTheResolution) {
  PointsSoA p;
  for (int i = -200; i <= 200; ++i) {
    const float c = static_cast<float>(i) * 0.05f;
    p.push_back(c, static_cast<float>(static_cast<double>(i) * 0.05),
                static_cast<float>(i) / 20.0f);
    p.push_back(std::nextafter(c, -1e9f), std::nextafter(c, 1e9f), -0.0f);
  }
  expectSameKeys(p, 20.0);
  expectSameKeys(p, 1.0 / 0.05);
  PointsSoA exact;  // binary-exact resolutions: keys are exactly i
  for (int i = -64; i <= 64; ++i) exact.push_back(i * 0.25f, i * 0.125f, i * 0.5f);
  std::vector<std::int32_t> kx, ky, kz;
  computeKeys(exact, 4.0, kx, ky, kz);
  for (int i = -64; i <= 64; ++i) {
    EXPECT_EQ(kx[i + 64], i);
    EXPECT_EQ(ky[i + 64], static_cast<std::int32_t>(std::floor(i * 0.5)));
    EXPECT_EQ(kz[i + 64], 2 * i);
  }
}

TEST(ComputeKeysTest, NonFiniteAndHugeValuesAreDefined) {
  PointsSoA p;
  p.push_back(kNaN, kInf, -kInf);
  p.push_back(1e30f, -1e30f, 0.0f);
  p.push_back(1.0f, 2.0f, 3.0f);
  expectSameKeys(p, 20.0);
  std::vector<std::int32_t> kx, ky, kz;
  computeKeys(p, 20.0, kx, ky, kz);
  EXPECT_EQ(kx[0], std::numeric_limits<std::int32_t>::min());
  EXPECT_EQ(kx[1], std::numeric_limits<std::int32_t>::min());
  EXPECT_EQ(kx[2], 20);
  PointsSoA empty;
  computeKeys(empty, 20.0, kx, ky, kz);
  EXPECT_TRUE(kx.empty());
}

// ------------------------------------------------------------------------------------------
// voxelDownsample

PointsSoA pclVoxelGrid(const PointsSoA& in, float leaf, unsigned min_points) {
  pcl::VoxelGrid<pcl::PointXYZ> grid;
  grid.setInputCloud(toPcl(in));
  grid.setLeafSize(leaf, leaf, leaf);
  grid.setMinimumPointsNumberPerVoxel(min_points);
  pcl::PointCloud<pcl::PointXYZ> out;
  grid.filter(out);
  PointsSoA result;
  for (const auto& p : out) result.push_back(p.x, p.y, p.z);
  return result;
}

void expectMatchesPcl(const PointsSoA& in, float leaf, unsigned min_points) {
  VoxelDownsampleParams params;
  params.leaf_m = leaf;
  params.min_points_per_voxel = min_points;
  PointsSoA ours;
  voxelDownsample(in, params, ours);
  const PointsSoA pcl_out = pclVoxelGrid(in, leaf, min_points);
  ASSERT_EQ(ours.size(), pcl_out.size()) << "leaf " << leaf << " min " << min_points;
  // Both are ordered by linear leaf index, so entry i is the same leaf in both.
  for (std::size_t i = 0; i < ours.size(); ++i) {
    ASSERT_NEAR(ours.x[i], pcl_out.x[i], 1e-5f) << i;
    ASSERT_NEAR(ours.y[i], pcl_out.y[i], 1e-5f) << i;
    ASSERT_NEAR(ours.z[i], pcl_out.z[i], 1e-5f) << i;
  }
  PointsSoA ref, portable;
  voxelDownsampleReference(in, params, ref);
  expectSameCloud(ours, ref);
  detail::voxelDownsamplePortable(in, params, portable);
  expectSameCloud(portable, ref);
}

TEST(VoxelDownsampleTest, MatchesPclVoxelGrid) {
  for (std::uint32_t seed = 1; seed <= 3; ++seed) {
    PointsSoA in = noisySurfaces(30000, 0.03, seed);
    const PointsSoA shifted = randomCloud(5000, 3.0f, seed + 10);  // negative coordinates
    for (std::size_t i = 0; i < shifted.size(); ++i) {
      in.push_back(shifted.x[i], shifted.y[i], shifted.z[i]);
    }
    for (const float leaf : {0.05f, 0.02f, 0.13f}) {
      for (const unsigned min_points : {0u, 1u, 3u, 10u}) expectMatchesPcl(in, leaf, min_points);
    }
  }
}

TEST(VoxelDownsampleTest, SkipsNonFinitePointsLikePcl) {
  PointsSoA in = noisySurfaces(10000, 0.05, 7);
  addNonFinite(in, 300, 8);
  expectMatchesPcl(in, 0.05f, 0);
  expectMatchesPcl(in, 0.05f, 2);
}

TEST(VoxelDownsampleTest, SparseCloudsTakeTheSortingPath) {
  // Leaves spread far apart: the dense leaf table would be huge, so the radix sort runs
  // (still within the 2^31 leaves PCL can index).
  PointsSoA in = randomCloud(20000, 10.0f, 21);
  const PointsSoA cluster = randomCloud(20000, 0.3f, 22);
  for (std::size_t i = 0; i < cluster.size(); ++i) {
    in.push_back(cluster.x[i], cluster.y[i], cluster.z[i]);
  }
  expectMatchesPcl(in, 0.05f, 0);
  expectMatchesPcl(in, 0.02f, 2);

  // Beyond 2^64 leaves: the tuple sort. (PCL refuses such leaf sizes; compare to ours.)
  PointsSoA huge = randomCloud(3000, 1e6f, 23);
  huge.push_back(1.0f, 1.0f, 1.0f);
  huge.push_back(1.001f, 1.002f, 1.0f);
  VoxelDownsampleParams params;
  params.leaf_m = 0.001f;
  PointsSoA fast, ref, portable;
  voxelDownsample(huge, params, fast);
  voxelDownsampleReference(huge, params, ref);
  detail::voxelDownsamplePortable(huge, params, portable);
  expectSameCloud(fast, ref);
  expectSameCloud(portable, ref);
}

TEST(VoxelDownsampleTest, MinPointsAndEdgeCases) {
  PointsSoA empty, out;
  voxelDownsample(empty, VoxelDownsampleParams{}, out);
  EXPECT_TRUE(out.empty());

  PointsSoA only_nan;
  only_nan.push_back(kNaN, 0.0f, 0.0f);
  voxelDownsample(only_nan, VoxelDownsampleParams{}, out);
  EXPECT_TRUE(out.empty());

  // Three points in one leaf, one alone in another.
  PointsSoA in;
  in.push_back(0.01f, 0.01f, 0.01f);
  in.push_back(0.02f, 0.03f, 0.04f);
  in.push_back(0.03f, 0.02f, 0.01f);
  in.push_back(-0.01f, 0.01f, 0.01f);
  VoxelDownsampleParams params;
  params.leaf_m = 0.05f;
  voxelDownsample(in, params, out);
  ASSERT_EQ(out.size(), 2u);
  EXPECT_FLOAT_EQ(out.x[0], -0.01f);  // x = -1 leaf first
  EXPECT_NEAR(out.x[1], 0.02f, 1e-7f);
  EXPECT_NEAR(out.y[1], 0.02f, 1e-7f);
  params.min_points_per_voxel = 3;
  voxelDownsample(in, params, out);
  ASSERT_EQ(out.size(), 1u);
  EXPECT_NEAR(out.z[0], 0.02f, 1e-7f);
  params.min_points_per_voxel = 4;
  voxelDownsample(in, params, out);
  EXPECT_TRUE(out.empty());
  expectMatchesPcl(in, 0.05f, 3);
}

// ------------------------------------------------------------------------------------------
// statisticalOutlierMask

std::set<std::size_t> removedSet(const std::vector<std::uint8_t>& keep) {
  std::set<std::size_t> removed;
  for (std::size_t i = 0; i < keep.size(); ++i) {
    if (keep[i] == 0) removed.insert(i);
  }
  return removed;
}

std::set<std::size_t> pclRemoved(const PointsSoA& in, int k, double mul) {
  pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor(true);
  sor.setInputCloud(toPcl(in));
  sor.setMeanK(k);
  sor.setStddevMulThresh(mul);
  pcl::Indices kept;
  sor.filter(kept);
  std::set<std::size_t> removed;
  for (const int i : *sor.getRemovedIndices()) removed.insert(static_cast<std::size_t>(i));
  return removed;
}

TEST(OutlierRemovalTest, MatchesPclStatisticalOutlierRemoval) {
  for (std::uint32_t seed = 1; seed <= 2; ++seed) {
    PointsSoA in = noisySurfaces(20000, 0.03, seed);
    addNonFinite(in, 40, seed + 50);
    for (const int k : {1, 5, 20, 33}) {
      for (const double mul : {0.5, 1.0, 2.0}) {
        OutlierRemovalParams params;
        params.mean_k = k;
        params.stddev_mul = mul;
        std::vector<std::uint8_t> keep;
        const std::size_t outliers = statisticalOutlierMask(in, params, keep);
        ASSERT_EQ(keep.size(), in.size());
        const std::set<std::size_t> ours = removedSet(keep);
        EXPECT_EQ(outliers, ours.size());
        EXPECT_GT(outliers, 0u);
        EXPECT_EQ(ours, pclRemoved(in, k, mul)) << "k " << k << " mul " << mul;
      }
    }
  }
}

TEST(OutlierRemovalTest, MatchesBruteForceReference) {
  const PointsSoA clouds[] = {noisySurfaces(3000, 0.05, 3), randomCloud(2500, 1.0f, 4),
                              randomCloud(1500, 100.0f, 5)};
  for (const PointsSoA& in : clouds) {
    for (const int k : {1, 8, 20}) {
      for (const double mul : {-0.5, 1.0, 3.0}) {
        OutlierRemovalParams params;
        params.mean_k = k;
        params.stddev_mul = mul;
        std::vector<std::uint8_t> fast, ref, portable;
        EXPECT_EQ(statisticalOutlierMask(in, params, fast),
                  statisticalOutlierMaskReference(in, params, ref));
        detail::statisticalOutlierMaskPortable(in, params, portable);
        EXPECT_EQ(fast, ref) << "k " << k << " mul " << mul;
        EXPECT_EQ(portable, ref) << "k " << k << " mul " << mul;
        for (const SimdLevel level : test::simdLevelsOnThisCpu()) {
          const test::ScopedSimdCap cap(level);
          std::vector<std::uint8_t> at_level;
          statisticalOutlierMask(in, params, at_level);
          EXPECT_EQ(at_level, ref) << toString(level) << " k " << k << " mul " << mul;
        }
      }
    }
  }
}

TEST(OutlierRemovalTest, ParallelEqualsSerial) {
  const PointsSoA in = noisySurfaces(30000, 0.03, 9);
  OutlierRemovalParams params;
  std::vector<std::uint8_t> serial, parallel;
  statisticalOutlierMask(in, params, serial);
  params.parallel = true;
  statisticalOutlierMask(in, params, parallel);
  EXPECT_EQ(serial, parallel);
}

TEST(OutlierRemovalTest, DuplicatesAndClusters) {
  // Every point three times, plus a tight cluster of identical points and far outliers.
  const PointsSoA base = noisySurfaces(2000, 0.05, 12);
  PointsSoA in;
  for (int rep = 0; rep < 3; ++rep) {
    for (std::size_t i = 0; i < base.size(); ++i) in.push_back(base.x[i], base.y[i], base.z[i]);
  }
  for (int i = 0; i < 40; ++i) in.push_back(0.25f, 0.25f, 0.25f);
  in.push_back(5.0f, 5.0f, 5.0f);
  in.push_back(-3.0f, 4.0f, 0.0f);
  for (const int k : {2, 10, 25}) {
    OutlierRemovalParams params;
    params.mean_k = k;
    std::vector<std::uint8_t> fast, ref;
    statisticalOutlierMask(in, params, fast);
    statisticalOutlierMaskReference(in, params, ref);
    EXPECT_EQ(fast, ref) << "k " << k;
    EXPECT_EQ(removedSet(fast), pclRemoved(in, k, 1.0)) << "k " << k;
    EXPECT_EQ(fast[in.size() - 1], 0);
    EXPECT_EQ(fast[in.size() - 2], 0);
  }
}

TEST(OutlierRemovalTest, ExactDuplicateClustersBesideSparsePoints) {
  // Clusters of more than k + 1 identical points (k-th distance 0) scattered among sparse
  // points, so that cells with zero and non-zero neighbour distances alternate.
  PointsSoA in = randomCloud(1500, 1.0f, 30);
  std::mt19937 rng(31);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (int c = 0; c < 30; ++c) {
    const float x = u(rng), y = u(rng), z = u(rng);
    for (int i = 0; i < 12; ++i) in.push_back(x, y, z);
  }
  for (const int k : {3, 10, 11, 15}) {
    OutlierRemovalParams params;
    params.mean_k = k;
    params.stddev_mul = 0.5;
    std::vector<std::uint8_t> fast, ref;
    statisticalOutlierMask(in, params, fast);
    statisticalOutlierMaskReference(in, params, ref);
    EXPECT_EQ(fast, ref) << "k " << k;
    EXPECT_EQ(removedSet(fast), pclRemoved(in, k, 0.5)) << "k " << k;
  }
}

TEST(OutlierRemovalTest, FarPointsStretchTheGrid) {
  // A dense cloud and a few points a kilometre away: the grid is much larger than the
  // cloud (rows found by binary search, far points certified by scans of all cells).
  PointsSoA in = noisySurfaces(4000, 0.02, 40);
  in.push_back(1000.0f, -800.0f, 300.0f);
  in.push_back(1000.5f, -800.0f, 300.0f);
  in.push_back(-900.0f, 950.0f, -20.0f);
  for (const int k : {1, 4, 20}) {
    OutlierRemovalParams params;
    params.mean_k = k;
    std::vector<std::uint8_t> fast, ref;
    statisticalOutlierMask(in, params, fast);
    statisticalOutlierMaskReference(in, params, ref);
    EXPECT_EQ(fast, ref) << "k " << k;
    EXPECT_EQ(removedSet(fast), pclRemoved(in, k, 1.0)) << "k " << k;
  }
}

TEST(OutlierRemovalTest, SmallCloudsAndNonFinitePoints) {
  OutlierRemovalParams params;
  params.mean_k = 5;
  std::vector<std::uint8_t> keep;
  PointsSoA small = randomCloud(4, 1.0f, 1);  // 5 finite points: fewer than mean_k + 1
  small.push_back(kNaN, 0.0f, 0.0f);
  small.push_back(100.0f, 100.0f, 100.0f);
  EXPECT_EQ(statisticalOutlierMask(small, params, keep), 0u);
  EXPECT_EQ(keep, std::vector<std::uint8_t>(6, 1));
  EXPECT_EQ(statisticalOutlierMaskReference(small, params, keep), 0u);
  EXPECT_EQ(keep, std::vector<std::uint8_t>(6, 1));

  PointsSoA empty;
  EXPECT_EQ(statisticalOutlierMask(empty, params, keep), 0u);
  EXPECT_TRUE(keep.empty());

  // Exactly mean_k + 1 finite points; non-finite points are kept, as PCL keeps them.
  PointsSoA in = randomCloud(6, 1.0f, 2);
  in.push_back(20.0f, 0.0f, 0.0f);
  in.push_back(kNaN, kNaN, kNaN);
  params.mean_k = 6;
  std::vector<std::uint8_t> fast, ref;
  statisticalOutlierMask(in, params, fast);
  statisticalOutlierMaskReference(in, params, ref);
  EXPECT_EQ(fast, ref);
  EXPECT_EQ(fast.back(), 1);
  EXPECT_EQ(removedSet(fast), pclRemoved(in, 6, 1.0));

  params.mean_k = 0;
  EXPECT_THROW(statisticalOutlierMask(in, params, keep), Error);
}

TEST(OutlierRemovalTest, ApplyMaskKeepsOrder) {
  PointsSoA in = randomCloud(10, 1.0f, 3);
  std::vector<std::uint8_t> keep{1, 0, 1, 1, 0, 0, 1, 0, 0, 1};
  PointsSoA out;
  out.push_back(1.0f, 2.0f, 3.0f);  // cleared first
  applyMask(in, keep, out);
  ASSERT_EQ(out.size(), 5u);
  const std::size_t expected[] = {0, 2, 3, 6, 9};
  for (std::size_t j = 0; j < 5; ++j) EXPECT_EQ(out.x[j], in.x[expected[j]]);
}

}  // namespace
}  // namespace dangermap::kernels
