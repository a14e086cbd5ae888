#pragma once
/// @file
/// Simulated depth cameras: a pinhole model with range limits, a frame rate and a
/// per-camera noise model (time-of-flight or structured light), rendered by casting one ray
/// per pixel into a `Scene`. Noise is a pure function of (seed, frame index, pixel), so a
/// frame never depends on the number of threads that rendered it.

#include <Eigen/Geometry>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "dangermap/hw/sim/scene.hpp"
#include "dangermap/kernels/types.hpp"

namespace dangermap::hw::sim {

/// Which physical effects the noise model adds on top of Gaussian axial noise.
enum class DepthNoiseKind {
  /// Time of flight (Kinect V2): axial Gaussian noise plus flying pixels at depth edges.
  kTimeOfFlight,
  /// Structured / coded light (Kinect V1, F200): axial Gaussian noise plus quantisation of
  /// the disparity the depth is triangulated from.
  kStructuredLight,
};

/// Noise parameters of a depth camera. Depth z is metres along the optical axis.
struct DepthNoise {
  DepthNoiseKind kind = DepthNoiseKind::kTimeOfFlight;  ///< which effects apply
  double sigma_c0_m = 0.0;      ///< σ_z(z) = c0 + c1·z + c2·z²: constant term, metres
  double sigma_c1 = 0.0;        ///< linear term, metres per metre
  double sigma_c2_per_m = 0.0;  ///< quadratic term, 1/metre
  /// ToF only: a pixel is on a depth edge when the valid true depths of its 3×3
  /// neighbourhood span more than this (metres).
  double flying_pixel_min_jump_m = 0.05;
  /// ToF only: probability that an edge pixel becomes a flying pixel, whose depth is then
  /// drawn uniformly between the nearest and farthest surface of its neighbourhood.
  double flying_pixel_probability = 0.3;
  /// Structured light only: projector–camera baseline, metres (disparity = baseline·fx/z).
  double baseline_m = 0.075;
  /// Structured light only: disparity quantisation step in pixels; 0 disables quantisation.
  double disparity_step_px = 0.0;

  /// Axial standard deviation at depth `z_m`, metres.
  double sigmaAt(double z_m) const noexcept {
    return sigma_c0_m + sigma_c1 * z_m + sigma_c2_per_m * z_m * z_m;
  }
};

/// What the renders of one fixed camera reuse from frame to frame: the depth image of the
/// scene's static solids (those never posed again after their first commit: floor, table,
/// wall, fixtures), kept while the camera pose, the intrinsics, the range and the static
/// solids stay the same. Pass one cache per camera to `DepthCameraModel::renderDepth`; a
/// cache serves one render at a time (not thread-safe). Moving cameras gain nothing from it.
class DepthRenderCache {
 public:
  DepthRenderCache();
  ~DepthRenderCache();
  DepthRenderCache(DepthRenderCache&&) noexcept;
  DepthRenderCache& operator=(DepthRenderCache&&) noexcept;
  DepthRenderCache(const DepthRenderCache&) = delete;
  DepthRenderCache& operator=(const DepthRenderCache&) = delete;

  /// Times the static depth image was computed (for tests and benchmarks).
  std::size_t rebuilds() const noexcept;

  struct State;  ///< private to the renderer

 private:
  friend struct DepthCameraModel;
  std::unique_ptr<State> state_;
};

/// A simulated depth camera: intrinsics, range, rate and noise. An aggregate with
/// defaults; `validate()` throws Error naming the bad value. Rendering is const and
/// thread-safe (any number of concurrent renders of one model and one committed scene).
struct DepthCameraModel {
  std::string name = "depth camera";  ///< human-readable model name
  kernels::CameraModel camera;        ///< intrinsics (pixels) and valid depth range (metres)
  double rate_hz = 30.0;              ///< frame rate, frames per second
  DepthNoise noise;                   ///< noise model
  bool noise_enabled = true;          ///< false renders exact depths (the noise-off switch)
  std::uint64_t seed = 0;             ///< noise seed; same seed, frame and pixel → same noise

  /// Throws Error unless the image size, focal lengths, range, rate and noise parameters
  /// are positive, finite and consistent.
  void validate() const;

  /// Renders one organised frame of `scene` (its last committed state) seen from
  /// `T_base_cam` (camera optical frame x right, y down, z forward → robot base frame).
  /// `out` gets width×height camera-frame points in row-major pixel order, pixel (u, v)
  /// being ((u − cx)·z/fx, (v − cy)·z/fy, z); pixels with no surface or a depth outside
  /// [min_range_m, max_range_m] are NaN. A view entirely covered by one solid nearer than
  /// the minimum range (even after the worst-case noise) is all NaN, found from the rays of
  /// the four corner pixels alone (the solid is convex, so it covers every pixel in between).
  /// Also sets `organised`, `camera`, `T_base_cam` and
  /// `stamp_s` (seconds, copied); `camera_id` is left for the caller. `frame_index` keys
  /// the noise. One ray per pixel through Embree (16-ray packets over 4×4 tiles), parallel
  /// over tile rows in the caller's TBB arena. Throws Error for an invalid model or pose.
  void renderDepth(const Scene& scene, const Eigen::Isometry3d& T_base_cam, double stamp_s,
                   std::uint64_t frame_index, kernels::Frame& out) const;

  /// The same frame, bit for bit, reusing `cache`: the static solids' depth image is
  /// computed once per pose (and again when the static solids change), and each frame casts
  /// rays only against the moving solids, only for the pixels inside the image rectangles
  /// their bounds project to. For fixed cameras; a moving camera rebuilds the cache every
  /// frame (correct, slower than the overload above).
  void renderDepth(const Scene& scene, const Eigen::Isometry3d& T_base_cam, double stamp_s,
                   std::uint64_t frame_index, kernels::Frame& out, DepthRenderCache& cache) const;

  /// The same frame computed serially with the brute-force `Scene::intersectReference`
  /// and no Embree: the plain reference `renderDepth` is tested against.
  void renderDepthReference(const Scene& scene, const Eigen::Isometry3d& T_base_cam, double stamp_s,
                            std::uint64_t frame_index, kernels::Frame& out) const;
};

/// Microsoft Kinect V2 (time of flight): 512×424, f ≈ 365 px, 0.5–4.5 m, 15 FPS here (the
/// paper's rate), σ_z ≈ 1.5 mm at 1 m growing to ≈ 7.5 mm at 4 m, flying pixels at edges.
DepthCameraModel kinectV2(std::uint64_t seed = 0);

/// Microsoft Kinect V1 (structured light): 640×480, f ≈ 525 px, 0.8–4.0 m, 15 FPS,
/// σ_z = 1.5e-3·z² m, disparity quantised to 1/8 px with a 7.5 cm baseline.
DepthCameraModel kinectV1(std::uint64_t seed = 0);

/// Intel RealSense F200 (coded light): 640×480, f ≈ 475 px, 0.2–1.2 m, 30 FPS,
/// σ_z = 4e-3·z² m (≈ 1 mm at 0.5 m), no quantisation modelled.
DepthCameraModel intelF200(std::uint64_t seed = 0);

/// Camera pose looking from `eye_base` at `target_base`, in the optical convention (z
/// forward, x right, y down) with the image's up direction as close to `up_base` as
/// possible. Throws Error when eye = target or the view direction is parallel to `up_base`.
Eigen::Isometry3d lookAt(const Eigen::Vector3d& eye_base, const Eigen::Vector3d& target_base,
                         const Eigen::Vector3d& up_base = Eigen::Vector3d::UnitZ());

}  // namespace dangermap::hw::sim
