#pragma once
/// @file
/// The mutable danger map: per-voxel cost (Eq. 1), last-update time and the "occupied now"
/// layer, updated a frame at a time by the Integrator.

#include <memory>
#include <mutex>
#include <vector>

#include "dangermap/engine/snapshot.hpp"

namespace dangermap::engine {

/// The cube of voxels in which costed voxels can exist (the crop region), with direct-mapped
/// per-voxel flags so that ray casting tests "is this voxel costed?" with one load.
class WorkspaceIndex {
 public:
  WorkspaceIndex() = default;
  /// Covers every voxel that has a point of [lo, hi] (base frame) in it.
  WorkspaceIndex(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, double resolution);

  bool valid() const noexcept { return !costed_.empty(); }
  /// True when k lies in the cube.
  bool contains(const VoxelKey& k) const noexcept {
    return static_cast<std::uint32_t>(k.x - min_.x) < static_cast<std::uint32_t>(nx_) &&
           static_cast<std::uint32_t>(k.y - min_.y) < static_cast<std::uint32_t>(ny_) &&
           static_cast<std::uint32_t>(k.z - min_.z) < static_cast<std::uint32_t>(nz_);
  }
  /// Linear index of k (must be contained).
  std::size_t index(const VoxelKey& k) const noexcept {
    return static_cast<std::size_t>(k.x - min_.x) +
           static_cast<std::size_t>(nx_) *
               (static_cast<std::size_t>(k.y - min_.y) +
                static_cast<std::size_t>(ny_) * static_cast<std::size_t>(k.z - min_.z));
  }
  /// Key of linear index i (< cellCount()). Divides by multiplying with precomputed
  /// reciprocals (exact for every index below 2^28), not with integer division.
  VoxelKey key(std::size_t i) const noexcept {
    const auto n = static_cast<std::uint64_t>(i);
    const std::uint64_t yz = (n * div_x_.mul) >> div_x_.shift;  // i / nx
    const std::uint64_t z = (yz * div_y_.mul) >> div_y_.shift;  // i / (nx·ny)
    const auto x = static_cast<std::int32_t>(n - yz * static_cast<std::uint64_t>(nx_));
    const auto y = static_cast<std::int32_t>(yz - z * static_cast<std::uint64_t>(ny_));
    return {min_.x + x, min_.y + y, min_.z + static_cast<std::int32_t>(z)};
  }
  std::size_t cellCount() const noexcept { return costed_.size(); }
  /// 1 where the voxel has cost > 0.
  const std::uint8_t* costedFlags() const noexcept { return costed_.data(); }
  void setCosted(const VoxelKey& k, bool on) noexcept {
    if (contains(k)) costed_[index(k)] = on ? 1 : 0;
  }
  VoxelKey minKey() const noexcept { return min_; }
  int nx() const noexcept { return nx_; }
  int ny() const noexcept { return ny_; }
  int nz() const noexcept { return nz_; }

 private:
  /// floor(n / d) = (n·mul) >> shift for every n < 2^28 (Granlund–Montgomery).
  struct Divisor {
    std::uint64_t mul = 1;
    unsigned shift = 0;
    static Divisor of(std::uint32_t d) noexcept;
  };
  VoxelKey min_;
  int nx_ = 0, ny_ = 0, nz_ = 0;
  Divisor div_x_, div_y_;
  std::vector<std::uint8_t> costed_;
};

/// What one frame changes in the map; produced by the integrator's parallel stage.
struct FrameUpdate {
  int camera_id = 0;
  double stamp_s = 0.0;
  std::vector<VoxelKey> occupied;       ///< unique endpoint voxels of the frame
  std::vector<VoxelKey> observed_free;  ///< costed voxels a ray crossed, not occupied
};

/// Counts from applying one FrameUpdate.
struct ApplyStats {
  std::size_t reset = 0;    ///< voxels set to the occupied cost
  std::size_t decayed = 0;  ///< observed-free voxels decayed by Eq. 1
  std::size_t removed = 0;  ///< voxels whose cost reached 0
  std::size_t held = 0;     ///< costed voxels not observed (held, or decayed if configured)
};

/// The live danger map. One writer (the Integrator); readers take snapshots.
class DangerMap : public MapReader {
 public:
  /// Throws dangermap::Error for an invalid config.
  explicit DangerMap(const MapConfig& config);

  /// Restricts costed voxels to the voxels of the box [lo, hi] (the crop region) and turns
  /// on the direct-mapped workspace index. Call before the first frame.
  void setWorkspace(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi);
  /// The workspace index (invalid when no workspace was set).
  const WorkspaceIndex& workspace() const noexcept { return workspace_; }

  /// True when voxel k has cost > 0 (fast through the workspace index when valid).
  bool isCosted(const VoxelKey& k) const noexcept;

  /// Applies one frame: occupied → occupied_cost; observed free → Eq. 1 with the voxel's own
  /// Δt (capped at hold_gap_s); others held (or decayed when decay_unobserved). Updates the
  /// occupied-now layer of the frame's camera. Not thread-safe (single writer).
  ApplyStats apply(const FrameUpdate& update);

