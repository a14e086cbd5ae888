#pragma once
/// @file
/// An immutable, consistent view of the danger map for planners and the reflex monitor.

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <limits>
#include <memory>
#include <mutex>
#include <vector>

#include "dangermap/engine/config.hpp"
#include "dangermap/engine/voxel_grid.hpp"
#include "dangermap/kernels/ray_traversal.hpp"

namespace dangermap::engine {

/// Read-only map state shared by the live map and its snapshots: the grid plus, per camera,
/// the stamp of its latest integrated frame.
class MapReader {
 public:
  explicit MapReader(const MapConfig& config);

  /// The map's configuration.
  const MapConfig& config() const noexcept { return config_; }
  /// Voxel edge, metres.
  double resolution() const noexcept { return grid_.resolution(); }
  /// The voxel containing point p (base frame, metres).
  VoxelKey keyOf(const Eigen::Vector3d& p) const noexcept {
    return kernels::pointToKey(p, grid_.invResolution());
  }
  /// Centre of voxel k (base frame, metres).
  Eigen::Vector3d centreOf(const VoxelKey& k) const noexcept {
    return kernels::keyToPoint(k, grid_.resolution());
  }

  /// Danger cost of voxel k in [0, 0.999]; 0 where nothing was seen.
  float cost(const VoxelKey& k) const noexcept;
  /// Danger cost of the voxel containing p.
  float costAt(const Eigen::Vector3d& p) const noexcept { return cost(keyOf(p)); }
  /// Stamp of the last change of voxel k's cost; NaN when it has none.
  double lastUpdate(const VoxelKey& k) const noexcept;
  /// True when voxel k was occupied in the latest frame of some camera whose latest frame is
  /// at most `occupied_now_window_s` older than `now_s`.
  bool isOccupiedNow(const VoxelKey& k, double now_s) const noexcept;
  /// Same, at the stamp of the newest integrated frame.
  bool isOccupiedNow(const VoxelKey& k) const noexcept { return isOccupiedNow(k, latestStamp()); }

  /// Number of voxels with cost > 0.
  std::size_t costedCount() const noexcept;
  /// Calls f(const VoxelKey&, float cost) for every voxel with cost > 0 (block order).
  template <typename F>
  void forEachCosted(F&& f) const {
    grid_.forEachBlock([&](const VoxelBlock& b) {
      for (int w = 0; w < kBlockVoxels / 64; ++w) {
        std::uint64_t bits = b.costed_bits[w];
        while (bits) {
          const int i = w * 64 + __builtin_ctzll(bits);
          bits &= bits - 1;
          f(voxelKeyOf(b.key, i), b.cost[i]);
        }
      }
    });
  }
  /// Keys occupied now (see isOccupiedNow) at `now_s`, in block order.
  std::vector<VoxelKey> occupiedNowKeys(double now_s) const;
  /// Same, at the newest integrated stamp.
  std::vector<VoxelKey> occupiedNowKeys() const { return occupiedNowKeys(latestStamp()); }

  /// A voxel crossed by a segment, with the length inside it and its cost.
  struct CostedSpan {
    VoxelKey key;
    double length_m;
    float cost;
  };
  /// Every voxel the segment a → b passes through, with the length inside each and the
  /// voxel's cost (the terms of the paper's Eq. 4). Appends to `out`.
  void segmentSpans(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                    std::vector<CostedSpan>& out) const;
  /// Σ over the voxels the segment crosses of D·C_voxel: the danger part of Eq. 4 for one
  /// segment (the length part is |b − a|).
  double segmentDanger(const Eigen::Vector3d& a, const Eigen::Vector3d& b) const;

  /// Newest integrated frame stamp over all cameras; −inf before the first frame.
  double latestStamp() const noexcept { return latest_stamp_s_; }
  /// Stamp of camera c's latest integrated frame; −inf if none.
  double cameraStamp(int c) const noexcept {
    return (c >= 0 && c < 32) ? camera_stamp_s_[c] : -std::numeric_limits<double>::infinity();
  }
  /// Blocks and bytes held.
  std::size_t blockCount() const noexcept { return grid_.blockCount(); }
  std::size_t memoryBytes() const noexcept { return grid_.memoryBytes(); }
  /// The underlying grid (read-only).
  const VoxelGrid& grid() const noexcept { return grid_; }

 protected:
  std::uint32_t freshCameraMask(double now_s) const noexcept;

  MapConfig config_;
  VoxelGrid grid_;
  kernels::Grid ray_grid_;
  std::array<double, 32> camera_stamp_s_;
  double latest_stamp_s_;
};

/// An immutable copy of the map at one instant. Cheap to take (blocks are shared and
/// copied on write by the live map) and safe to read from any number of threads while
/// integration goes on. The occupied-now centres are gathered on the first call that needs
/// them (once, whichever thread asks first), so that a map published every frame pays for
/// them only when somebody reads them.
class Snapshot : public MapReader {
 public:
  explicit Snapshot(const MapReader& state, std::uint64_t sequence);

  /// Increments with every published snapshot of a map.
  std::uint64_t sequence() const noexcept { return sequence_; }

  /// Centres of the voxels occupied now (at the snapshot's stamp), base frame, in
  /// occupiedNowKeys(latestStamp()) order.
  const std::vector<Eigen::Vector3f>& occupiedNowCentres() const;
  /// The nearest occupied-now voxel centre to p: its distance (metres, +inf when there is
  /// none) and index into occupiedNowCentres().
  std::pair<double, std::int64_t> nearestOccupiedNow(const Eigen::Vector3d& p) const;
  /// The nearest occupied-now voxel centre to the capsule a–b of radius r: the distance from
  /// the centre to the capsule surface (negative inside; +inf when none) and its index.
  std::pair<double, std::int64_t> nearestOccupiedNowToCapsule(const Eigen::Vector3d& a,
                                                              const Eigen::Vector3d& b,
                                                              double radius) const;

 private:
  std::uint64_t sequence_;
  mutable std::once_flag centres_once_;
  mutable std::vector<Eigen::Vector3f> occupied_now_centres_;
};

}  // namespace dangermap::engine
