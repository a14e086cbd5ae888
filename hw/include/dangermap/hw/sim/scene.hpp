#pragma once
/// @file
/// A ray-traceable scene of simple solids (boxes, spheres, capsules, finite planes) for the
/// simulated depth cameras. Solids live in the robot base frame (z up, metres). Ray queries
/// go through an Embree BVH and are refined in double precision against the analytic solid,
/// so hit distances are exact to rounding (≈1e-12 m), not to Embree's float precision.

#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>

namespace dangermap::hw::sim {

/// Identifier of a solid in a Scene: dense, assigned in insertion order from 0.
using SolidId = std::uint32_t;

/// The kinds of solid a Scene holds. Each is described in its own local frame
/// (`T_base_solid` maps solid coordinates into the base frame).
enum class SolidKind {
  kBox,      ///< box centred on the local origin, edges along the local axes
  kSphere,   ///< sphere centred on the local origin
  kCapsule,  ///< segment along local z from −length/2 to +length/2, swept by a radius
  kPlane,    ///< finite two-sided rectangle in the local xy plane, centred on the origin
};

/// Result of one ray query.
struct RayHit {
  bool hit = false;                                    ///< whether any solid was hit
  double t = std::numeric_limits<double>::infinity();  ///< hit = origin + t·direction
  SolidId solid = 0;                                   ///< the solid hit (valid when `hit`)
};

/// Pose of a capsule whose axis runs from `a_base` to `b_base`: origin at the midpoint,
/// local z along b − a (the other axes are an arbitrary completion). Throws Error when the
/// points coincide or are not finite.
Eigen::Isometry3d segmentPose(const Eigen::Vector3d& a_base, const Eigen::Vector3d& b_base);

namespace detail {
struct SceneImpl;
}  // namespace detail

/// An Embree scene of simple solids in the robot base frame.
///
/// Editing (`add*`, `setPose`) records changes; `commit()` applies them and rebuilds only
/// what changed (the moved solids' bounds and the small top-level BVH). Queries and
/// renderers always see the state of the last commit. Thread-safety: any number of threads
/// may query or render a committed scene at once; editing and `commit()` must not run
/// concurrently with queries, renders or each other.
class Scene {
 public:
  /// An empty, committed scene with its own Embree device. Throws Error if Embree fails.
  Scene();
  /// Releases the Embree device, scene and geometries.
  ~Scene();
  /// Moves the solids and Embree handles; `other` may then only be destroyed or assigned.
  Scene(Scene&& other) noexcept;
  /// Moves the solids and Embree handles; `other` may then only be destroyed or assigned.
  Scene& operator=(Scene&& other) noexcept;
  Scene(const Scene&) = delete;             ///< not copyable (owns Embree handles)
  Scene& operator=(const Scene&) = delete;  ///< not copyable (owns Embree handles)

  /// Adds a box of edge lengths `size_m` (metres, local x/y/z) centred at `T_base_solid`.
  /// Throws Error for non-positive or non-finite sizes or a non-rigid pose.
  SolidId addBox(const Eigen::Vector3d& size_m, const Eigen::Isometry3d& T_base_solid);

  /// Adds an axis-aligned box spanning [min_base, max_base] (base frame, metres).
  /// Throws Error unless min < max on every axis.
  SolidId addAxisAlignedBox(const Eigen::Vector3d& min_base, const Eigen::Vector3d& max_base);

  /// Adds a sphere of `radius_m` centred at `centre_base`. Throws Error if radius ≤ 0.
  SolidId addSphere(double radius_m, const Eigen::Vector3d& centre_base);

  /// Adds a capsule of `radius_m` whose axis is `length_m` long (between the centres of its
  /// hemispherical caps), along local z of `T_base_solid` (see `segmentPose`).
  /// Throws Error if radius ≤ 0 or length < 0.
  SolidId addCapsule(double radius_m, double length_m, const Eigen::Isometry3d& T_base_solid);

  /// Adds a finite two-sided rectangle of `size_x_m` × `size_y_m` in the local xy plane of
  /// `T_base_solid` (its normal is local z). Throws Error for non-positive sizes.
  SolidId addPlane(double size_x_m, double size_y_m, const Eigen::Isometry3d& T_base_solid);

  /// Moves solid `id` to `T_base_solid` (takes effect at the next commit). For a sphere
  /// only the translation matters. Throws Error for an unknown id or a non-rigid pose.
  void setPose(SolidId id, const Eigen::Isometry3d& T_base_solid);

  /// The latest pose given for solid `id` (committed or not). Throws Error for unknown ids.
  Eigen::Isometry3d pose(SolidId id) const;

  /// The kind of solid `id`. Throws Error for unknown ids.
  SolidKind kind(SolidId id) const;

  /// Number of solids added so far (committed or not).
  std::size_t size() const noexcept;

  /// Whether edits are waiting for `commit()`.
  bool hasPendingChanges() const noexcept;

  /// Applies pending edits: commits the new and moved solids' geometry and rebuilds the
  /// top-level BVH. A no-op without pending edits. Throws Error if Embree reports an error.
  void commit();

  /// First hit of the ray origin + t·direction, t in [0, t_max], in the committed scene
  /// (Embree traversal, then an exact double-precision intersection with the solid found).
  /// `direction` need not be unit; t is in units of its length. Thread-safe.
  RayHit intersect(const Eigen::Vector3d& origin_base, const Eigen::Vector3d& direction_base,
                   double t_max = std::numeric_limits<double>::infinity()) const noexcept;

  /// The same query by brute force over every committed solid, without Embree: the plain
  /// reference the Embree paths are tested against. Thread-safe.
  RayHit intersectReference(const Eigen::Vector3d& origin_base,
                            const Eigen::Vector3d& direction_base,
                            double t_max = std::numeric_limits<double>::infinity()) const noexcept;

  /// Internal state for the renderers of this library; not part of the public API.
  const detail::SceneImpl& impl() const noexcept { return *impl_; }

 private:
  SolidId addSolid(SolidKind kind, const Eigen::Vector3d& shape,
                   const Eigen::Isometry3d& T_base_solid);

  std::unique_ptr<detail::SceneImpl> impl_;
};

}  // namespace dangermap::hw::sim
