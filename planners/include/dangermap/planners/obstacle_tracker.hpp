#pragma once
/// @file
/// Obstacle tracking for the reflex (paper III-G, "Reflexive Behavior"): the voxels occupied
/// now (robot already removed by the self-filter) are clustered into obstacles, associated
/// from update to update by their centroids, and given a filtered velocity vector.

#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <utility>
#include <vector>

#include "dangermap/kernels/types.hpp"

namespace dangermap::engine {
class MapReader;
}

namespace dangermap::planners {

/// Settings of the tracker.
struct ObstacleTrackerConfig {
  std::size_t min_voxels = 2;  ///< smaller clusters are treated as noise and ignored
  /// A cluster continues a track when its centroid lies within this distance of the track's
  /// predicted centroid (metres). 0.3 m covers a hand at 2 m/s between 15 Hz frames.
  double gate_m = 0.3;
  /// Weight of a new velocity measurement in the exponential filter, (0, 1]: v ← v + w·(m − v).
  double velocity_gain = 0.5;
  double max_track_age_s = 0.5;  ///< a track unseen for longer is dropped
  /// A velocity measurement compares the centroid with the track's newest centroid at least
  /// this much older (seconds). The occupied-now layer changes camera by camera, so centroids
  /// of successive updates jitter by centimetres a few milliseconds apart; over 0.1 s that
  /// jitter is a few cm/s instead of metres per second.
  double velocity_baseline_s = 0.1;
  /// Voxels whose centre is at or below this height (base frame, metres) are not obstacles:
  /// the surface the robot stands on. −inf keeps every voxel.
  double ignore_at_or_below_z_m = -std::numeric_limits<double>::infinity();
  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// One obstacle: a 26-connected cluster of voxels occupied now, and its motion.
struct TrackedObstacle {
  int id = 0;                                          ///< stable across updates
  std::vector<kernels::VoxelKey> voxels;               ///< the cluster, sorted
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();  ///< mean voxel centre, base frame
  /// Filtered, m/s: 0 until the track is `velocity_baseline_s` old (`has_velocity`).
  Eigen::Vector3d velocity = Eigen::Vector3d::Zero();
  bool has_velocity = false;   ///< a velocity has been measured
  Eigen::AlignedBox3d bounds;  ///< of the voxel boxes, base frame
  double first_seen_s = 0.0;   ///< stamp of the first update
  double last_seen_s = 0.0;    ///< stamp of the latest update
  int observations = 0;        ///< updates that saw it
  /// Recent (stamp, centroid) pairs, oldest first, for the velocity baseline.
  std::vector<std::pair<double, Eigen::Vector3d>> recent;
  /// The same voxels grouped by 4×4×4-voxel block, for fast distance queries: block b holds
  /// `block_voxels[block_begin[b] .. block_begin[b + 1])` inside `block_bounds[b]`.
  std::vector<kernels::VoxelKey> block_voxels;
  std::vector<std::uint32_t> block_begin;
  std::vector<Eigen::AlignedBox3d> block_bounds;
};

/// Clusters, associates and filters; deterministic. Not thread-safe (one control thread).
class ObstacleTracker {
 public:
  /// Throws dangermap::Error for an invalid config.
  explicit ObstacleTracker(const ObstacleTrackerConfig& config = {});

  /// One update from the voxels occupied now at `stamp_s` (voxel edge `resolution_m`).
  /// Stamps not newer than the previous update are ignored (returns false).
  bool update(const std::vector<kernels::VoxelKey>& occupied_now, double resolution_m,
              double stamp_s);
  /// The same from a map or snapshot: its occupied-now voxels at its latest stamp.
  bool update(const engine::MapReader& map);

  /// The live tracks (seen in the latest update, or unseen for at most max_track_age_s), by id.
  const std::vector<TrackedObstacle>& obstacles() const noexcept { return tracks_; }
  double lastStamp() const noexcept { return last_stamp_s_; }
  const ObstacleTrackerConfig& config() const noexcept { return config_; }

  /// The 26-connected clusters of `keys` with at least `min_voxels` voxels, each sorted,
  /// ordered by their smallest key. Exposed for tests.
  static std::vector<std::vector<kernels::VoxelKey>> clusters(std::vector<kernels::VoxelKey> keys,
                                                              std::size_t min_voxels);

 private:
  ObstacleTrackerConfig config_;
  std::vector<TrackedObstacle> tracks_;
  double last_stamp_s_ = -std::numeric_limits<double>::infinity();
  int next_id_ = 0;
};

}  // namespace dangermap::planners