  /// Updates with at least this many occupied and observed-free keys together are split
  /// over the calling arena's threads by block (the same map as one thread, see applySplit);
  /// smaller ones run on the calling thread.
  static constexpr std::size_t kParallelApplyKeys = 4096;

  /// Sets a voxel's cost directly (tests, tools, loading a saved map); 0 removes it.
  void setCost(const VoxelKey& k, float cost, double stamp_s);

  /// Publishes a snapshot of the current state; readers get it from latestSnapshot().
  std::shared_ptr<const Snapshot> publish();
  /// The newest published snapshot (null before the first publish). Thread-safe.
  std::shared_ptr<const Snapshot> latestSnapshot() const;

  /// Keys whose cost or occupancy changed since the last call (for the OctoMap mirror).
  std::vector<VoxelKey> drainChangedKeys();
  /// Turns change tracking on or off (off by default, so an unmirrored map does not grow a
  /// change list).
  void setTrackChanges(bool on) { track_changes_ = on; }

 private:
  // Voxels to decay by Eq. 1 in one pass of the vectorised kernel: their costs and Δt, and
  // where they live.
  struct DecayBatch {
    std::vector<float> cost, dt;
    std::vector<VoxelBlock*> block;
    std::vector<int> index;
    void clear() noexcept;
    void add(VoxelBlock* b, int i, float dt_s);
  };
  // Adds voxel k of block b to `batch` when it is costed and was last updated before
  // stamp_s (Δt capped at hold_gap_s): what an observed-free voxel gets.
  void addObservedFree(VoxelBlock* b, const VoxelKey& k, double stamp_s, DecayBatch& batch) const;
  // Decays the batch and writes the costs back at stamp_s; returns how many reached 0.
  std::size_t applyDecay(DecayBatch& batch, double stamp_s);
  // Clears the camera's occupied-now bit of voxel i of block b; true when it was set.
  static bool clearOccupied(VoxelBlock& b, int i, std::uint16_t camera_bit) noexcept;
  void setCostInBlock(VoxelBlock& b, int i, const VoxelKey& k, float c, double stamp_s);
  // Voxel k of block b occupied in the frame of the camera with bit `camera_bit`: its cost reset
  // to occupied_cost at stamp_s, and the camera's occupied-now bit set.
  void setOccupied(VoxelBlock& b, const VoxelKey& k, std::uint16_t camera_bit, double stamp_s);
  void decayUnobserved(double stamp_s, ApplyStats& stats);
  // apply()'s last steps, after the frame's own voxels: unobserved decay (when configured),
  // the stamps, the held count, and dropping blocks left empty.
  void finishApply(const FrameUpdate& u, ApplyStats& stats);
  // apply() over the calling arena's threads: the blocks are dealt to a few owners (by block
  // row), each owner updates its own; blocks the frame creates are created and set
  // afterwards, on the calling thread.
  ApplyStats applySplit(const FrameUpdate& u);
  void noteChanged(const VoxelKey& k);

  // The blocks one apply() has looked up, by the block's index in the workspace's box of
  // blocks: an entry is current when its stamp is the apply's. A block stays where it is
  // until the apply ends (removeEmptyBlocks), so a looked-up pointer holds for the apply.
  struct BlockTableEntry {
    std::uint32_t stamp = 0;
    VoxelBlock* block = nullptr;
  };
  // Up to this many entries (16 bytes each); a larger workspace looks its blocks up as before.
  static constexpr std::size_t kMaxBlockTable = std::size_t{1} << 16;
  // The entry of block b, or null when b lies outside the table.
  BlockTableEntry* blockTableEntry(const BlockKey& b) noexcept;
  // A new apply's stamp (after a wrap, every entry cleared first).
  std::uint32_t nextBlockTableStamp() noexcept;
  // Block b for writing if it exists, looked up once per stamp through its entry e.
  VoxelBlock* tableBlockIfExists(BlockTableEntry& e, const BlockKey& b, std::uint32_t stamp);
  std::vector<BlockTableEntry> block_table_;
  std::uint32_t block_table_stamp_ = 0;
  BlockKey block_table_min_{};
  int block_table_nx_ = 0, block_table_ny_ = 0, block_table_nz_ = 0;

  WorkspaceIndex workspace_;
  std::array<std::vector<VoxelKey>, 32> camera_occupied_;
  std::vector<VoxelKey> changed_;
  std::vector<std::uint8_t> changed_flag_;  // per workspace cell, dedups changed_
  bool track_changes_ = false;
  DecayBatch decay_batch_;
  std::vector<std::vector<std::uint32_t>> split_lists_;  // applySplit: key indices by owner
  std::uint64_t sequence_ = 0;
  mutable std::mutex snapshot_mutex_;
  std::shared_ptr<const Snapshot> latest_;
};

}  // namespace dangermap::engine
