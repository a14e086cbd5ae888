#pragma once
/// @file
/// The Integrator takes sensor frames through pre-processing, ray casting and the Eq. 1
/// update of the danger map, TBB-parallel over cameras and over chunks of each frame.

#include <functional>
#include <memory>
#include <vector>

#include "dangermap/engine/config.hpp"
#include "dangermap/engine/danger_map.hpp"
#include "dangermap/kernels/capsules.hpp"
#include "dangermap/kernels/types.hpp"

namespace dangermap::engine {

/// Outcome of offering one frame.
enum class FrameStatus {
  kIntegrated,    ///< the map was updated
  kEmpty,         ///< no points, or no valid point after filtering: map unchanged
  kOutOfOrder,    ///< stamp not newer than the camera's last frame: map unchanged
  kBadCamera,     ///< camera id outside [0, max_cameras): map unchanged
  kBadStamp,      ///< non-finite stamp or pose: map unchanged
  kNoRobotState,  ///< self-filter on, but no robot pose for the stamp: map unchanged
};

/// Name of a FrameStatus ("integrated", "empty", ...).
const char* toString(FrameStatus s);

/// What happened to one frame, with timings in milliseconds.
struct FrameStats {
  FrameStatus status = FrameStatus::kEmpty;
  int camera_id = 0;
  double stamp_s = 0.0;
  std::size_t points_in = 0;        ///< points offered
  std::size_t non_finite = 0;       ///< dropped: NaN/inf
  std::size_t out_of_range = 0;     ///< dropped: outside the sensor's range limits
  std::size_t cropped = 0;          ///< outside the workspace crop
  std::size_t outliers = 0;         ///< removed by statistical outlier removal
  std::size_t self_filtered = 0;    ///< removed by the robot self-filter (inside the body)
  std::size_t flying_pixels = 0;    ///< dropped as flying pixels (organised frames)
  std::size_t endpoints = 0;        ///< points whose voxel becomes occupied
  std::size_t rays = 0;             ///< rays cast (endpoint and pass-through)
  std::size_t occupied_voxels = 0;  ///< unique occupied voxels
  std::size_t observed_free = 0;    ///< costed voxels seen free
  ApplyStats apply;                 ///< see ApplyStats
  FreeSpaceBackend backend = FreeSpaceBackend::kDda;  ///< backend actually used
  double preprocess_ms = 0.0;
  double freespace_ms = 0.0;
  double apply_ms = 0.0;
  double total_ms = 0.0;
};

/// Running totals over all frames offered.
struct IntegratorCounters {
  std::size_t frames_integrated = 0;
  std::size_t frames_empty = 0;
  std::size_t frames_out_of_order = 0;
  std::size_t frames_bad_camera = 0;
  std::size_t frames_bad_stamp = 0;
  std::size_t frames_no_robot_state = 0;
  std::size_t points_in = 0;
  std::size_t points_non_finite = 0;
  std::size_t points_out_of_range = 0;
  std::size_t points_self_filtered = 0;
};

/// Poses the robot's body for the self-filter (paper III-E): fills `capsules` (base frame,
/// already padded) with the robot at time `stamp_s` and returns true, or returns false when
/// the robot's state at that time is unknown (no joint state near the stamp). Called by the
/// integrating thread only, once per admitted frame, before the parallel stage.
using RobotBodyFn = std::function<bool(double stamp_s, std::vector<kernels::Capsule>& capsules)>;

/// Integrates frames into a DangerMap. One thread calls integrate*; any thread may call
/// snapshot(). Frames of one camera must come in stamp order; cameras may interleave.
class Integrator {
 public:
  /// Throws dangermap::Error for an invalid config.
  explicit Integrator(const IntegratorConfig& config);
  ~Integrator();
  Integrator(const Integrator&) = delete;
  Integrator& operator=(const Integrator&) = delete;

  /// Integrates one frame and publishes a snapshot.
  FrameStats integrate(const kernels::Frame& frame);
  /// Integrates frames captured at about the same time (e.g. one per camera): their
  /// pre-processing and ray casting run in parallel against the map as it was before the
  /// batch, then the updates are applied in stamp order; one snapshot is published.
  std::vector<FrameStats> integrateBatch(const std::vector<kernels::Frame>& frames);
  /// Same, for frames held elsewhere (no copies).
  std::vector<FrameStats> integrateBatch(const std::vector<const kernels::Frame*>& frames);

  /// Turns the robot self-filter on: from then on the points of every frame that lie inside
  /// the body `body` poses at the frame's stamp are removed right after the transform (they
  /// are neither endpoints nor rays). A frame for which `body` returns false is rejected with
  /// `kNoRobotState` and leaves the map as it was: with the robot's pose unknown its own
  /// points cannot be told from an obstacle's. An empty function turns the filter off.
  void setRobotBody(RobotBodyFn body) { robot_body_ = std::move(body); }

  /// The live map (for the single writer thread).
  const DangerMap& map() const noexcept { return map_; }
  DangerMap& map() noexcept { return map_; }
  /// The newest published snapshot; thread-safe. Null before the first frame.
  std::shared_ptr<const Snapshot> snapshot() const { return map_.latestSnapshot(); }
  /// Running totals.
  const IntegratorCounters& counters() const noexcept { return counters_; }
  /// The configuration.
  const IntegratorConfig& config() const noexcept { return config_; }

  /// The occupied and free key sets OctoMap's computeUpdate would produce for this frame
  /// after the same pre-processing (mode and max range as configured; the self-filter is not
  /// applied), both sorted. For verification against OctoMap; does not touch the map.
  void computeUpdateKeys(const kernels::Frame& frame, std::vector<VoxelKey>& occupied,
                         std::vector<VoxelKey>& free) const;

  struct Scratch;  // per-frame working memory (implementation detail)

 private:
  FrameStats prepare(const kernels::Frame& frame, Scratch& s, FrameUpdate& update) const;
  FrameStatus check(const kernels::Frame& frame, const std::array<double, 32>& last) const;

  IntegratorConfig config_;
  DangerMap map_;
  struct Impl;
  std::unique_ptr<Impl> impl_;
  IntegratorCounters counters_;
  RobotBodyFn robot_body_;
};

}  // namespace dangermap::engine
