#pragma once
/// @file
/// Configuration of the mapping engine. Every default is the paper's Table I where the
/// paper gives one; every struct has `validate()`, which throws dangermap::Error naming
/// the bad value.

#include <cstdint>
#include <string>

#include "dangermap/kernels/outlier_removal.hpp"
#include "dangermap/kernels/transform_crop.hpp"
#include "dangermap/kernels/voxel_downsample.hpp"

namespace dangermap::engine {

/// The danger map itself: voxel size and the Eq. 1 decay.
struct MapConfig {
  double resolution_m = 0.05;           ///< voxel edge (Table I: 5 cm)
  float alpha = 0.3f;                   ///< Eq. 1 decay rate α (Table I)
  float occupied_cost = 0.999f;         ///< cost a voxel is reset to when seen occupied (Eq. 1)
  float cost_floor = 0.01f;             ///< a decayed cost below this becomes 0 (voxel leaves)
  double hold_gap_s = 1.0;              ///< Δt of one update is capped here: time a voxel spent
                                        ///< unobserved beyond this does not decay it (hold)
  bool decay_unobserved = false;        ///< also decay voxels no ray observed (off: they hold)
  double occupied_now_window_s = 0.25;  ///< a camera's occupied voxels count as "now" this long
  void validate() const;
};

/// How the observed-free voxels of a frame are found.
enum class FreeSpaceBackend {
  kAuto,        ///< the fastest valid: projective for organised frames with intrinsics,
                ///< else Embree (DDA without a workspace crop)
  kDda,         ///< exact 3D-DDA per ray, OctoMap computeRayKeys semantics
  kEmbree,      ///< rays against an Embree BVH of the costed voxels (same voxels as DDA)
  kProjective,  ///< costed voxels projected into the organised depth image and tested
                ///< against the rays of the pixels they cover: one ray per valid pixel
                ///< (exact-mode free space) whatever the ray mode; organised frames only.
                ///< Keeps, per camera, the pixel that last crossed each workspace cell's
                ///< voxel and tries it (and its 8 neighbours) first: 4 bytes per cell and
                ///< camera, allocated on the camera's first organised frame (with this
                ///< backend or kAuto)
};

/// How the robot self-filter (Integrator::setRobotBody) decides a point is the robot's.
enum class SelfFilterMode {
  kCapsules,  ///< the point lies inside a padded link capsule (paper III-E; SIMD, fast)
  kRayMask,   ///< the point's camera ray meets a capsule no farther than the point plus
              ///< `self_filter_tolerance_m` (exact whatever the depth noise along the ray;
              ///< Embree, slower)
};

/// Which rays are cast.
enum class RayMode {
  kExact,        ///< one ray per point (OctoMap insertPointCloud)
  kDiscretized,  ///< one ray per unique endpoint voxel centre (insertPointCloud discretize=true)
};

/// Where statistical outlier removal runs in the pre-processing chain.
enum class OutlierStage {
  kOff,               ///< no outlier removal
  kBeforeDownsample,  ///< the paper's order: crop → outlier removal → downsample (slow)
  kAfterDownsample,   ///< crop → downsample → outlier removal on the leaf centroids (fast)
};

/// Per-frame pre-processing (paper III-D).
struct PreprocessConfig {
  kernels::CropParams crop;         ///< Table I: 1.5 m sphere around the base
  bool downsample = true;           ///< voxel-grid downsample to centroids
  float downsample_leaf_m = 0.05f;  ///< leaf size (defaults to the voxel size)
  OutlierStage outlier_stage = OutlierStage::kAfterDownsample;  ///< see OutlierStage
  kernels::OutlierRemovalParams outliers{8, 3.0};               ///< k neighbours, σ multiplier
  bool cropped_points_clear_space = true;  ///< rays to points outside the crop still clear
                                           ///< free space (their endpoints are not occupied)
  /// Organised frames: drop the flying pixels (kernels/flying_pixels.hpp) before anything
  /// else. Time-of-flight cameras put them between the surfaces at every depth edge; with
  /// Eq. 1's ~21 s decay they would fill the workspace with ghost danger.
  /// Frames of triangulating sensors (structured light, stereo) do not mix depths across an
  /// edge and are left alone unless `flying_pixel_filter_all_sensors`; frames whose
  /// `CameraModel::sensor` is unknown are filtered.
  bool flying_pixel_filter = true;
  bool flying_pixel_filter_all_sensors = false;  ///< also structured-light and stereo frames
  float flying_pixel_min_jump_m = 0.04f;     ///< nearer and farther neighbours by at least this,
  float flying_pixel_relative_jump = 0.02f;  ///< or by this fraction of the depth if larger
  void validate() const;
};

/// The integrator: pre-processing, ray casting and threading.
struct IntegratorConfig {
  MapConfig map;                                       ///< see MapConfig
  PreprocessConfig preprocess;                         ///< see PreprocessConfig
  RayMode ray_mode = RayMode::kDiscretized;            ///< see RayMode
  FreeSpaceBackend backend = FreeSpaceBackend::kAuto;  ///< see FreeSpaceBackend
  double max_range_m = -1.0;  ///< OctoMap maxrange: longer rays are cut, no endpoint; < 0 off
  int num_threads = 0;        ///< TBB arena size; 0 = all cores
  /// A frame integrated on its own (not one of a batch of several) is split over the arena's
  /// threads; false runs it, and its map update, on one of them. The map is the same either
  /// way. Where the CPUs share no cache (a virtual machine's CPUs on separate cores), a
  /// frame's stages pass their data from one to the other slowly and a split frame can take
  /// longer than one on a single thread (README, Measuring).
  bool split_single_frames = true;
  int max_cameras = 16;  ///< camera ids must be in [0, max_cameras); at most 16
  SelfFilterMode self_filter = SelfFilterMode::kCapsules;  ///< see SelfFilterMode
  double self_filter_tolerance_m = 0.02;  ///< kRayMask: how far behind the body a point may be
  void validate() const;
};

/// Parses "dda", "embree", "projective", "auto".
FreeSpaceBackend parseBackend(const std::string& name);
/// Parses "exact", "discretized".
RayMode parseRayMode(const std::string& name);
/// Parses "off", "before_downsample", "after_downsample".
OutlierStage parseOutlierStage(const std::string& name);
/// Parses "capsules", "ray_mask".
SelfFilterMode parseSelfFilterMode(const std::string& name);
/// Name of a self-filter mode, as parseSelfFilterMode takes it.
const char* toString(SelfFilterMode mode);
/// Name of a backend, as parseBackend takes it.
const char* toString(FreeSpaceBackend backend);
/// Name of a ray mode, as parseRayMode takes it.
const char* toString(RayMode mode);
/// Name of an outlier stage, as parseOutlierStage takes it.
const char* toString(OutlierStage stage);

}  // namespace dangermap::engine
