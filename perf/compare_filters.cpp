// PCL's CropBox, VoxelGrid and StatisticalOutlierRemoval against dangermap's kernels on the
// same synthetic Kinect-V2-like frame, in one process, one thread. Prints a table and, as
// the last line, one JSON object with the timings, the speedups and whether every filter
// matched PCL.
//
//   compare_filters [--points N] [--tiny] [--runs R]
//
// --points N scales the depth image to about N pixels (default 512×424 = 217088);
// --tiny is --points 20000 --runs 2, for CI.

#include <pcl/filters/crop_box.h>
#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "dangermap/kernels/outlier_removal.hpp"
#include "dangermap/kernels/transform_crop.hpp"
#include "dangermap/kernels/voxel_downsample.hpp"

namespace {

using dangermap::kernels::PointsSoA;
using Cloud = pcl::PointCloud<pcl::PointXYZ>;

// ------------------------------------------------------------------------------------------
// The synthetic frame: a Kinect V2 depth camera (512×424, fx = fy = 365.5) 2 m from the
// robot base, looking at a table with boxes and balls in front of a wall. Depth noise grows
// with the square of the depth; pixels on depth edges become flying pixels between the two
// surfaces, a few per cent of all pixels are scattered in front of their surface and 2 %
// have no depth at all.

struct Ray {
  Eigen::Vector3d origin;
  Eigen::Vector3d dir;  // not normalised: dir · optical axis = 1, so t is the depth
};

double hitPlane(const Ray& r, const Eigen::Vector3d& n, double d) {  // n·p = d
  const double denom = n.dot(r.dir);
  if (std::fabs(denom) < 1e-12) return -1.0;
  return (d - n.dot(r.origin)) / denom;
}

double hitBox(const Ray& r, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  double t0 = 0.0, t1 = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    const double inv = 1.0 / r.dir[a];
    double ta = (lo[a] - r.origin[a]) * inv;
    double tb = (hi[a] - r.origin[a]) * inv;
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
  }
  return t0 <= t1 ? t0 : -1.0;
}

double hitSphere(const Ray& r, const Eigen::Vector3d& c, double radius) {
  const Eigen::Vector3d oc = r.origin - c;
  const double a = r.dir.squaredNorm();
  const double b = oc.dot(r.dir);
  const double disc = b * b - a * (oc.squaredNorm() - radius * radius);
  if (disc < 0.0) return -1.0;
  return (-b - std::sqrt(disc)) / a;
}

// Depth of the first surface along the ray (base frame), or 0 when nothing is hit.
double castScene(const Ray& r) {
  double best = std::numeric_limits<double>::infinity();
  const auto take = [&](double t) {
    if (t > 1e-6 && t < best) best = t;
  };
  take(hitPlane(r, {0, 0, 1}, 0.0));   // floor / table top
  take(hitPlane(r, {1, 0, 0}, -1.2));  // back wall x = -1.2
  take(hitPlane(r, {0, 1, 0}, -1.6));  // side wall y = -1.6
  take(hitBox(r, {0.3, -0.2, 0.0}, {0.6, 0.1, 0.3}));
  take(hitBox(r, {-0.5, 0.3, 0.0}, {-0.15, 0.6, 0.5}));
  take(hitBox(r, {-0.1, -0.7, 0.0}, {0.2, -0.45, 0.15}));
  take(hitSphere(r, {0.2, 0.45, 0.15}, 0.15));
  take(hitSphere(r, {-0.35, -0.3, 0.2}, 0.2));
  take(hitSphere(r, {0.55, 0.5, 0.4}, 0.08));
  return std::isfinite(best) ? best : 0.0;
}

struct SyntheticFrame {
  PointsSoA points;  // camera frame, organised, NaN where the sensor has no depth
  Eigen::Isometry3f T_base_cam = Eigen::Isometry3f::Identity();
  int width = 0;
  int height = 0;
};

