#include "dangermap/engine/snapshot.hpp"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cmath>

namespace dangermap::engine {

MapReader::MapReader(const MapConfig& config)
    : config_(config),
      grid_(config.resolution_m),
      ray_grid_(config.resolution_m),
      latest_stamp_s_(-std::numeric_limits<double>::infinity()) {
  camera_stamp_s_.fill(-std::numeric_limits<double>::infinity());
}

float MapReader::cost(const VoxelKey& k) const noexcept {
  const VoxelBlock* b = grid_.findBlockOfVoxel(k);
  return b ? b->cost[voxelIndexInBlock(k)] : 0.0f;
}

double MapReader::lastUpdate(const VoxelKey& k) const noexcept {
  const VoxelBlock* b = grid_.findBlockOfVoxel(k);
  if (!b) return std::numeric_limits<double>::quiet_NaN();
  const int i = voxelIndexInBlock(k);
  return b->isCosted(i) || b->occupied_cameras[i] ? b->lastUpdate(i)
                                                  : std::numeric_limits<double>::quiet_NaN();
}

std::uint32_t MapReader::freshCameraMask(double now_s) const noexcept {
  std::uint32_t mask = 0;
  for (int c = 0; c < 32; ++c) {
    const double age = now_s - camera_stamp_s_[c];
    if (age <= config_.occupied_now_window_s && age >= -config_.occupied_now_window_s) {
      mask |= 1u << c;
    }
  }
  return mask;
}

bool MapReader::isOccupiedNow(const VoxelKey& k, double now_s) const noexcept {
  const VoxelBlock* b = grid_.findBlockOfVoxel(k);
  if (!b) return false;
  return (b->occupied_cameras[voxelIndexInBlock(k)] & freshCameraMask(now_s)) != 0;
}

std::size_t MapReader::costedCount() const noexcept {
  std::size_t n = 0;
  grid_.forEachBlock([&](const VoxelBlock& b) { n += static_cast<std::size_t>(b.costed_count); });
  return n;
}

std::vector<VoxelKey> MapReader::occupiedNowKeys(double now_s) const {
  std::vector<VoxelKey> keys;
  const std::uint32_t fresh = freshCameraMask(now_s);
  if (fresh == 0) return keys;
  grid_.forEachBlock([&](const VoxelBlock& b) {
    if (b.occupied_count == 0) return;
    for (int i = 0; i < kBlockVoxels; ++i) {
      if (b.occupied_cameras[i] & fresh) keys.push_back(voxelKeyOf(b.key, i));
    }
  });
  return keys;
}

void MapReader::segmentSpans(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                             std::vector<CostedSpan>& out) const {
  thread_local std::vector<kernels::VoxelSpan> spans;
  spans.clear();
  kernels::segmentVoxelSpans(a, b, ray_grid_, spans);
  for (const auto& s : spans) out.push_back({s.key, s.length_m, cost(s.key)});
}

double MapReader::segmentDanger(const Eigen::Vector3d& a, const Eigen::Vector3d& b) const {
  thread_local std::vector<kernels::VoxelSpan> spans;
  spans.clear();
  kernels::segmentVoxelSpans(a, b, ray_grid_, spans);
  double danger = 0.0;
  for (const auto& s : spans) danger += s.length_m * cost(s.key);  // Eq. 4, D·C_voxel
  return danger;
}

Snapshot::Snapshot(const MapReader& state, std::uint64_t sequence)
    : MapReader(state), sequence_(sequence) {}

const std::vector<Eigen::Vector3f>& Snapshot::occupiedNowCentres() const {
  std::call_once(centres_once_, [this] {
    // The centres of occupiedNowKeys(latestStamp()), in its order: blocks in tasks of a fixed
    // size on the calling arena's threads, joined in task order.
    const std::uint32_t fresh = freshCameraMask(latestStamp());
    if (fresh == 0) return;
    std::vector<const VoxelBlock*> blocks;
    grid_.forEachBlock([&](const VoxelBlock& b) {
      if (b.occupied_count > 0) blocks.push_back(&b);
    });
    constexpr std::size_t kBlocksPerTask = 64;
    const std::size_t tasks = (blocks.size() + kBlocksPerTask - 1) / kBlocksPerTask;
    std::vector<std::vector<Eigen::Vector3f>> parts(tasks);
    auto task = [&](std::size_t t) {
      const std::size_t end = std::min(blocks.size(), (t + 1) * kBlocksPerTask);
      for (std::size_t j = t * kBlocksPerTask; j < end; ++j) {
        const VoxelBlock& b = *blocks[j];
        for (int i = 0; i < kBlockVoxels; ++i) {
          if (b.occupied_cameras[i] & fresh) {
            parts[t].push_back(centreOf(voxelKeyOf(b.key, i)).cast<float>());
          }
        }
      }
    };
    if (tasks > 1 && tbb::this_task_arena::max_concurrency() > 1) {
      // Isolated: a thread waiting here must not pick up an outer task that could ask this
      // snapshot for its centres again (call_once would be re-entered on one thread).
      tbb::this_task_arena::isolate([&] { tbb::parallel_for(std::size_t{0}, tasks, task); });
    } else {
      for (std::size_t t = 0; t < tasks; ++t) task(t);
    }
    std::size_t n = 0;
    for (const auto& p : parts) n += p.size();
    occupied_now_centres_.reserve(n);
    for (const auto& p : parts) {
      occupied_now_centres_.insert(occupied_now_centres_.end(), p.begin(), p.end());
    }
  });
  return occupied_now_centres_;
}

std::pair<double, std::int64_t> Snapshot::nearestOccupiedNow(const Eigen::Vector3d& p) const {
  const std::vector<Eigen::Vector3f>& centres = occupiedNowCentres();
  const Eigen::Vector3f q = p.cast<float>();
  float best = std::numeric_limits<float>::infinity();
  std::int64_t best_i = -1;
  for (std::size_t i = 0; i < centres.size(); ++i) {
    const float d2 = (centres[i] - q).squaredNorm();
    if (d2 < best) {
      best = d2;
      best_i = static_cast<std::int64_t>(i);
    }
  }
  return {best_i < 0 ? std::numeric_limits<double>::infinity() : std::sqrt(double(best)), best_i};
}

std::pair<double, std::int64_t> Snapshot::nearestOccupiedNowToCapsule(const Eigen::Vector3d& a,
                                                                      const Eigen::Vector3d& b,
                                                                      double radius) const {
  const std::vector<Eigen::Vector3f>& centres = occupiedNowCentres();
  const Eigen::Vector3f fa = a.cast<float>();
  const Eigen::Vector3f ab = (b - a).cast<float>();
  const float len2 = ab.squaredNorm();
  const float inv_len2 = len2 > 0.0f ? 1.0f / len2 : 0.0f;
  float best = std::numeric_limits<float>::infinity();
  std::int64_t best_i = -1;
  for (std::size_t i = 0; i < centres.size(); ++i) {
    const Eigen::Vector3f ap = centres[i] - fa;
    const float t = std::clamp(ap.dot(ab) * inv_len2, 0.0f, 1.0f);
    const float d2 = (ap - t * ab).squaredNorm();
    if (d2 < best) {
      best = d2;
      best_i = static_cast<std::int64_t>(i);
    }
  }
  if (best_i < 0) return {std::numeric_limits<double>::infinity(), -1};
  return {std::sqrt(double(best)) - radius, best_i};
}

}  // namespace dangermap::engine
