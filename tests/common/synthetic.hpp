#pragma once
// Analytic test scenes: organised depth frames of planes and boxes through a pinhole camera,
// computed in closed form (no Embree), for engine tests that must not depend on hw/.

#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <ostream>
#include <random>
#include <vector>

#include "dangermap/kernels/types.hpp"

namespace dangermap::testing {

/// An axis-aligned box in the base frame.
struct Box {
  Eigen::Vector3d lo, hi;
};

/// Distance along the unit ray o + t·d to the first box hit, or +inf.
inline double rayBox(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Box& b) {
  double t0 = 0.0, t1 = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d[a]) < 1e-12) {
      if (o[a] < b.lo[a] || o[a] > b.hi[a]) return std::numeric_limits<double>::infinity();
      continue;
    }
    double ta = (b.lo[a] - o[a]) / d[a], tb = (b.hi[a] - o[a]) / d[a];
    if (ta > tb) std::swap(ta, tb);
    t0 = std::max(t0, ta);
    t1 = std::min(t1, tb);
    if (t0 > t1) return std::numeric_limits<double>::infinity();
  }
  return t0 > 0.0 ? t0 : std::numeric_limits<double>::infinity();
}

/// A camera looking from `eye` at `target` (z up in the base frame), optical convention.
inline Eigen::Isometry3d lookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target) {
  const Eigen::Vector3d z = (target - eye).normalized();
  Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ());
  if (x.norm() < 1e-9) x = Eigen::Vector3d::UnitX();
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = y;
  T.linear().col(2) = z;
  T.translation() = eye;
  return T;
}

/// Renders an organised frame of `boxes` (base frame) with Gaussian depth noise σ.
inline kernels::Frame renderBoxes(const std::vector<Box>& boxes, const Eigen::Isometry3d& T,
                                  int width, int height, double f, double stamp, int camera,
                                  double sigma = 0.0, unsigned seed = 1, double max_range = 4.5) {
  kernels::Frame fr;
  fr.camera_id = camera;
  fr.stamp_s = stamp;
  fr.organised = true;
  fr.camera = {width, height, f, f, width / 2.0, height / 2.0, 0.1, max_range};
  fr.T_base_cam = T;
  fr.points.reserve(static_cast<std::size_t>(width) * height);
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma > 0 ? sigma : 1.0);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      const Eigen::Vector3d dir_cam((u - fr.camera.cx) / f, (v - fr.camera.cy) / f, 1.0);
      const Eigen::Vector3d d = (T.linear() * dir_cam).normalized();
      double best = std::numeric_limits<double>::infinity();
      for (const auto& b : boxes) best = std::min(best, rayBox(T.translation(), d, b));
      if (!std::isfinite(best)) {
        fr.points.push_back(nan, nan, nan);
        continue;
      }
      // Depth along the optical axis, then back to a camera-frame point on the pixel ray.
      double depth = best / dir_cam.norm();
      if (sigma > 0) depth += noise(rng);
      if (depth > max_range) {
        fr.points.push_back(nan, nan, nan);
        continue;
      }
      fr.points.push_back(static_cast<float>(dir_cam.x() * depth),
                          static_cast<float>(dir_cam.y() * depth), static_cast<float>(depth));
    }
  }
  return fr;
}

/// A small default scene: floor slab, a table-top box and a pillar, all within 1.5 m.
inline std::vector<Box> defaultBoxes() {
  return {{{-1.4, -1.4, -0.05}, {1.4, 1.4, 0.0}},
          {{0.3, -0.3, 0.0}, {0.6, 0.2, 0.35}},
          {{-0.5, 0.4, 0.0}, {-0.35, 0.55, 0.9}}};
}

}  // namespace dangermap::testing

namespace dangermap::kernels {
/// Readable voxel keys in GoogleTest messages.
inline void PrintTo(const VoxelKey& k, std::ostream* os) {
  *os << "(" << k.x << ", " << k.y << ", " << k.z << ")";
}
}  // namespace dangermap::kernels
