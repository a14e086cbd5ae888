#pragma once
/// @file
/// An Embree BVH over axis-aligned voxel boxes and the ray query the free-space backend
/// needs: which boxes does each segment cross (every box reported once per query).

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <vector>

#include "dangermap/kernels/types.hpp"

namespace dangermap::kernels {

/// A segment from `origin` to `end` in the base frame.
struct Segment {
  Eigen::Vector3f origin;
  Eigen::Vector3f end;
};

/// Embree scene of voxel boxes. Build once per set of keys; queries are thread-safe on a
/// built scene. Owns its Embree device unless one is shared through the constructor.
class VoxelBoxScene {
 public:
  VoxelBoxScene();
  ~VoxelBoxScene();
  VoxelBoxScene(const VoxelBoxScene&) = delete;
  VoxelBoxScene& operator=(const VoxelBoxScene&) = delete;

  /// Rebuilds the BVH over the boxes of `keys` at `resolution` (metres).
  void build(const std::vector<VoxelKey>& keys, double resolution);

  /// Number of boxes in the scene.
  std::size_t size() const noexcept;

  /// For every segment, marks (crossed[i] = 1) each box i it intersects in the open
  /// interval from its origin to its end; `crossed` is resized to size() and not cleared
  /// of earlier marks. A box containing a segment's end point is still reported; callers
  /// that give occupied endpoints precedence remove those. Thread-safe for disjoint
  /// `crossed` arrays.
  void markCrossed(const std::vector<Segment>& segments, std::vector<std::uint8_t>& crossed) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dangermap::kernels
