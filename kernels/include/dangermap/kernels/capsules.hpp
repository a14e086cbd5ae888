#pragma once
/// @file
/// Capsules (a segment swept by a sphere): the collision primitive of the robot links.
/// Point/segment/capsule distances, and the robot self-filter kernel that removes the points
/// lying inside any of a set of capsules (SIMD, with a plain scalar reference).
/// All coordinates are metres in one common frame (the robot base frame in dangermap).
/// Every function here is pure: thread-safe on distinct outputs.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <vector>

#include "dangermap/kernels/types.hpp"

namespace dangermap::kernels {

/// The set of points within `radius` of the segment a–b (a == b: a sphere). Plain data.
template <typename Scalar>
struct CapsuleT {
  using Vector3 = Eigen::Matrix<Scalar, 3, 1>;
  Vector3 a = Vector3::Zero();  ///< segment start, metres
  Vector3 b = Vector3::Zero();  ///< segment end, metres
  Scalar radius = 0;            ///< metres, >= 0

  /// The same capsule in another precision.
  template <typename Other>
  CapsuleT<Other> cast() const {
    return {a.template cast<Other>(), b.template cast<Other>(), static_cast<Other>(radius)};
  }
};

using Capsule = CapsuleT<float>;    ///< the filter kernel's precision
using CapsuleD = CapsuleT<double>;  ///< the robot model's precision

/// Parameter t in [0, 1] of the point of segment a–b nearest to p (0 for a zero-length
/// segment).
template <typename Scalar>
Scalar closestSegmentParameter(const Eigen::Matrix<Scalar, 3, 1>& p,
                               const Eigen::Matrix<Scalar, 3, 1>& a,
                               const Eigen::Matrix<Scalar, 3, 1>& b) noexcept {
  const Eigen::Matrix<Scalar, 3, 1> d = b - a;
  const Scalar len2 = d.squaredNorm();
  if (!(len2 > 0)) return 0;
  return std::clamp((p - a).dot(d) / len2, Scalar(0), Scalar(1));
}

/// Euclidean distance (metres) from point p to the segment a–b.
template <typename Scalar>
Scalar pointSegmentDistance(const Eigen::Matrix<Scalar, 3, 1>& p,
                            const Eigen::Matrix<Scalar, 3, 1>& a,
                            const Eigen::Matrix<Scalar, 3, 1>& b) noexcept {
  const Scalar t = closestSegmentParameter(p, a, b);
  return (p - (a + t * (b - a))).norm();
}

/// Minimum distance (metres) between the segments p1–q1 and p2–q2 (Ericson, Real-Time
/// Collision Detection, 5.1.9; degenerate segments handled).
template <typename Scalar>
Scalar segmentSegmentDistance(const Eigen::Matrix<Scalar, 3, 1>& p1,
                              const Eigen::Matrix<Scalar, 3, 1>& q1,
                              const Eigen::Matrix<Scalar, 3, 1>& p2,
                              const Eigen::Matrix<Scalar, 3, 1>& q2) noexcept {
  const Eigen::Matrix<Scalar, 3, 1> d1 = q1 - p1;
  const Eigen::Matrix<Scalar, 3, 1> d2 = q2 - p2;
  const Eigen::Matrix<Scalar, 3, 1> r = p1 - p2;
  const Scalar a = d1.squaredNorm();
  const Scalar e = d2.squaredNorm();
  const Scalar f = d2.dot(r);
  Scalar s = 0;
  Scalar t = 0;
  if (!(a > 0) && !(e > 0)) return r.norm();
  if (!(a > 0)) {
    t = std::clamp(f / e, Scalar(0), Scalar(1));
  } else {
    const Scalar c = d1.dot(r);
    if (!(e > 0)) {
      s = std::clamp(-c / a, Scalar(0), Scalar(1));
    } else {
      const Scalar b = d1.dot(d2);
      const Scalar denom = a * e - b * b;  // >= 0; 0 when parallel
      s = denom > 0 ? std::clamp((b * f - c * e) / denom, Scalar(0), Scalar(1)) : Scalar(0);
      t = (b * s + f) / e;
      if (t < 0) {
        t = 0;
        s = std::clamp(-c / a, Scalar(0), Scalar(1));
      } else if (t > 1) {
        t = 1;
        s = std::clamp((b - c) / a, Scalar(0), Scalar(1));
      }
    }
  }
  return ((p1 + s * d1) - (p2 + t * d2)).norm();
}

/// Signed distance (metres) from point p to the capsule's surface: negative inside.
template <typename Scalar>
Scalar capsulePointDistance(const CapsuleT<Scalar>& c,
                            const Eigen::Matrix<Scalar, 3, 1>& p) noexcept {
  return pointSegmentDistance(p, c.a, c.b) - c.radius;
}

/// Signed minimum distance (metres) between two capsules' surfaces: negative when they
/// overlap (then minus the depth along the segments' closest points).
template <typename Scalar>
Scalar capsuleCapsuleDistance(const CapsuleT<Scalar>& c1, const CapsuleT<Scalar>& c2) noexcept {
  return segmentSegmentDistance(c1.a, c1.b, c2.a, c2.b) - c1.radius - c2.radius;
}

/// Signed minimum distance from any of `robot` to any of `others` (+inf if either is empty).
template <typename Scalar>
Scalar minCapsuleSetDistance(const std::vector<CapsuleT<Scalar>>& robot,
                             const std::vector<CapsuleT<Scalar>>& others) noexcept {
  Scalar best = std::numeric_limits<Scalar>::infinity();
  for (const auto& r : robot) {
    for (const auto& o : others) best = std::min(best, capsuleCapsuleDistance(r, o));
  }
  return best;
}

/// Signed distance (metres) between the surfaces of capsule c and the sphere of `radius`
/// centred at `centre`: negative when they overlap (minus the depth along the centre line).
template <typename Scalar>
Scalar capsuleSphereDistance(const CapsuleT<Scalar>& c, const Eigen::Matrix<Scalar, 3, 1>& centre,
                             Scalar radius) noexcept {
  return pointSegmentDistance(centre, c.a, c.b) - c.radius - radius;
}

/// Euclidean distance (metres, >= 0) from point p to the axis-aligned box [−half, +half]
/// (box frame; 0 inside or on the box).
template <typename Scalar>
Scalar pointBoxDistance(const Eigen::Matrix<Scalar, 3, 1>& p_box,
                        const Eigen::Matrix<Scalar, 3, 1>& half_extents) noexcept {
  return (p_box.cwiseAbs() - half_extents).cwiseMax(Scalar(0)).norm();
}

/// Exact minimum Euclidean distance (metres, >= 0; 0 when they touch or intersect) between
/// the segment a–b and the axis-aligned box [−half, +half], everything in the box frame.
/// The squared distance along the segment is convex and, between the parameters where the
/// segment crosses one of the six face planes, a single quadratic: it is minimised in closed
/// form on each such piece. Half extents may be 0 (a rectangle, a line, a point).
template <typename Scalar>
Scalar segmentBoxDistance(const Eigen::Matrix<Scalar, 3, 1>& a_box,
                          const Eigen::Matrix<Scalar, 3, 1>& b_box,
                          const Eigen::Matrix<Scalar, 3, 1>& half_extents) noexcept {
  const Eigen::Matrix<Scalar, 3, 1> d = b_box - a_box;
  Scalar breaks[8];
  int n = 0;
  breaks[n++] = 0;
  for (int i = 0; i < 3; ++i) {
    if (d[i] == 0) continue;
    for (const Scalar bound : {-half_extents[i], half_extents[i]}) {
      const Scalar t = (bound - a_box[i]) / d[i];
      if (!(t > 0 && t < 1)) continue;
      int k = n++;  // insertion keeps `breaks` sorted (at most 8 entries)
      for (; k > 0 && breaks[k - 1] > t; --k) breaks[k] = breaks[k - 1];
      breaks[k] = t;
    }
  }
  breaks[n++] = 1;
  Scalar best = std::numeric_limits<Scalar>::infinity();
  for (int k = 0; k + 1 < n; ++k) {
    const Scalar t0 = breaks[k];
    const Scalar t1 = breaks[k + 1];
    // On (t0, t1) each coordinate is below, inside or above its slab throughout; the squared
    // distance is Σ over the coordinates outside of (a_i + t·d_i − bound_i)², i.e. A·t² + B·t + C.
    const Scalar tm = Scalar(0.5) * (t0 + t1);
    Scalar qa = 0;
    Scalar qb = 0;
    for (int i = 0; i < 3; ++i) {
      const Scalar x = a_box[i] + tm * d[i];
      Scalar bound;
      if (x > half_extents[i]) {
        bound = half_extents[i];
      } else if (x < -half_extents[i]) {
        bound = -half_extents[i];
      } else {
        continue;
      }
      const Scalar e = a_box[i] - bound;
      qa += d[i] * d[i];
      qb += 2 * d[i] * e;
    }
    Scalar t = t0;
    if (qa > 0) t = std::clamp(-qb / (2 * qa), t0, t1);
    best = std::min({best, pointBoxDistance<Scalar>(a_box + t * d, half_extents),
                     pointBoxDistance<Scalar>(a_box + t0 * d, half_extents),
                     pointBoxDistance<Scalar>(a_box + t1 * d, half_extents)});
  }
  return best;
}

/// Distance (metres) between the surfaces of capsule c and a box of edge lengths `size`
/// posed at `T_frame_box` (c in the same frame): the exact segment–box distance minus the
/// capsule radius. Positive when apart; when they overlap the value is negative but not a
/// penetration depth (it bottoms out at −radius once the capsule's axis touches the box).
template <typename Scalar>
Scalar capsuleBoxDistance(
    const CapsuleT<Scalar>& c, const Eigen::Matrix<Scalar, 3, 1>& size,
    const Eigen::Transform<Scalar, 3, Eigen::Isometry>& T_frame_box) noexcept {
  const Eigen::Transform<Scalar, 3, Eigen::Isometry> T_box_frame = T_frame_box.inverse();
  return segmentBoxDistance<Scalar>(T_box_frame * c.a, T_box_frame * c.b, Scalar(0.5) * size) -
         c.radius;
}

/// True when p lies inside or on capsule c, computed exactly as the filter kernels do (float,
/// no FMA): t = clamp(((p−a)·d)·(1/|d|²), 0, 1), inside ⇔ |(p−a) − t·d|² <= r². Non-finite
/// points are never inside.
bool pointInCapsule(const Capsule& c, float x, float y, float z) noexcept;

/// Removes from `points` (in place, keeping the order of the rest) every point inside or on
/// the surface of any of the `count` capsules (same frame as the points), with the test of
/// `pointInCapsule`. Returns the number removed. Non-finite points are kept. AVX2 where the
/// CPU has it (runtime dispatch), otherwise scalar; the result equals
/// `removePointsInCapsulesReference` exactly. Not thread-safe on the same cloud.
/// `tags`, when given and of the points' size, is one value per point (e.g. its pixel)
/// compacted alongside, so it still names the kept points afterwards; of another size it is
/// left alone.
std::size_t removePointsInCapsules(PointsSoA& points, const Capsule* capsules, std::size_t count,
                                   std::vector<std::uint32_t>* tags = nullptr) noexcept;

/// `removePointsInCapsules` for a vector of capsules.
inline std::size_t removePointsInCapsules(PointsSoA& points,
                                          const std::vector<Capsule>& capsules) noexcept {
  return removePointsInCapsules(points, capsules.data(), capsules.size());
}

/// Plain scalar reference of `removePointsInCapsules`; identical result.
std::size_t removePointsInCapsulesReference(PointsSoA& points, const Capsule* capsules,
                                            std::size_t count,
                                            std::vector<std::uint32_t>* tags = nullptr) noexcept;

namespace detail {
/// `removePointsInCapsules` without the AVX2 kernel (the path of a CPU without AVX2), exposed
/// so that tests check it on any machine.
std::size_t removePointsInCapsulesPortable(PointsSoA& points, const Capsule* capsules,
                                           std::size_t count,
                                           std::vector<std::uint32_t>* tags = nullptr) noexcept;
}  // namespace detail

}  // namespace dangermap::kernels
