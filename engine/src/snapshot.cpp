#include "dangermap/engine/snapshot.hpp"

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
    // On the calling thread (no TBB inside the once-only call: readers may call it from any
    // thread or task).
    const std::vector<VoxelKey> keys = occupiedNowKeys(latestStamp());
    occupied_now_centres_.reserve(keys.size());
    for (const VoxelKey& k : keys) occupied_now_centres_.push_back(centreOf(k).cast<float>());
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
