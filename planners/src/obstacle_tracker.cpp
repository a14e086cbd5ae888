#include "dangermap/planners/obstacle_tracker.hpp"

#include <algorithm>
#include <cmath>

#include "dangermap/engine/snapshot.hpp"
#include "dangermap/error.hpp"

namespace dangermap::planners {

using kernels::VoxelKey;

void ObstacleTrackerConfig::validate() const {
  if (min_voxels == 0) throw makeError("ObstacleTrackerConfig: min_voxels must be >= 1");
  if (!(gate_m > 0.0) || !std::isfinite(gate_m)) {
    throw makeError("ObstacleTrackerConfig: gate_m must be finite and > 0, got ", gate_m);
  }
  if (!(fragment_distance_m >= 0.0) || !std::isfinite(fragment_distance_m)) {
    throw makeError("ObstacleTrackerConfig: fragment_distance_m must be finite and >= 0, got ",
                    fragment_distance_m);
  }
  if (velocity_min_voxels == 0) {
    throw makeError("ObstacleTrackerConfig: velocity_min_voxels must be >= 1");
  }
  if (!(velocity_size_ratio >= 1.0) || !std::isfinite(velocity_size_ratio)) {
    throw makeError("ObstacleTrackerConfig: velocity_size_ratio must be finite and >= 1, got ",
                    velocity_size_ratio);
  }
  if (!(velocity_baseline_s >= 0.0) || !std::isfinite(velocity_baseline_s)) {
    throw makeError("ObstacleTrackerConfig: velocity_baseline_s must be >= 0, got ",
                    velocity_baseline_s);
  }
  if (!(velocity_gain > 0.0 && velocity_gain <= 1.0)) {
    throw makeError("ObstacleTrackerConfig: velocity_gain must be in (0, 1], got ", velocity_gain);
  }
  if (!(max_track_age_s >= 0.0) || !std::isfinite(max_track_age_s)) {
    throw makeError("ObstacleTrackerConfig: max_track_age_s must be finite and >= 0, got ",
                    max_track_age_s);
  }
  if (std::isnan(ignore_at_or_below_z_m)) {
    throw makeError("ObstacleTrackerConfig: ignore_at_or_below_z_m is NaN");
  }
}

ObstacleTracker::ObstacleTracker(const ObstacleTrackerConfig& config)
    : config_((config.validate(), config)) {}

std::vector<std::vector<VoxelKey>> ObstacleTracker::clusters(std::vector<VoxelKey> keys,
                                                             std::size_t min_voxels) {
  std::sort(keys.begin(), keys.end());
  keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
  std::vector<std::vector<VoxelKey>> out;
  if (keys.empty()) return out;
  // Neighbour lookups in a dense index over the keys' bounding box (one guard cell on every
  // side), or by binary search when that box is too large to allocate.
  VoxelKey lo = keys.front(), hi = keys.front();
  for (const VoxelKey& k : keys) {
    lo = {std::min(lo.x, k.x), std::min(lo.y, k.y), std::min(lo.z, k.z)};
    hi = {std::max(hi.x, k.x), std::max(hi.y, k.y), std::max(hi.z, k.z)};
  }
  const std::int64_t nx = std::int64_t{hi.x} - lo.x + 3, ny = std::int64_t{hi.y} - lo.y + 3,
                     nz = std::int64_t{hi.z} - lo.z + 3;
  constexpr std::int64_t kMaxDenseCells = std::int64_t{1} << 24;
  const bool dense = nx * ny * nz <= kMaxDenseCells;
  std::vector<std::int32_t> index;
  const auto cell = [&](const VoxelKey& k) {
    return ((std::int64_t{k.z} - lo.z + 1) * ny + (std::int64_t{k.y} - lo.y + 1)) * nx +
           (std::int64_t{k.x} - lo.x + 1);
  };
  if (dense) {
    index.assign(static_cast<std::size_t>(nx * ny * nz), -1);
    for (std::size_t i = 0; i < keys.size(); ++i) {
      index[static_cast<std::size_t>(cell(keys[i]))] = static_cast<std::int32_t>(i);
    }
  }
  const auto find = [&](const VoxelKey& k) -> std::ptrdiff_t {
    if (dense) return index[static_cast<std::size_t>(cell(k))];
    const auto it = std::lower_bound(keys.begin(), keys.end(), k);
    return it != keys.end() && *it == k ? it - keys.begin() : -1;
  };
  std::vector<char> seen(keys.size(), 0);
  std::vector<std::size_t> stack;
  for (std::size_t s = 0; s < keys.size(); ++s) {
    if (seen[s]) continue;
    std::vector<VoxelKey> cluster;
    seen[s] = 1;
    stack.assign(1, s);
    while (!stack.empty()) {
      const VoxelKey k = keys[stack.back()];
      stack.pop_back();
      cluster.push_back(k);
      for (int dz = -1; dz <= 1; ++dz) {
        for (int dy = -1; dy <= 1; ++dy) {
          for (int dx = -1; dx <= 1; ++dx) {
            if (!dx && !dy && !dz) continue;
            const std::ptrdiff_t j = find({k.x + dx, k.y + dy, k.z + dz});
            if (j < 0 || seen[static_cast<std::size_t>(j)]) continue;
            seen[static_cast<std::size_t>(j)] = 1;
            stack.push_back(static_cast<std::size_t>(j));
          }
        }
      }
    }
    if (cluster.size() < min_voxels) continue;
    std::sort(cluster.begin(), cluster.end());
    out.push_back(std::move(cluster));
  }
  return out;  // seeds visit keys in sorted order: clusters come by smallest key
}

namespace {

// Floor division by 4 (the block of a voxel key), also for negative keys.
int blockOf(int v) { return v >= 0 ? v / 4 : -((-v + 3) / 4); }

void groupIntoBlocks(TrackedObstacle& tr, double res) {
  tr.block_voxels = tr.voxels;
  std::sort(tr.block_voxels.begin(), tr.block_voxels.end(),
            [](const VoxelKey& a, const VoxelKey& b) {
              const VoxelKey ba{blockOf(a.x), blockOf(a.y), blockOf(a.z)};
              const VoxelKey bb{blockOf(b.x), blockOf(b.y), blockOf(b.z)};
              return ba < bb || (ba == bb && a < b);
            });
  tr.block_begin.clear();
  tr.block_bounds.clear();
  VoxelKey current{0, 0, 0};
  for (std::size_t i = 0; i < tr.block_voxels.size(); ++i) {
    const VoxelKey& k = tr.block_voxels[i];
    const VoxelKey b{blockOf(k.x), blockOf(k.y), blockOf(k.z)};
    if (i == 0 || !(b == current)) {
      current = b;
      tr.block_begin.push_back(static_cast<std::uint32_t>(i));
      tr.block_bounds.emplace_back();
    }
    const Eigen::Vector3d lo(k.x * res, k.y * res, k.z * res);
    tr.block_bounds.back().extend(lo);
    tr.block_bounds.back().extend(lo + Eigen::Vector3d::Constant(res));
  }
  tr.block_begin.push_back(static_cast<std::uint32_t>(tr.block_voxels.size()));
}

}  // namespace

bool ObstacleTracker::update(const engine::MapReader& map) {
  return update(map.occupiedNowKeys(), map.resolution(), map.latestStamp());
}

bool ObstacleTracker::update(const std::vector<VoxelKey>& occupied_now, double resolution_m,
                             double stamp_s) {
  if (!std::isfinite(stamp_s) || !(stamp_s > last_stamp_s_)) return false;
  std::vector<VoxelKey> keys;
  keys.reserve(occupied_now.size());
  for (const VoxelKey& k : occupied_now) {
    if ((k.z + 0.5) * resolution_m > config_.ignore_at_or_below_z_m) keys.push_back(k);
  }
  auto found = clusters(std::move(keys), config_.min_voxels);

  // Measurements: centroid and bounds of each cluster.
  struct Measurement {
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    Eigen::AlignedBox3d bounds;
  };
  std::vector<Measurement> meas(found.size());
  for (std::size_t m = 0; m < found.size(); ++m) {
    for (const VoxelKey& k : found[m]) {
      const Eigen::Vector3d lo(k.x * resolution_m, k.y * resolution_m, k.z * resolution_m);
      meas[m].centroid += lo + Eigen::Vector3d::Constant(0.5 * resolution_m);
      meas[m].bounds.extend(lo);
      meas[m].bounds.extend(lo + Eigen::Vector3d::Constant(resolution_m));
    }
    meas[m].centroid /= static_cast<double>(found[m].size());
  }

  // Greedy association, closest pairs first, against each track's predicted centroid.
  struct Pair {
    double d;
    std::size_t track, m;
  };
  std::vector<Pair> pairs;
  for (std::size_t t = 0; t < tracks_.size(); ++t) {
    const Eigen::Vector3d predicted =
        tracks_[t].centroid + tracks_[t].velocity * (stamp_s - tracks_[t].last_seen_s);
    for (std::size_t m = 0; m < meas.size(); ++m) {
      const double d = (meas[m].centroid - predicted).norm();
      if (d <= config_.gate_m) pairs.push_back({d, t, m});
    }
  }
  std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) {
    return a.d < b.d || (a.d == b.d && (a.track < b.track || (a.track == b.track && a.m < b.m)));
  });
  std::vector<char> track_used(tracks_.size(), 0), meas_used(meas.size(), 0);
  for (const Pair& p : pairs) {
    if (track_used[p.track] || meas_used[p.m]) continue;
    track_used[p.track] = meas_used[p.m] = 1;
    TrackedObstacle& tr = tracks_[p.track];
    // Velocity over the baseline: against the newest recent centroid at least that old.
    const Eigen::Vector3d& c_new = meas[p.m].centroid;
    const std::size_t n_new = found[p.m].size();
    const TrackedObstacle::Sample* ref = nullptr;
    for (auto it = tr.recent.rbegin(); it != tr.recent.rend(); ++it) {
      if (stamp_s - it->stamp_s >= config_.velocity_baseline_s) {
        ref = &*it;
        break;
      }
    }
    // Only clusters big enough, and of comparable size then and now, measure motion.
    if (ref != nullptr &&
        (n_new < config_.velocity_min_voxels || ref->voxels < config_.velocity_min_voxels ||
         static_cast<double>(std::max(n_new, ref->voxels)) >
             config_.velocity_size_ratio * static_cast<double>(std::min(n_new, ref->voxels)))) {
      ref = nullptr;
    }
    if (ref != nullptr) {
      const Eigen::Vector3d measured = (c_new - ref->centroid) / (stamp_s - ref->stamp_s);
      tr.velocity =
          !tr.has_velocity
              ? measured
              : Eigen::Vector3d(tr.velocity + config_.velocity_gain * (measured - tr.velocity));
      tr.has_velocity = true;
    }
    tr.recent.push_back({stamp_s, c_new, n_new});
    const double keep_s = std::max(2.0 * config_.velocity_baseline_s, 0.2);
    std::size_t drop = 0;
    while (drop + 1 < tr.recent.size() && stamp_s - tr.recent[drop + 1].stamp_s >= keep_s) ++drop;
    tr.recent.erase(tr.recent.begin(), tr.recent.begin() + static_cast<std::ptrdiff_t>(drop));
    tr.centroid = meas[p.m].centroid;
    tr.bounds = meas[p.m].bounds;
    tr.voxels = std::move(found[p.m]);
    groupIntoBlocks(tr, resolution_m);
    tr.last_seen_s = stamp_s;
    tr.seen_in_latest_update = true;
    ++tr.observations;
  }
  // An unmatched cluster appeared unless tracking just began or it lies beside a known
  // obstacle (a part of one that split off or came out from behind the arm).
  std::vector<char> appeared(meas.size(), 0);
  for (std::size_t m = 0; m < meas.size(); ++m) {
    if (meas_used[m] || !std::isfinite(last_stamp_s_)) continue;
    appeared[m] = 1;
    for (const TrackedObstacle& known : tracks_) {
      const Eigen::AlignedBox3d& b = known.bounds;
      const Eigen::Vector3d gap = (b.min() - meas[m].bounds.max())
                                      .cwiseMax(meas[m].bounds.min() - b.max())
                                      .cwiseMax(Eigen::Vector3d::Zero());
      if (gap.norm() <= config_.fragment_distance_m) appeared[m] = 0;
    }
  }
  // Unmatched tracks age out, unmatched fragments go at once; unmatched clusters start tracks
  // (velocity unknown: 0).
  std::vector<TrackedObstacle> next;
  for (std::size_t t = 0; t < tracks_.size(); ++t) {
    if (track_used[t] || (stamp_s - tracks_[t].last_seen_s <= config_.max_track_age_s &&
                          tracks_[t].voxels.size() >= config_.velocity_min_voxels)) {
      tracks_[t].seen_in_latest_update = track_used[t] != 0;
      next.push_back(std::move(tracks_[t]));
    }
  }
  for (std::size_t m = 0; m < meas.size(); ++m) {
    if (meas_used[m]) continue;
    TrackedObstacle tr;
    tr.id = next_id_++;
    tr.voxels = std::move(found[m]);
    groupIntoBlocks(tr, resolution_m);
    tr.centroid = meas[m].centroid;
    tr.bounds = meas[m].bounds;
    tr.first_seen_s = tr.last_seen_s = stamp_s;
    tr.observations = 1;
    tr.appeared = appeared[m] != 0;
    tr.recent.push_back({stamp_s, tr.centroid, tr.voxels.size()});
    next.push_back(std::move(tr));
  }
  std::sort(next.begin(), next.end(),
            [](const TrackedObstacle& a, const TrackedObstacle& b) { return a.id < b.id; });
  tracks_ = std::move(next);
  last_stamp_s_ = stamp_s;
  return true;
}

}  // namespace dangermap::planners
