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
  /// A track unseen for longer is dropped (seconds). A fragment — last seen with fewer than
  /// `velocity_min_voxels` voxels — is dropped by the first update that does not see it: it
  /// measures no velocity, so keeping it bridges nothing, and its old voxels, where nothing is
  /// seen now and where the planner (which avoids the voxels occupied now) may send the arm,
  /// only held the reflex's distance guard on a flicker of flying pixels (README, experiments).
  double max_track_age_s = 0.5;
  /// A velocity measurement compares the centroid with the track's newest centroid at least
  /// this much older (seconds). The occupied-now layer changes camera by camera, so centroids
  /// of successive updates jitter by centimetres a few milliseconds apart; over 0.1 s that
  /// jitter is a few cm/s instead of metres per second.
  double velocity_baseline_s = 0.1;
  /// Clusters of fewer voxels get no velocity measurement: a fragment of two or three voxels
  /// moves its centroid by a whole voxel when one voxel flickers (5 cm in 0.1 s reads as
  /// 0.5 m/s). Such obstacles are judged by the reflex's distance guard only (the new-obstacle
  /// guard has its own, equal, `ReflexConfig::new_obstacle_min_voxels`).
  std::size_t velocity_min_voxels = 4;
  /// A velocity measurement needs the two clusters it compares to be of comparable size (the
  /// larger at most this many times the smaller): when a cluster grows or shrinks because
  /// part of it came into or out of view (occlusion by the arm, a fragment merging), its
  /// centroid moves without the obstacle moving.
  double velocity_size_ratio = 2.0;
  /// A new cluster within this distance (metres, box to box) of a known obstacle's previous
  /// extent is a part of it (split off, or out from behind the arm), not an obstacle that
  /// appeared (`TrackedObstacle::appeared`).
  double fragment_distance_m = 0.1;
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
  /// Seen in the tracker's latest update. False while a lost track ages out (for up to
  /// `ObstacleTrackerConfig::max_track_age_s`): its voxels, centroid and velocity are then those
  /// of `last_seen_s`.
  bool seen_in_latest_update = true;
  /// It started after the tracker's first update away from every known obstacle: it
  /// appeared (came into view), rather than being there when tracking began or splitting
  /// off a known one (see `ObstacleTrackerConfig::fragment_distance_m`).
  bool appeared = false;
  /// One past observation of the track.
  struct Sample {
    double stamp_s = 0.0;
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    std::size_t voxels = 0;
  };
  /// Recent observations, oldest first, for the velocity baseline.
  std::vector<Sample> recent;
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

  /// The live tracks (seen in the latest update, or, unless fragments, unseen for at most
  /// max_track_age_s), by id.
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
