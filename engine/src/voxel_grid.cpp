#include "dangermap/engine/voxel_grid.hpp"

#include "dangermap/error.hpp"

namespace dangermap::engine {
namespace {

std::size_t hashBlock(const BlockKey& b) noexcept {
  std::uint64_t h = static_cast<std::uint32_t>(b.x) * 0x9E3779B97F4A7C15ull;
  h ^= static_cast<std::uint32_t>(b.y) * 0xC2B2AE3D27D4EB4Full;
  h ^= static_cast<std::uint32_t>(b.z) * 0x165667B19E3779F9ull;
  return static_cast<std::size_t>(h ^ (h >> 31));
}

}  // namespace

VoxelGrid::VoxelGrid(double resolution_m)
    : resolution_(resolution_m), inv_resolution_(1.0 / resolution_m) {
  if (!(resolution_m > 0.0))
    throw makeError("VoxelGrid: resolution must be > 0, got ", resolution_m);
  rehash(64);
}

std::size_t VoxelGrid::slotOf(const BlockKey& b) const noexcept {
  std::size_t s = hashBlock(b) & mask_;
  while (true) {
    const Slot& e = table_[s];
    if (e.index < 0 || e.key == b) return s;
    s = (s + 1) & mask_;
  }
}

void VoxelGrid::rehash(std::size_t capacity) {
  table_.assign(capacity, Slot{});
  mask_ = capacity - 1;
  for (std::size_t i = 0; i < blocks_.size(); ++i) {
    const BlockKey& key = blocks_[i]->key;
    table_[slotOf(key)] = {key, static_cast<std::int32_t>(i)};
  }
}

const VoxelBlock* VoxelGrid::findBlock(const BlockKey& b) const noexcept {
  const std::int32_t i = table_[slotOf(b)].index;
  return i < 0 ? nullptr : blocks_[i].get();
}

VoxelBlock* VoxelGrid::mutableBlockIfExists(const BlockKey& b) {
  const std::int32_t i = table_[slotOf(b)].index;
  if (i < 0) return nullptr;
  auto& ptr = blocks_[i];
  // Copy on write: another grid (a snapshot) still reads this block.
  if (ptr.use_count() > 1) ptr = std::make_shared<VoxelBlock>(*ptr);
  return ptr.get();
}

VoxelBlock& VoxelGrid::mutableBlock(const BlockKey& b) {
  if (VoxelBlock* existing = mutableBlockIfExists(b)) return *existing;
  if ((blocks_.size() + 1) * 2 > table_.size()) rehash(table_.size() * 2);
  auto block = std::make_shared<VoxelBlock>();
  block->key = b;
  blocks_.push_back(std::move(block));
  table_[slotOf(b)] = {b, static_cast<std::int32_t>(blocks_.size() - 1)};
  return *blocks_.back();
}

void VoxelGrid::removeEmptyBlocks() {
  std::size_t kept = 0;
  for (std::size_t i = 0; i < blocks_.size(); ++i) {
    if (!blocks_[i]->empty()) blocks_[kept++] = std::move(blocks_[i]);
  }
  if (kept == blocks_.size()) return;
  blocks_.resize(kept);
  std::size_t capacity = 64;
  while (capacity < blocks_.size() * 2) capacity *= 2;
  rehash(capacity);
}

std::size_t VoxelGrid::memoryBytes() const noexcept {
  return blocks_.size() * (sizeof(VoxelBlock) + sizeof(std::shared_ptr<VoxelBlock>) + 32) +
         table_.size() * sizeof(Slot);
}

}  // namespace dangermap::engine