SyntheticFrame makeKinectFrame(std::size_t target_points) {
  const double scale = std::sqrt(static_cast<double>(target_points) / (512.0 * 424.0));
  SyntheticFrame f;
  f.width = std::max(8, static_cast<int>(std::lround(512 * scale)));
  f.height = std::max(8, static_cast<int>(std::lround(424 * scale)));
  const double fx = 365.5 * f.width / 512.0, fy = 365.5 * f.height / 424.0;
  const double cx = 0.5 * f.width, cy = 0.5 * f.height;

  // Camera at (1.6, 0.35, 1.1) looking at (0, 0, 0.2); optical frame x right, y down, z ahead.
  const Eigen::Vector3d eye(1.6, 0.35, 1.1);
  const Eigen::Vector3d z_axis = (Eigen::Vector3d(0.0, 0.0, 0.2) - eye).normalized();
  const Eigen::Vector3d x_axis = z_axis.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y_axis = z_axis.cross(x_axis);
  Eigen::Matrix3d R;
  R.col(0) = x_axis;
  R.col(1) = y_axis;
  R.col(2) = z_axis;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = eye;
  f.T_base_cam = T.cast<float>();

  const int w = f.width, h = f.height;
  std::vector<double> depth(static_cast<std::size_t>(w) * h);
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      const Eigen::Vector3d d_cam((u + 0.5 - cx) / fx, (v + 0.5 - cy) / fy, 1.0);
      depth[static_cast<std::size_t>(v) * w + u] = castScene({eye, R * d_cam});
    }
  }
  std::mt19937 rng(20240611u);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::normal_distribution<double> gauss(0.0, 1.0);
  f.points.resize(depth.size());
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      const std::size_t i = static_cast<std::size_t>(v) * w + u;
      double d = depth[i];
      // Outside the Kinect V2 range, or one of the sensor's scattered holes (dark or shiny
      // surfaces): no depth.
      if (d <= 0.5 || d > 4.5 || uni(rng) < 0.02) {
        f.points.x[i] = f.points.y[i] = f.points.z[i] = nan;
        continue;
      }
      // Flying pixels on depth edges: somewhere between this surface and the neighbour's.
      const double right = u + 1 < w ? depth[i + 1] : d;
      const double below = v + 1 < h ? depth[i + w] : d;
      const double other = std::fabs(right - d) > std::fabs(below - d) ? right : below;
      if (other > 0.0 && std::fabs(other - d) > 0.05 && uni(rng) < 0.8) {
        d += uni(rng) * (other - d);
      } else if (uni(rng) < 0.02) {
        d *= 0.7 + 0.28 * uni(rng);  // multipath / scattered returns in front of the surface
      }
      d += 0.0015 * d * d * gauss(rng);
      f.points.x[i] = static_cast<float>((u + 0.5 - cx) / fx * d);
      f.points.y[i] = static_cast<float>((v + 0.5 - cy) / fy * d);
      f.points.z[i] = static_cast<float>(d);
    }
  }
  return f;
}

// ------------------------------------------------------------------------------------------

Cloud::Ptr toPcl(const PointsSoA& p) {
  Cloud::Ptr cloud(new Cloud);
  cloud->resize(p.size());
  bool dense = true;
  for (std::size_t i = 0; i < p.size(); ++i) {
    (*cloud)[i] = pcl::PointXYZ(p.x[i], p.y[i], p.z[i]);
    dense = dense && std::isfinite(p.x[i]) && std::isfinite(p.y[i]) && std::isfinite(p.z[i]);
  }
  cloud->width = static_cast<std::uint32_t>(p.size());
  cloud->height = 1;  // unorganised, so that PCL's SOR uses its kd-tree
  cloud->is_dense = dense;
  return cloud;
}

