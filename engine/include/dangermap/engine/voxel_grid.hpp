#pragma once
/// @file
/// The hashed voxel grid: 4³-voxel blocks in an open-addressing hash table, memory
/// proportional to the blocks touched. Blocks are shared between the live grid and its
/// snapshots and copied on write, so a snapshot is a cheap, immutable view.

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "dangermap/kernels/types.hpp"

namespace dangermap::engine {

using kernels::VoxelKey;

/// Edge length of a block in voxels. 4 rather than 8: the danger map holds surfaces, and on
/// the rig 4³ blocks take about half the memory of 8³ (compare_mapping: 295 vs 571 KiB).
inline constexpr int kBlockSide = 4;
/// log2(kBlockSide).
inline constexpr int kBlockShift = 2;
/// Voxels per block.
inline constexpr int kBlockVoxels = kBlockSide * kBlockSide * kBlockSide;

/// Index of a block: voxel key >> kBlockShift on each axis (arithmetic shift, so negative keys
/// work).
using BlockKey = VoxelKey;

/// The block that holds voxel `k`.
inline BlockKey blockOf(const VoxelKey& k) noexcept {
  return {k.x >> kBlockShift, k.y >> kBlockShift, k.z >> kBlockShift};
}
/// Linear index of voxel `k` inside its block (x fastest).
inline int voxelIndexInBlock(const VoxelKey& k) noexcept {
  constexpr int m = kBlockSide - 1;
  return (k.x & m) | ((k.y & m) << kBlockShift) | ((k.z & m) << (2 * kBlockShift));
}
/// The voxel key of linear index `i` in block `b`.
inline VoxelKey voxelKeyOf(const BlockKey& b, int i) noexcept {
  constexpr int m = kBlockSide - 1;
  // Multiplication, not a left shift: block indices are negative below the origin.
  return {b.x * kBlockSide + (i & m), b.y * kBlockSide + ((i >> kBlockShift) & m),
          b.z * kBlockSide + (i >> (2 * kBlockShift))};
}

/// The per-voxel layers of one block, as structure of arrays.
struct VoxelBlock {
  BlockKey key;                                       ///< which block this is
  std::array<float, kBlockVoxels> cost{};             ///< danger cost in (0, 1]; 0 = not costed
  double epoch_s = 0.0;                               ///< time origin of `update_offset_s`
  std::array<float, kBlockVoxels> update_offset_s{};  ///< last cost change − epoch_s
  std::array<std::uint16_t, kBlockVoxels> occupied_cameras{};  ///< bit c: occupied in camera
                                                               ///< c's latest frame
  std::array<std::uint64_t, kBlockVoxels / 64> costed_bits{};  ///< bit i: cost[i] > 0
  int costed_count = 0;                                        ///< voxels with cost > 0
  int occupied_count = 0;  ///< voxels with any occupied_cameras bit

  bool empty() const noexcept { return costed_count == 0 && occupied_count == 0; }
  /// Stamp of voxel i's last cost change.
  double lastUpdate(int i) const noexcept { return epoch_s + update_offset_s[i]; }
  /// Records stamp_s as voxel i's last cost change. Offsets are floats from a per-block
  /// epoch, moved forward when they grow past 256 s so that they resolve better than 0.1 ms.
  void setLastUpdate(int i, double stamp_s) noexcept {
    constexpr double kRebaseAfterS = 256.0;
    double off = stamp_s - epoch_s;
    if (off > kRebaseAfterS || off < -kRebaseAfterS) {
      const auto shift = static_cast<float>(stamp_s - epoch_s);
      for (auto& o : update_offset_s) o -= shift;
      epoch_s = stamp_s;
      off = 0.0;
    }
    update_offset_s[i] = static_cast<float>(off);
  }
  bool isCosted(int i) const noexcept { return (costed_bits[i >> 6] >> (i & 63)) & 1u; }
  void setCostedBit(int i, bool on) noexcept {
    const std::uint64_t bit = std::uint64_t{1} << (i & 63);
    costed_bits[i >> 6] = on ? (costed_bits[i >> 6] | bit) : (costed_bits[i >> 6] & ~bit);
  }
};

/// Hashed grid of VoxelBlocks. Copying a grid is shallow (blocks are shared); mutation
/// through `mutableBlock` copies a block first when another grid still shares it. Not
/// thread-safe for writers, with one exception: `mutableBlockIfExists` may be called from
/// several threads at once for distinct blocks while no block is created or removed (the
/// hash table holds the block keys, so a lookup never reads another block). A grid that is
/// never mutated may be read from any thread.
class VoxelGrid {
 public:
  /// An empty grid at `resolution_m` (> 0).
  explicit VoxelGrid(double resolution_m = 0.05);

  double resolution() const noexcept { return resolution_; }
  double invResolution() const noexcept { return inv_resolution_; }

  /// The block with key `b`, or null.
  const VoxelBlock* findBlock(const BlockKey& b) const noexcept;
  /// The block holding voxel `k`, or null.
  const VoxelBlock* findBlockOfVoxel(const VoxelKey& k) const noexcept {
    return findBlock(blockOf(k));
  }

  /// The block `b` for writing: created empty when missing, copied when shared.
  VoxelBlock& mutableBlock(const BlockKey& b);
  /// The block `b` for writing if it exists (copied when shared), else null.
  VoxelBlock* mutableBlockIfExists(const BlockKey& b);

  /// Drops blocks with no costed and no occupied voxel.
  void removeEmptyBlocks();

  /// Number of blocks.
  std::size_t blockCount() const noexcept { return blocks_.size(); }
  /// Bytes held by blocks and the hash table (shared blocks counted in full).
  std::size_t memoryBytes() const noexcept;

  /// Calls f(const VoxelBlock&) for every block.
  template <typename F>
  void forEachBlock(F&& f) const {
    for (const auto& b : blocks_) f(*b);
  }

 private:
  std::size_t slotOf(const BlockKey& b) const noexcept;
  void rehash(std::size_t capacity);

  double resolution_;
  double inv_resolution_;
  std::vector<std::shared_ptr<VoxelBlock>> blocks_;
  struct Slot {
    BlockKey key{0, 0, 0};
    std::int32_t index = -1;  // into blocks_; -1 empty
  };
  std::vector<Slot> table_;  // open addressing, linear probing
  std::size_t mask_ = 0;
};

}  // namespace dangermap::engine
