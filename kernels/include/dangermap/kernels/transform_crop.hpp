#pragma once
/// @file
/// Transform camera-frame points into the base frame, drop invalid and out-of-workspace
/// points, and compute voxel keys. SIMD fast paths with plain scalar references.

#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "dangermap/kernels/types.hpp"

namespace dangermap::kernels {

/// What to keep. All distances in metres. Checks run in this order: non-finite, then the
/// sensor range (in the camera frame), then the sphere and the box (in the base frame).
struct CropParams {
  Eigen::Vector3f center_base = Eigen::Vector3f::Zero();  ///< sphere centre, base frame
  float radius_m = 1.5f;  ///< keep points within this distance of the centre; <= 0: off
  bool use_box = false;   ///< also require the point inside `box_min`..`box_max`
  Eigen::Vector3f box_min = Eigen::Vector3f::Constant(-1.5f);  ///< base frame, inclusive
  Eigen::Vector3f box_max = Eigen::Vector3f::Constant(1.5f);   ///< base frame, inclusive
  float min_range_m = 0.0f;  ///< sensor range limits: Euclidean distance from the camera
  float max_range_m = 1e9f;  ///< origin in the camera frame (inclusive; compared squared)
};

/// Counts of a crop pass. input = non_finite + out_of_range + masked + cropped + kept.
struct CropStats {
  std::size_t input = 0;         ///< points offered
  std::size_t non_finite = 0;    ///< NaN or inf in any coordinate
  std::size_t out_of_range = 0;  ///< outside [min_range_m, max_range_m] from the sensor
  std::size_t masked = 0;        ///< finite and in range, but set in the drop mask
  std::size_t cropped = 0;       ///< outside the sphere or box
  std::size_t kept = 0;          ///< written to the output
};

/// Transforms `in` (camera frame) by `T_base_cam` and appends the points that pass the
/// filters to `out` (base frame) in input order. When `kept_index` is not null, the index
/// of each kept input point is appended to it. SIMD (AVX-512 or AVX2, chosen at run time:
/// kernels/simd.hpp). Not thread-safe on the same output; safe on disjoint inputs/outputs.
/// All arithmetic is float without FMA: |p|² = (x² + y²) + z², q = R·p + t associated as
/// PCL's transformPoint does (r0·x + (r1·y + (r2·z + t))), |q − c|² likewise, all bounds
/// inclusive; so a pcl::CropBox with the same pose and box keeps the same points.
/// `drop`, when not null, holds one byte per input point: a point whose byte is non-zero is
/// dropped after the finite and range checks and counted as `masked` (the integrator passes
/// the flying-pixel mask here, so that no separate pass removes those points).
CropStats transformCrop(const PointsSoA& in, const Eigen::Isometry3f& T_base_cam,
                        const CropParams& params, PointsSoA& out,
                        std::vector<std::uint32_t>* kept_index = nullptr,
                        const std::uint8_t* drop = nullptr) noexcept;

/// `transformCrop` of the input points [begin, end) only (clamped to the input), with the
/// kept indices and the drop mask counted from the start of `in`; `CropStats::input` is the
/// range's size. Lets callers split one frame over threads, each range into its own output.
CropStats transformCropRange(const PointsSoA& in, std::size_t begin, std::size_t end,
                             const Eigen::Isometry3f& T_base_cam, const CropParams& params,
                             PointsSoA& out, std::vector<std::uint32_t>* kept_index = nullptr,
                             const std::uint8_t* drop = nullptr) noexcept;

/// Plain scalar reference of `transformCrop`; identical output.
CropStats transformCropReference(const PointsSoA& in, const Eigen::Isometry3f& T_base_cam,
                                 const CropParams& params, PointsSoA& out,
                                 std::vector<std::uint32_t>* kept_index = nullptr,
                                 const std::uint8_t* drop = nullptr) noexcept;

/// Voxel keys of `points` (structure of arrays out: `kx`, `ky`, `kz` resized to the point
/// count), with OctoMap's rounding: floor(inv_resolution · c) in double precision, equal to
/// `coordToIndex`. NaN and keys outside the int32 range give INT32_MIN. AVX-512 or AVX2
/// where the CPU has it (kernels/simd.hpp).
void computeKeys(const PointsSoA& points, double inv_resolution, std::vector<std::int32_t>& kx,
                 std::vector<std::int32_t>& ky, std::vector<std::int32_t>& kz) noexcept;

/// Plain scalar reference of `computeKeys`; identical keys.
void computeKeysReference(const PointsSoA& points, double inv_resolution,
                          std::vector<std::int32_t>& kx, std::vector<std::int32_t>& ky,
                          std::vector<std::int32_t>& kz) noexcept;

namespace detail {
/// `transformCrop` without the SIMD kernels: the path a CPU without AVX2 takes, exposed so
/// that tests check it on any machine.
CropStats transformCropPortable(const PointsSoA& in, const Eigen::Isometry3f& T_base_cam,
                                const CropParams& params, PointsSoA& out,
                                std::vector<std::uint32_t>* kept_index = nullptr,
                                const std::uint8_t* drop = nullptr) noexcept;

/// `computeKeys` without the SIMD kernels (see transformCropPortable).
void computeKeysPortable(const PointsSoA& points, double inv_resolution,
                         std::vector<std::int32_t>& kx, std::vector<std::int32_t>& ky,
                         std::vector<std::int32_t>& kz) noexcept;
}  // namespace detail

}  // namespace dangermap::kernels