// Median wall time of `runs` calls after one untimed warm-up call (first-touch page faults
// and allocator growth are not what is being compared).
double medianMs(int runs, const std::function<void()>& fn) {
  fn();
  std::vector<double> ms;
  for (int r = 0; r < runs; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    fn();
    ms.push_back(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(ms.begin(), ms.end());
  return ms.size() % 2 == 1 ? ms[ms.size() / 2] : 0.5 * (ms[ms.size() / 2 - 1] + ms[ms.size() / 2]);
}

struct Row {
  std::string name;
  std::size_t in = 0;
  std::size_t out = 0;
  double pcl_ms = 0.0;
  double ours_ms = 0.0;
  bool identical = false;
};

Row compareCropBox(const SyntheticFrame& f, const Cloud::Ptr& cloud, int runs) {
  dangermap::kernels::CropParams params;
  params.radius_m = 0.0f;  // box only, as CropBox
  params.use_box = true;
  params.box_min = Eigen::Vector3f(-1.5f, -1.5f, -1.5f);
  params.box_max = Eigen::Vector3f(1.5f, 1.5f, 1.5f);
  pcl::CropBox<pcl::PointXYZ> box;
  box.setInputCloud(cloud);
  box.setTransform(Eigen::Affine3f(f.T_base_cam.matrix()));
  box.setMin(Eigen::Vector4f(-1.5f, -1.5f, -1.5f, 1.0f));
  box.setMax(Eigen::Vector4f(1.5f, 1.5f, 1.5f, 1.0f));
  Cloud pcl_out;
  pcl::Indices pcl_kept;
  PointsSoA ours;
  std::vector<std::uint32_t> kept;
  Row row{"CropBox (base-frame box)", cloud->size()};
  row.pcl_ms = medianMs(runs, [&] { box.filter(pcl_out); });
  row.ours_ms = medianMs(runs, [&] {
    ours.clear();
    dangermap::kernels::transformCrop(f.points, f.T_base_cam, params, ours);
  });
  box.filter(pcl_kept);
  dangermap::kernels::transformCrop(f.points, f.T_base_cam, params, ours, &kept);
  row.out = kept.size();
  row.identical = pcl_kept.size() == kept.size() && pcl_out.size() == kept.size() &&
                  std::equal(kept.begin(), kept.end(), pcl_kept.begin(),
                             [](std::uint32_t a, int b) { return static_cast<int>(a) == b; });
  return row;
}

Row compareVoxelGrid(const PointsSoA& cropped, const Cloud::Ptr& cloud, float leaf, int runs) {
  pcl::VoxelGrid<pcl::PointXYZ> grid;
  grid.setInputCloud(cloud);
  grid.setLeafSize(leaf, leaf, leaf);
  Cloud pcl_out;
  dangermap::kernels::VoxelDownsampleParams params;
  params.leaf_m = leaf;
  PointsSoA ours;
  char name[64];
  std::snprintf(name, sizeof name, "VoxelGrid (%.0f mm leaf)", leaf * 1000.0f);
  Row row{name, cropped.size()};
  row.pcl_ms = medianMs(runs, [&] { grid.filter(pcl_out); });
  row.ours_ms = medianMs(runs, [&] { dangermap::kernels::voxelDownsample(cropped, params, ours); });
  row.out = ours.size();
  row.identical = pcl_out.size() == ours.size();
  for (std::size_t i = 0; row.identical && i < ours.size(); ++i) {
    row.identical = std::fabs(pcl_out[i].x - ours.x[i]) <= 1e-5f &&
                    std::fabs(pcl_out[i].y - ours.y[i]) <= 1e-5f &&
                    std::fabs(pcl_out[i].z - ours.z[i]) <= 1e-5f;
  }
  return row;
}

// Returns the single-threaded row and the TBB row (PCL timed once, it has one thread).
std::pair<Row, Row> compareOutlierRemoval(const PointsSoA& cropped, const Cloud::Ptr& cloud,
                                          int runs) {
  pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor(true);
  sor.setInputCloud(cloud);
  sor.setMeanK(20);
  sor.setStddevMulThresh(1.0);
  Cloud pcl_out;
  const double pcl_ms = medianMs(runs, [&] { sor.filter(pcl_out); });
  const pcl::IndicesConstPtr removed = sor.getRemovedIndices();

  const auto ours = [&](bool parallel) {
    dangermap::kernels::OutlierRemovalParams params;
    params.mean_k = 20;
    params.stddev_mul = 1.0;
    params.parallel = parallel;
    std::vector<std::uint8_t> keep;
    Row row{parallel ? "StatisticalOutlierRemoval (ours on TBB)" : "StatisticalOutlierRemoval",
            cropped.size()};
    row.pcl_ms = pcl_ms;
    std::size_t outliers = 0;
    row.ours_ms = medianMs(runs, [&] {
      outliers = dangermap::kernels::statisticalOutlierMask(cropped, params, keep);
    });
    row.out = cropped.size() - outliers;
    row.identical = removed->size() == outliers && pcl_out.size() == row.out;
    for (const int i : *removed) {
      row.identical = row.identical && keep[static_cast<std::size_t>(i)] == 0;
    }
    return row;
  };
  return {ours(false), ours(true)};
}

}  // namespace

int main(int argc, char** argv) {
  std::size_t points = 512 * 424;
  int runs = 5;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--tiny") == 0) {
      points = 20000;
      runs = 2;
    } else if (std::strcmp(argv[i], "--points") == 0 && i + 1 < argc) {
      points = static_cast<std::size_t>(std::max(64L, std::atol(argv[++i])));
    } else if (std::strcmp(argv[i], "--runs") == 0 && i + 1 < argc) {
      runs = std::max(1, std::atoi(argv[++i]));
    } else {
      std::fprintf(stderr, "usage: %s [--points N] [--tiny] [--runs R]\n", argv[0]);
      return 2;
    }
  }

  const SyntheticFrame frame = makeKinectFrame(points);
  const Cloud::Ptr full = toPcl(frame.points);
  // The workspace crop every filter below sees: 1.5 m around the robot base.
  PointsSoA cropped;
  const dangermap::kernels::CropStats crop = dangermap::kernels::transformCrop(
      frame.points, frame.T_base_cam, dangermap::kernels::CropParams{}, cropped);
  const Cloud::Ptr cropped_pcl = toPcl(cropped);

  std::printf("synthetic Kinect V2 frame %dx%d: %zu pixels, %zu without depth, %zu within 1.5 m\n",
              frame.width, frame.height, crop.input, crop.non_finite, crop.kept);
  std::printf(
      "wall time, median of %d runs (SOR) or %d runs (the others) after a warm-up run;\n"
      "one thread unless noted\n\n",
      runs, 3 * runs);

  std::vector<Row> rows;
  // The millisecond filters get three times the runs: one preemption moves them most.
  rows.push_back(compareCropBox(frame, full, 3 * runs));
  rows.push_back(compareVoxelGrid(cropped, cropped_pcl, 0.05f, 3 * runs));
  rows.push_back(compareVoxelGrid(cropped, cropped_pcl, 0.01f, 3 * runs));
  const auto [sor_serial, sor_parallel] = compareOutlierRemoval(cropped, cropped_pcl, runs);
  rows.push_back(sor_serial);
  rows.push_back(sor_parallel);

  std::printf("%-40s %9s %9s %11s %11s %9s %10s\n", "filter", "in", "out", "PCL ms", "ours ms",
              "speedup", "identical");
  bool identical = true;
  for (const Row& r : rows) {
    std::printf("%-40s %9zu %9zu %11.3f %11.3f %8.1fx %10s\n", r.name.c_str(), r.in, r.out,
                r.pcl_ms, r.ours_ms, r.pcl_ms / r.ours_ms, r.identical ? "yes" : "NO");
    identical = identical && r.identical;
  }
  const Row& cb = rows[0];
  const Row& vg = rows[1];
  const Row& vg1 = rows[2];
  const Row& sor = rows[3];
  std::printf(
      "{\"points\": %zu, \"cropped_points\": %zu, \"runs\": %d, "
      "\"cropbox_pcl_ms\": %.4f, \"cropbox_ours_ms\": %.4f, \"cropbox_speedup\": %.2f, "
      "\"voxelgrid_pcl_ms\": %.4f, \"voxelgrid_ours_ms\": %.4f, \"voxelgrid_speedup\": %.2f, "
      "\"voxelgrid_1cm_pcl_ms\": %.4f, \"voxelgrid_1cm_ours_ms\": %.4f, "
      "\"voxelgrid_1cm_speedup\": %.2f, "
      "\"sor_pcl_ms\": %.4f, \"sor_ours_ms\": %.4f, \"sor_speedup\": %.2f, "
      "\"sor_parallel_ms\": %.4f, \"sor_parallel_speedup\": %.2f, "
      "\"cropbox_identical\": %s, \"voxelgrid_identical\": %s, \"sor_identical\": %s, "
      "\"identical\": %s}\n",
      crop.input, crop.kept, runs, cb.pcl_ms, cb.ours_ms, cb.pcl_ms / cb.ours_ms, vg.pcl_ms,
      vg.ours_ms, vg.pcl_ms / vg.ours_ms, vg1.pcl_ms, vg1.ours_ms, vg1.pcl_ms / vg1.ours_ms,
      sor.pcl_ms, sor.ours_ms, sor.pcl_ms / sor.ours_ms, sor_parallel.ours_ms,
      sor.pcl_ms / sor_parallel.ours_ms, cb.identical ? "true" : "false",
      vg.identical && vg1.identical ? "true" : "false",
      sor.identical && sor_parallel.identical ? "true" : "false", identical ? "true" : "false");
  return identical ? 0 : 1;
}
