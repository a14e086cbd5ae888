#pragma once
/// @file
/// Plain data types shared by every kernel: voxel keys, structure-of-arrays point clouds,
/// camera models and sensor frames. All coordinates are metres; all times are seconds on
/// the caller's monotonic clock.

#include <Eigen/Geometry>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <vector>

namespace dangermap::kernels {

/// Integer voxel index: voxel (x, y, z) spans [x·res, (x+1)·res) on each axis.
/// OctoMap's 16-level key of the same voxel is `x + 32768` (see `toOctomapKey`).
struct VoxelKey {
  std::int32_t x = 0;
  std::int32_t y = 0;
  std::int32_t z = 0;

  friend bool operator==(const VoxelKey& a, const VoxelKey& b) {
    return a.x == b.x && a.y == b.y && a.z == b.z;
  }
  friend bool operator!=(const VoxelKey& a, const VoxelKey& b) { return !(a == b); }
  friend bool operator<(const VoxelKey& a, const VoxelKey& b) {
    if (a.x != b.x) return a.x < b.x;
    if (a.y != b.y) return a.y < b.y;
    return a.z < b.z;
  }
};

/// Offset between dangermap keys and OctoMap's 16-level keys (`tree_max_val`).
inline constexpr std::int32_t kOctomapKeyOffset = 32768;

/// Hash for VoxelKey (a cheap multiplicative mix; good enough for open addressing).
struct VoxelKeyHash {
  std::size_t operator()(const VoxelKey& k) const noexcept {
    std::uint64_t h = static_cast<std::uint32_t>(k.x) * 0x9E3779B1u;
    h ^= static_cast<std::uint64_t>(static_cast<std::uint32_t>(k.y)) * 0x85EBCA77u << 1;
    h ^= static_cast<std::uint64_t>(static_cast<std::uint32_t>(k.z)) * 0xC2B2AE3Du << 2;
    return static_cast<std::size_t>(h ^ (h >> 29));
  }
};

/// The voxel containing coordinate `c` (one axis), with OctoMap's rounding:
/// floor(c / res) computed as floor(c · (1/res)) in double precision.
inline std::int32_t coordToIndex(double c, double inv_resolution) noexcept {
  return static_cast<std::int32_t>(std::floor(inv_resolution * c));
}

/// Centre of voxel index `i` on one axis, as OctoMap's keyToCoord computes it.
inline double indexToCoord(std::int32_t i, double resolution) noexcept {
  return (static_cast<double>(i) + 0.5) * resolution;
}

/// The voxel containing point p.
inline VoxelKey pointToKey(const Eigen::Vector3d& p, double inv_resolution) noexcept {
  return {coordToIndex(p.x(), inv_resolution), coordToIndex(p.y(), inv_resolution),
          coordToIndex(p.z(), inv_resolution)};
}

/// Whether point p lies in voxel k, that is pointToKey(p, inv_resolution) == k, by
/// comparison instead of floor: floor(x) is the integer i exactly when i <= x < i + 1 (both
/// bounds exact in double for any int32 i). For finite p.
inline bool pointInVoxel(const Eigen::Vector3d& p, const VoxelKey& k,
                         double inv_resolution) noexcept {
  auto in = [inv_resolution](double c, std::int32_t i) {
    const double x = inv_resolution * c;
    const auto lo = static_cast<double>(i);
    return x >= lo && x < lo + 1.0;
  };
  return in(p.x(), k.x) && in(p.y(), k.y) && in(p.z(), k.z);
}

/// Centre of a voxel.
inline Eigen::Vector3d keyToPoint(const VoxelKey& k, double resolution) noexcept {
  return {indexToCoord(k.x, resolution), indexToCoord(k.y, resolution),
          indexToCoord(k.z, resolution)};
}

/// A point cloud as structure of arrays (x, y and z in separate contiguous arrays), the
/// layout the SIMD kernels read. Sizes of the three arrays are always equal.
struct PointsSoA {
  std::vector<float> x;
  std::vector<float> y;
  std::vector<float> z;

  std::size_t size() const noexcept { return x.size(); }
  bool empty() const noexcept { return x.empty(); }
  void clear() noexcept {
    x.clear();
    y.clear();
    z.clear();
  }
  void reserve(std::size_t n) {
    x.reserve(n);
    y.reserve(n);
    z.reserve(n);
  }
  void resize(std::size_t n) {
    x.resize(n);
    y.resize(n);
    z.resize(n);
  }
  void push_back(float px, float py, float pz) {
    x.push_back(px);
    y.push_back(py);
    z.push_back(pz);
  }
  Eigen::Vector3f point(std::size_t i) const { return {x[i], y[i], z[i]}; }
};

/// How a depth camera measures, which decides the artefacts its images carry.
enum class DepthSensor : std::uint8_t {
  kUnknown,          ///< not said (recorded clouds): treated as time of flight where it matters
  kTimeOfFlight,     ///< Kinect V2, Azure Kinect: mixed (flying) pixels at depth edges
  kStructuredLight,  ///< Kinect V1, RealSense F200/SR300: triangulated, no mixed pixels
  kStereo,           ///< RealSense D4xx, ZED: triangulated, no mixed pixels
};

/// Pinhole camera model of a depth camera. Pixel (u, v) with depth d (metres along the
/// optical axis, +z) is the point ((u − cx)·d/fx, (v − cy)·d/fy, d) in the camera frame
/// (x right, y down, z forward: the ROS optical-frame convention).
struct CameraModel {
  int width = 0;                               ///< pixels; 0 for an unorganised sensor
  int height = 0;                              ///< pixels
  double fx = 0.0;                             ///< focal length, pixels
  double fy = 0.0;                             ///< focal length, pixels
  double cx = 0.0;                             ///< principal point, pixels
  double cy = 0.0;                             ///< principal point, pixels
  double min_range_m = 0.0;                    ///< nearest valid depth
  double max_range_m = 10.0;                   ///< farthest valid depth
  DepthSensor sensor = DepthSensor::kUnknown;  ///< how the depth is measured
};

/// One sensor frame. Points are in the camera frame; `T_base_cam` maps them into the robot
/// base frame. When `organised` is true the points are the image in row-major order
/// (`camera.width × camera.height` entries, invalid pixels NaN), which the projective
/// free-space backend and the depth-image kernels rely on.
struct Frame {
  int camera_id = 0;                                             ///< index of the camera in the rig
  double stamp_s = 0.0;                                          ///< monotonic capture time
  PointsSoA points;                                              ///< camera-frame points
  bool organised = false;                                        ///< points form the image
  CameraModel camera;                                            ///< intrinsics and range limits
  Eigen::Isometry3d T_base_cam = Eigen::Isometry3d::Identity();  ///< camera pose in base
};

}  // namespace dangermap::kernels

template <>
struct std::hash<dangermap::kernels::VoxelKey> : dangermap::kernels::VoxelKeyHash {};
