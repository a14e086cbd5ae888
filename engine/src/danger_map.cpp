#include "dangermap/engine/danger_map.hpp"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <climits>
#include <cmath>

#include "dangermap/error.hpp"
#include "dangermap/kernels/decay.hpp"

namespace dangermap::engine {

WorkspaceIndex::WorkspaceIndex(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi,
                               double resolution) {
  const double inv = 1.0 / resolution;
  min_ = kernels::pointToKey(lo, inv);
  const VoxelKey max = kernels::pointToKey(hi, inv);
  nx_ = max.x - min_.x + 1;
  ny_ = max.y - min_.y + 1;
  nz_ = max.z - min_.z + 1;
  if (nx_ <= 0 || ny_ <= 0 || nz_ <= 0) {
    throw makeError("WorkspaceIndex: empty box [", lo.transpose(), "] .. [", hi.transpose(), "]");
  }
  const double cells = double(nx_) * ny_ * nz_;
  if (cells > 256.0 * 1024 * 1024) {
    throw makeError("WorkspaceIndex: box of ", nx_, "x", ny_, "x", nz_,
                    " voxels is too large for a direct-mapped index (max 2^28 cells)");
  }
  costed_.assign(static_cast<std::size_t>(cells), 0);
  div_x_ = Divisor::of(static_cast<std::uint32_t>(nx_));
  div_y_ = Divisor::of(static_cast<std::uint32_t>(ny_));
}

WorkspaceIndex::Divisor WorkspaceIndex::Divisor::of(std::uint32_t d) noexcept {
  // With l = ceil(log2 d) and N = 28 numerator bits, mul = floor(2^(N+l) / d) + 1 satisfies
  // mul·d − 2^(N+l) ≤ d ≤ 2^l, which makes the quotient exact; mul < 2^29, so n·mul < 2^57.
  unsigned l = 0;
  while ((std::uint64_t{1} << l) < d) ++l;
  Divisor out;
  out.shift = 28 + l;
  out.mul = (std::uint64_t{1} << out.shift) / d + 1;
  return out;
}

DangerMap::DangerMap(const MapConfig& config) : MapReader((config.validate(), config)) {}

void DangerMap::setWorkspace(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  if (costedCount() != 0) throw Error("DangerMap::setWorkspace: call before the first frame");
  workspace_ = WorkspaceIndex(lo, hi, resolution());
  changed_flag_.assign(workspace_.cellCount(), 0);
  const VoxelKey k0 = workspace_.minKey();
  const VoxelKey k1{k0.x + workspace_.nx() - 1, k0.y + workspace_.ny() - 1,
                    k0.z + workspace_.nz() - 1};
  block_table_min_ = blockOf(k0);
  const BlockKey b1 = blockOf(k1);
  block_table_nx_ = b1.x - block_table_min_.x + 1;
  block_table_ny_ = b1.y - block_table_min_.y + 1;
  block_table_nz_ = b1.z - block_table_min_.z + 1;
  const std::size_t entries = static_cast<std::size_t>(block_table_nx_) * block_table_ny_ *
                              static_cast<std::size_t>(block_table_nz_);
  block_table_.assign(entries <= kMaxBlockTable ? entries : 0, BlockTableEntry{});
  block_table_stamp_ = 0;
}

DangerMap::BlockTableEntry* DangerMap::blockTableEntry(const BlockKey& b) noexcept {
  const auto x = static_cast<std::uint32_t>(b.x - block_table_min_.x);
  const auto y = static_cast<std::uint32_t>(b.y - block_table_min_.y);
  const auto z = static_cast<std::uint32_t>(b.z - block_table_min_.z);
  if (block_table_.empty() || x >= static_cast<std::uint32_t>(block_table_nx_) ||
      y >= static_cast<std::uint32_t>(block_table_ny_) ||
      z >= static_cast<std::uint32_t>(block_table_nz_)) {
    return nullptr;
  }
  return &block_table_[x + static_cast<std::size_t>(block_table_nx_) *
                               (y + static_cast<std::size_t>(block_table_ny_) * z)];
}

std::uint32_t DangerMap::nextBlockTableStamp() noexcept {
  if (++block_table_stamp_ == 0) {  // wrapped: no entry may look current
    for (auto& e : block_table_) e = BlockTableEntry{};
    block_table_stamp_ = 1;
  }
  return block_table_stamp_;
}

VoxelBlock* DangerMap::tableBlockIfExists(BlockTableEntry& e, const BlockKey& b,
                                          std::uint32_t stamp) {
  if (e.stamp != stamp) {
    e.stamp = stamp;
    e.block = grid_.mutableBlockIfExists(b);
  }
  return e.block;
}

bool DangerMap::isCosted(const VoxelKey& k) const noexcept {
  if (workspace_.valid()) {
    return workspace_.contains(k) && workspace_.costedFlags()[workspace_.index(k)] != 0;
  }
  return cost(k) > 0.0f;
}

void DangerMap::noteChanged(const VoxelKey& k) {
  if (!track_changes_) return;
  if (workspace_.valid() && workspace_.contains(k)) {
    auto& flag = changed_flag_[workspace_.index(k)];
    if (flag) return;
    flag = 1;
  }
  changed_.push_back(k);
}

std::vector<VoxelKey> DangerMap::drainChangedKeys() {
  std::vector<VoxelKey> out;
  out.swap(changed_);
  if (workspace_.valid()) {
    for (const auto& k : out) {
      if (workspace_.contains(k)) changed_flag_[workspace_.index(k)] = 0;
    }
  }
  return out;
}

void DangerMap::setCostInBlock(VoxelBlock& b, int i, const VoxelKey& k, float c, double stamp_s) {
  const bool was = b.isCosted(i);
  const bool now = c > 0.0f;
  b.cost[i] = now ? c : 0.0f;
  b.setLastUpdate(i, stamp_s);
  if (was != now) {
    b.setCostedBit(i, now);
    b.costed_count += now ? 1 : -1;
    workspace_.setCosted(k, now);
  }
  noteChanged(k);
}

void DangerMap::setOccupied(VoxelBlock& b, const VoxelKey& k, std::uint16_t camera_bit,
                            double stamp_s) {
  const int i = voxelIndexInBlock(k);
  setCostInBlock(b, i, k, config_.occupied_cost, stamp_s);
  if (b.occupied_cameras[i] == 0) ++b.occupied_count;
  b.occupied_cameras[i] |= camera_bit;
}

void DangerMap::DecayBatch::clear() noexcept {
  cost.clear();
  dt.clear();
  block.clear();
  index.clear();
}

void DangerMap::DecayBatch::add(VoxelBlock* b, int i, float dt_s) {
  cost.push_back(b->cost[i]);
  dt.push_back(dt_s);
  block.push_back(b);
  index.push_back(i);
}

void DangerMap::addObservedFree(VoxelBlock* b, const VoxelKey& k, double stamp_s,
                                DecayBatch& batch) const {
  const int i = voxelIndexInBlock(k);
  if (!b->isCosted(i)) return;
  const double dt = stamp_s - b->lastUpdate(i);
  if (!(dt > 0.0)) return;  // already updated at this stamp (e.g. another camera)
  batch.add(b, i, static_cast<float>(std::min(dt, config_.hold_gap_s)));
}

std::size_t DangerMap::applyDecay(DecayBatch& batch, double stamp_s) {
  kernels::decayCosts(batch.cost.data(), batch.dt.data(), batch.cost.size(), config_.alpha,
                      config_.cost_floor);
  std::size_t removed = 0;
  for (std::size_t j = 0; j < batch.cost.size(); ++j) {
    VoxelBlock& b = *batch.block[j];
    const int i = batch.index[j];
    setCostInBlock(b, i, voxelKeyOf(b.key, i), batch.cost[j], stamp_s);
    if (batch.cost[j] == 0.0f) ++removed;
  }
  return removed;
}

bool DangerMap::clearOccupied(VoxelBlock& b, int i, std::uint16_t camera_bit) noexcept {
  if (!(b.occupied_cameras[i] & camera_bit)) return false;
  b.occupied_cameras[i] &= ~camera_bit;
  if (b.occupied_cameras[i] == 0) --b.occupied_count;
  return true;
}

void DangerMap::setCost(const VoxelKey& k, float c, double stamp_s) {
  if (!(c >= 0.0f && c <= 1.0f))
    throw makeError("DangerMap::setCost: cost must be in [0, 1], got ", c);
  if (c > 0.0f && workspace_.valid() && !workspace_.contains(k)) {
    throw makeError("DangerMap::setCost: voxel (", k.x, ", ", k.y, ", ", k.z,
                    ") lies outside the workspace");
  }
  if (c == 0.0f) {
    if (VoxelBlock* b = grid_.mutableBlockIfExists(blockOf(k))) {
      setCostInBlock(*b, voxelIndexInBlock(k), k, 0.0f, stamp_s);
    }
    return;
  }
  setCostInBlock(grid_.mutableBlock(blockOf(k)), voxelIndexInBlock(k), k, c, stamp_s);
}

namespace {

// Which of kApplyOwners owners a block goes to when an update is split: by the sum of its
// y and z block indices. A block's whole x-row of blocks has one owner, so two owners never
// write the same cache line of the workspace's per-cell flags (rows of x); floors, table
// tops and walls still spread over all owners.
constexpr std::uint32_t kApplyOwners = 8;
inline std::uint32_t blockOwner(const BlockKey& b) noexcept {
  return (static_cast<std::uint32_t>(b.y) + static_cast<std::uint32_t>(b.z)) & (kApplyOwners - 1);
}
// Keys per chunk when sorting an update's keys by owner.
constexpr std::size_t kApplyChunkKeys = 2048;

// One owner's share of a split update, on its own cache lines.

}  // namespace

ApplyStats DangerMap::apply(const FrameUpdate& u) {
  // With several threads in the calling arena and no change tracking, the update is split by
  // block (applySplit); otherwise it runs here. Both give the same map: every block sees
  // the same operations in the same order, and blocks are created in the same order.
  const int threads = tbb::this_task_arena::max_concurrency();
  if (threads > 1 && !track_changes_ &&
      u.occupied.size() + u.observed_free.size() >= kParallelApplyKeys) {
    return applySplit(u);
  }
  ApplyStats stats;
  const int cam = u.camera_id;
  const auto bit = static_cast<std::uint16_t>(1u << cam);

  // Each block is looked up in the hash table once per apply: then from the block table
  // (blocks stay where they are until removeEmptyBlocks at the end), or, for a block outside
  // it, when it differs from the key before's (consecutive keys mostly share a block).
  const std::uint32_t stamp = nextBlockTableStamp();
  BlockKey cached_key{INT32_MIN, INT32_MIN, INT32_MIN};
  VoxelBlock* cached = nullptr;
  auto existingBlock = [&](const BlockKey& bk) {
    if (BlockTableEntry* e = blockTableEntry(bk)) return tableBlockIfExists(*e, bk, stamp);
    if (!(bk == cached_key)) {
      cached_key = bk;
      cached = grid_.mutableBlockIfExists(bk);
    }
    return cached;
  };
  auto block = [&](const BlockKey& bk) -> VoxelBlock& {
    if (BlockTableEntry* e = blockTableEntry(bk)) {
      if (e->stamp != stamp || e->block == nullptr) {
        e->stamp = stamp;
        e->block = &grid_.mutableBlock(bk);
      }
      return *e->block;
    }
    if (!(bk == cached_key) || cached == nullptr) {
      cached_key = bk;
      cached = &grid_.mutableBlock(bk);
    }
    return *cached;
  };

  // Occupied-now layer: clear this camera's previous frame, then mark the new one.
  for (const auto& k : camera_occupied_[cam]) {
    VoxelBlock* b = existingBlock(blockOf(k));
    if (b && clearOccupied(*b, voxelIndexInBlock(k), bit)) noteChanged(k);
  }

  // Occupied → reset to 0.999 (Eq. 1).
  for (const auto& k : u.occupied) {
    setOccupied(block(blockOf(k)), k, bit, u.stamp_s);
  }
  stats.reset = u.occupied.size();
  camera_occupied_[cam] = u.occupied;

  // Observed free → Eq. 1 with each voxel's own Δt, batched through the vectorised kernel.
  decay_batch_.clear();
  for (const auto& k : u.observed_free) {
    if (VoxelBlock* b = existingBlock(blockOf(k))) addObservedFree(b, k, u.stamp_s, decay_batch_);
  }
  stats.removed = applyDecay(decay_batch_, u.stamp_s);
  stats.decayed = decay_batch_.cost.size();
  finishApply(u, stats);
  return stats;
}

ApplyStats DangerMap::applySplit(const FrameUpdate& u) {
  const int cam = u.camera_id;
  const auto bit = static_cast<std::uint16_t>(1u << cam);
  const std::vector<VoxelKey>& previous = camera_occupied_[cam];
  // 1. The keys of each owner, by index, in chunks of each key list over the threads: chunk
  //    c's keys of owner o go to split_lists_[c * kApplyOwners + o], in list order.
  const std::array<const std::vector<VoxelKey>*, 3> lists{&previous, &u.occupied, &u.observed_free};
  std::array<std::size_t, 4> first_chunk{0, 0, 0, 0};
  for (std::size_t l = 0; l < 3; ++l) {
    first_chunk[l + 1] =
        first_chunk[l] + (lists[l]->size() + kApplyChunkKeys - 1) / kApplyChunkKeys;
  }
  const std::size_t chunks = first_chunk[3];
  if (split_lists_.size() < chunks * kApplyOwners) split_lists_.resize(chunks * kApplyOwners);
  tbb::parallel_for(std::size_t{0}, chunks, [&](std::size_t c) {
    std::size_t l = 0;
    while (c >= first_chunk[l + 1]) ++l;
    const std::vector<VoxelKey>& keys = *lists[l];
    const std::size_t begin = (c - first_chunk[l]) * kApplyChunkKeys;
    const std::size_t end = std::min(keys.size(), begin + kApplyChunkKeys);
    std::vector<std::uint32_t>* out = split_lists_.data() + c * kApplyOwners;
    for (std::uint32_t o = 0; o < kApplyOwners; ++o) out[o].clear();
    for (std::size_t j = begin; j < end; ++j) {
      out[blockOwner(blockOf(keys[j]))].push_back(static_cast<std::uint32_t>(j));
    }
  });
  // 2. Each owner updates its blocks, taking its keys list by list and chunk by chunk, so
  //    that every block sees the operations of apply() in the same order. An owner may copy
  //    its blocks on write (mutableBlockIfExists, see VoxelGrid) but not create any: the
  //    occupied keys of blocks that do not exist yet are left to step 3. The threads take
  //    owners as they come, so a thread the system holds back delays only its own few.
  // One owner's share, on its own cache lines.
  struct alignas(64) ApplyTask {
    std::vector<std::uint32_t> missing;  // occupied keys (by index) whose block does not exist
    DecayBatch decay;                    // its observed-free voxels
    std::size_t removed = 0;
  };
  std::array<ApplyTask, kApplyOwners> work;
  // The owners' blocks are distinct, and so are their entries of the block table.
  const std::uint32_t stamp = nextBlockTableStamp();
  tbb::parallel_for(std::uint32_t{0}, kApplyOwners, [&](std::uint32_t o) {
    ApplyTask& w = work[o];
    BlockKey cached_key{INT32_MIN, INT32_MIN, INT32_MIN};
    VoxelBlock* cached = nullptr;
    auto existingBlock = [&](const VoxelKey& k) {
      const BlockKey bk = blockOf(k);
      if (BlockTableEntry* e = blockTableEntry(bk)) return tableBlockIfExists(*e, bk, stamp);
      if (!(bk == cached_key)) {
        cached_key = bk;
        cached = grid_.mutableBlockIfExists(bk);
      }
      return cached;
    };
    auto forOwnKeys = [&](std::size_t l, auto&& f) {
      for (std::size_t c = first_chunk[l]; c < first_chunk[l + 1]; ++c) {
        for (const std::uint32_t j : split_lists_[c * kApplyOwners + o]) f(j, (*lists[l])[j]);
      }
    };
    forOwnKeys(0, [&](std::uint32_t, const VoxelKey& k) {
      if (VoxelBlock* b = existingBlock(k)) clearOccupied(*b, voxelIndexInBlock(k), bit);
    });
    forOwnKeys(1, [&](std::uint32_t j, const VoxelKey& k) {
      VoxelBlock* b = existingBlock(k);
      if (b == nullptr) {
        w.missing.push_back(j);
        return;
      }
      setOccupied(*b, k, bit, u.stamp_s);
    });
    // A block created by this frame holds only this frame's occupied voxels, which are not
    // observed free: skipping observed-free keys of missing blocks is what apply() does.
    forOwnKeys(2, [&](std::uint32_t, const VoxelKey& k) {
      if (VoxelBlock* b = existingBlock(k)) addObservedFree(b, k, u.stamp_s, w.decay);
    });
    w.removed = applyDecay(w.decay, u.stamp_s);
  });
  // 3. New blocks, created in the order of their first occupied key, as apply() creates them.
  ApplyStats stats;
  std::vector<std::uint32_t> missing;
  for (const auto& w : work) {
    missing.insert(missing.end(), w.missing.begin(), w.missing.end());
    stats.decayed += w.decay.cost.size();
    stats.removed += w.removed;
  }
  std::sort(missing.begin(), missing.end());
  for (const std::uint32_t j : missing) {
    const VoxelKey& k = u.occupied[j];
    setOccupied(grid_.mutableBlock(blockOf(k)), k, bit, u.stamp_s);
  }
  stats.reset = u.occupied.size();
  camera_occupied_[cam] = u.occupied;
  finishApply(u, stats);
  return stats;
}

void DangerMap::finishApply(const FrameUpdate& u, ApplyStats& stats) {
  if (config_.decay_unobserved) decayUnobserved(u.stamp_s, stats);
  const int cam = u.camera_id;
  camera_stamp_s_[cam] = std::max(camera_stamp_s_[cam], u.stamp_s);
  latest_stamp_s_ = std::max(latest_stamp_s_, u.stamp_s);
  const std::size_t costed_after = costedCount();
  stats.held = config_.decay_unobserved
                   ? 0
                   : costed_after - std::min(costed_after, stats.decayed + stats.reset);
  if (stats.removed > 0) grid_.removeEmptyBlocks();
}

void DangerMap::decayUnobserved(double stamp_s, ApplyStats& stats) {
  // Every costed voxel not updated at this stamp decays by its time since the last update.
  decay_batch_.clear();
  std::vector<BlockKey> keys;
  grid_.forEachBlock([&](const VoxelBlock& b) {
    if (b.costed_count > 0) keys.push_back(b.key);
  });
  for (const auto& bk : keys) {
    VoxelBlock* b = grid_.mutableBlockIfExists(bk);
    for (int i = 0; i < kBlockVoxels; ++i) {
      if (!b->isCosted(i)) continue;
      const double dt = stamp_s - b->lastUpdate(i);
      if (dt > 0.0) decay_batch_.add(b, i, static_cast<float>(dt));
    }
  }
  stats.removed += applyDecay(decay_batch_, stamp_s);
  stats.decayed += decay_batch_.cost.size();
}

std::shared_ptr<const Snapshot> DangerMap::publish() {
  auto snap = std::make_shared<const Snapshot>(*this, ++sequence_);
  std::lock_guard<std::mutex> lock(snapshot_mutex_);
  latest_ = snap;
  return snap;
}

std::shared_ptr<const Snapshot> DangerMap::latestSnapshot() const {
  std::lock_guard<std::mutex> lock(snapshot_mutex_);
  return latest_;
}

}  // namespace dangermap::engine
