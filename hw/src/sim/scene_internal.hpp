#pragma once
/// @file
/// Private to dangermap_hw: the Scene's Embree handles and the analytic, double-precision
/// ray/solid intersections shared by the scene queries and the depth renderer.

#include <embree3/rtcore.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <deque>
#include <limits>
#include <string>

#include "dangermap/hw/sim/scene.hpp"

namespace dangermap::hw::sim::detail {

inline constexpr double kInf = std::numeric_limits<double>::infinity();

/// A solid as the renderer sees it (the committed state).
struct SolidGeometry {
  SolidKind kind = SolidKind::kBox;
  /// box: half extents; sphere: (radius, 0, 0); capsule: (radius, half length, 0);
  /// plane: (half size x, half size y, 0). Metres.
  Eigen::Vector3d shape = Eigen::Vector3d::Zero();
  Eigen::Matrix3d R_base_solid = Eigen::Matrix3d::Identity();
  Eigen::Vector3d p_base_solid = Eigen::Vector3d::Zero();
};

/// Entry parameter of the ray o + t·d into the sphere |x − c| = r with t in [t_min, t_max]
/// (the exit when the origin is inside), or +inf. Uses the cancellation-free root form.
inline double intersectSphere(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                              const Eigen::Vector3d& c, double r, double t_min,
                              double t_max) noexcept {
  const Eigen::Vector3d oc = o - c;
  const double a = d.squaredNorm();
  const double b = oc.dot(d);
  const double cc = oc.squaredNorm() - r * r;
  const double disc = b * b - a * cc;
  if (disc < 0.0 || a <= 0.0) return kInf;
  const double q = -(b + std::copysign(std::sqrt(disc), b));
  double t0 = q / a;
  double t1 = q != 0.0 ? cc / q : t0;
  if (t0 > t1) std::swap(t0, t1);
  if (t0 >= t_min && t0 <= t_max) return t0;
  if (t1 >= t_min && t1 <= t_max) return t1;
  return kInf;
}

/// The rectangle |x| ≤ hx, |y| ≤ hy of the plane z = 0, hit by the local ray ol + t·dl
/// with t in [t_min, t_max]: t or +inf. Branch-free so that lane loops vectorise; a ray
/// parallel to the plane gives an infinite or NaN t and fails the tests.
inline double intersectPlaneLocal(double hx, double hy, double olx, double oly, double olz,
                                  double dlx, double dly, double dlz, double t_min,
                                  double t_max) noexcept {
  const double t = -olz / dlz;
  const double x = olx + t * dlx;
  const double y = oly + t * dly;
  const bool hit = (t >= t_min) & (t <= t_max) & (std::abs(x) <= hx) & (std::abs(y) <= hy);
  return hit ? t : kInf;
}

/// R^T·d written out, so that every path computing a local direction rounds identically.
inline void rotateToSolid(const Eigen::Matrix3d& R, double dx, double dy, double dz, double& lx,
                          double& ly, double& lz) noexcept {
  lx = R(0, 0) * dx + R(1, 0) * dy + R(2, 0) * dz;
  ly = R(0, 1) * dx + R(1, 1) * dy + R(2, 1) * dz;
  lz = R(0, 2) * dx + R(1, 2) * dy + R(2, 2) * dz;
}

/// Ray parameter of the first hit with a solid of kind K in [t_min, t_max], or +inf, for a
/// ray given in the solid's frame (`ol`, `dl`; for spheres the frame is the base frame
/// shifted to the centre). Rays starting inside a box or sphere hit its inside; capsules
/// report entries only.
template <SolidKind K>
inline double intersectLocal(const SolidGeometry& s, const Eigen::Vector3d& ol,
                             const Eigen::Vector3d& dl, double t_min, double t_max) noexcept {
  if constexpr (K == SolidKind::kSphere) {
    return intersectSphere(ol, dl, Eigen::Vector3d::Zero(), s.shape.x(), t_min, t_max);
  } else if constexpr (K == SolidKind::kPlane) {
    return intersectPlaneLocal(s.shape.x(), s.shape.y(), ol.x(), ol.y(), ol.z(), dl.x(), dl.y(),
                               dl.z(), t_min, t_max);
  } else if constexpr (K == SolidKind::kBox) {
    double t_enter = -kInf;
    double t_exit = kInf;
    for (int i = 0; i < 3; ++i) {
      const double h = s.shape[i];
      if (dl[i] == 0.0) {
        if (ol[i] < -h || ol[i] > h) return kInf;
        continue;
      }
      const double inv = 1.0 / dl[i];
      double t0 = (-h - ol[i]) * inv;
      double t1 = (h - ol[i]) * inv;
      if (t0 > t1) std::swap(t0, t1);
      t_enter = std::max(t_enter, t0);
      t_exit = std::min(t_exit, t1);
    }
    if (t_enter > t_exit) return kInf;
    if (t_enter >= t_min && t_enter <= t_max) return t_enter;
    if (t_exit >= t_min && t_exit <= t_max) return t_exit;
    return kInf;
  } else {
    // The capsule is the union of a finite cylinder and two end spheres; the first entry
    // into a union of convex solids is the smallest of their first entries.
    const double r = s.shape.x();
    const double hl = s.shape.y();
    double best = kInf;
    const double a = dl.x() * dl.x() + dl.y() * dl.y();
    if (a > 0.0) {
      const double b = ol.x() * dl.x() + ol.y() * dl.y();
      const double c = ol.x() * ol.x() + ol.y() * ol.y() - r * r;
      const double disc = b * b - a * c;
      if (disc >= 0.0) {
        const double t = (-b - std::sqrt(disc)) / a;
        const double z = ol.z() + t * dl.z();
        if (t >= t_min && t <= t_max && std::abs(z) <= hl) best = t;
      }
    }
    const Eigen::Vector3d top(0.0, 0.0, hl);
    best = std::min(best, intersectSphere(ol, dl, top, r, t_min, std::min(best, t_max)));
    best = std::min(best, intersectSphere(ol, dl, -top, r, t_min, std::min(best, t_max)));
    return best;
  }
}

/// `intersectLocal` for a solid of any kind.
inline double intersectSolidLocal(const SolidGeometry& s, const Eigen::Vector3d& ol,
                                  const Eigen::Vector3d& dl, double t_min, double t_max) noexcept {
  switch (s.kind) {
    case SolidKind::kSphere:
      return intersectLocal<SolidKind::kSphere>(s, ol, dl, t_min, t_max);
    case SolidKind::kPlane:
      return intersectLocal<SolidKind::kPlane>(s, ol, dl, t_min, t_max);
    case SolidKind::kBox:
      return intersectLocal<SolidKind::kBox>(s, ol, dl, t_min, t_max);
    case SolidKind::kCapsule:
      return intersectLocal<SolidKind::kCapsule>(s, ol, dl, t_min, t_max);
  }
  return kInf;
}

/// A base-frame origin in the frame `intersectSolidLocal` expects.
inline Eigen::Vector3d toSolidFrame(const SolidGeometry& s, const Eigen::Vector3d& o) noexcept {
  return s.R_base_solid.transpose() * (o - s.p_base_solid);
}

/// A base-frame direction in the frame `intersectSolidLocal` expects.
inline Eigen::Vector3d directionToSolidFrame(const SolidGeometry& s,
                                             const Eigen::Vector3d& d) noexcept {
  if (s.kind == SolidKind::kSphere) return d;
  Eigen::Vector3d l;
  rotateToSolid(s.R_base_solid, d.x(), d.y(), d.z(), l.x(), l.y(), l.z());
  return l;
}

/// Ray parameter of the first hit of the base-frame ray o + t·d with `solid` in
/// [t_min, t_max], or +inf.
inline double intersectSolid(const SolidGeometry& s, const Eigen::Vector3d& o,
                             const Eigen::Vector3d& d, double t_min, double t_max) noexcept {
  return intersectSolidLocal(s, toSolidFrame(s, o), directionToSolidFrame(s, d), t_min, t_max);
}

/// The intersect context every query of this library passes to Embree: the exact (double)
/// rays behind Embree's float copies, indexed by the ray's `id`, so that the user-geometry
/// callbacks intersect the exact ray and report the exact first-hit parameter.
struct ExactRayContext {
  RTCIntersectContext context;  ///< must stay the first member (Embree passes its address)
  Eigen::Vector3d origin_base = Eigen::Vector3d::Zero();  ///< shared by all rays
  const double* dir_x = nullptr;                          ///< exact base-frame directions by ray id
  const double* dir_y = nullptr;
  const double* dir_z = nullptr;
  double* t_exact = nullptr;  ///< by ray id: in, the t_max; out, the exact first-hit t
  /// Optional: `origin_base` in every solid's frame, by solid id (saves a transform per
  /// candidate when many rays share the origin).
  const Eigen::Vector3d* origin_local = nullptr;
};

/// Axis-aligned bounds of a solid in the base frame (metres).
inline Eigen::AlignedBox3d solidBounds(const SolidGeometry& s) noexcept {
  const Eigen::Matrix3d abs_r = s.R_base_solid.cwiseAbs();
  Eigen::Vector3d half = Eigen::Vector3d::Zero();
  switch (s.kind) {
    case SolidKind::kBox:
      half = abs_r * s.shape;
      break;
    case SolidKind::kPlane:
      half = abs_r * Eigen::Vector3d(s.shape.x(), s.shape.y(), 0.0);
      break;
    case SolidKind::kSphere:
      half = Eigen::Vector3d::Constant(s.shape.x());
      break;
    case SolidKind::kCapsule:
      half = abs_r.col(2) * s.shape.y() + Eigen::Vector3d::Constant(s.shape.x());
      break;
  }
  return {s.p_base_solid - half, s.p_base_solid + half};
}

/// One solid of a Scene: its committed geometry plus the pending edit.
struct SolidRecord {
  SolidGeometry committed;
  Eigen::Isometry3d pending_pose = Eigen::Isometry3d::Identity();
  bool dirty = true;
  bool attached = false;
  /// Moved after its first commit: renderers treat it as dynamic from then on (a static
  /// solid keeps its first committed pose for ever).
  bool moving = false;
  RTCGeometry geometry = nullptr;
};

/// The Scene's state. Records live in a deque so that their addresses (Embree's user
/// pointers) stay fixed as solids are added.
struct SceneImpl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  std::deque<SolidRecord> solids;
  std::size_t committed_count = 0;  ///< solids [0, committed_count) are in the BVH
  /// Changes whenever the committed set of static solids (never moved since their first
  /// commit) changes: a static solid added, or a solid moved for the first time. Renderers
  /// key their caches of the static scene on it together with `scene_serial`.
  std::uint64_t static_version = 0;
  /// Distinguishes scenes (a cache must not mistake one scene for another at one address).
  std::uint64_t scene_serial = 0;
  bool pending = false;
  std::string device_error;  ///< last Embree error message, empty when none

  SceneImpl() = default;
  SceneImpl(const SceneImpl&) = delete;
  SceneImpl& operator=(const SceneImpl&) = delete;
  ~SceneImpl() {
    for (SolidRecord& record : solids) {
      if (record.geometry != nullptr) rtcReleaseGeometry(record.geometry);
    }
    if (scene != nullptr) rtcReleaseScene(scene);
    if (device != nullptr) rtcReleaseDevice(device);
  }
};

}  // namespace dangermap::hw::sim::detail
