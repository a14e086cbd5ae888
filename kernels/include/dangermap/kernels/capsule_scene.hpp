#pragma once
/// @file
/// The robot's posed capsules as an Embree scene, and the exact self-filter mask: the pixels
/// of an organised depth frame whose ray hits the robot before (or within a tolerance behind)
/// the measured point are the robot's own pixels, whatever the depth noise along the ray.
/// The capsule test of `removePointsInCapsules` is the fast default; this is the exact
/// alternative (paper III-E names both).

#include <Eigen/Geometry>
#include <cstdint>
#include <limits>
#include <memory>
#include <vector>

#include "dangermap/kernels/capsules.hpp"
#include "dangermap/kernels/types.hpp"

namespace dangermap::kernels {

/// An Embree BVH of capsules (user geometry, exact ray–capsule intersection in double).
/// Build once per robot pose; queries are thread-safe on a built scene.
class CapsuleScene {
 public:
  /// An empty scene with its own Embree device. Throws dangermap::Error if Embree fails.
  CapsuleScene();
  ~CapsuleScene();
  CapsuleScene(const CapsuleScene&) = delete;
  CapsuleScene& operator=(const CapsuleScene&) = delete;

  /// Rebuilds the BVH over `capsules` (base frame). Throws dangermap::Error for a capsule
  /// with non-finite ends or a negative radius.
  void build(const std::vector<Capsule>& capsules);
  std::size_t size() const noexcept;

  /// Parameter t ≥ 0 of the first hit of origin + t·direction with any capsule, t ≤ t_max,
  /// or +inf. A ray starting inside a capsule hits at t = 0.
  double firstHit(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                  double t_max = std::numeric_limits<double>::infinity()) const noexcept;

  /// Plain reference of `firstHit`: the analytic test against every capsule, no Embree.
  double firstHitReference(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                           double t_max = std::numeric_limits<double>::infinity()) const noexcept;

  /// For every point of `points_cam` (camera frame, organised or not), whether the ray from
  /// the camera centre to it meets a capsule at a distance no greater than the point's own
  /// distance + `tolerance_m`: mask[i] = 1 for the robot's own points. Non-finite points get
  /// 0. Only the pixels whose rays can reach the capsules' bounding box are traced.
  /// Returns the number marked. Thread-safe; uses the caller's TBB arena.
  std::size_t maskHitPoints(const PointsSoA& points_cam, const Eigen::Isometry3d& T_base_cam,
                            double tolerance_m, std::vector<std::uint8_t>& mask) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// First hit t ≥ 0 (in units of |direction|) of a ray with one capsule, or +inf. Double
/// precision; a ray starting inside hits at 0.
double rayCapsuleHit(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                     const CapsuleD& capsule) noexcept;

}  // namespace dangermap::kernels
