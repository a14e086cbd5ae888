#pragma once
/// @file
/// The workspace cell of every point: crop test and voxel key fused into one linear index
/// of a direct-mapped cube of voxels, the first pass of the integrator's voxelisation.

#include <cstddef>
#include <cstdint>

namespace dangermap::kernels {

/// Returned for a point outside the crop or outside the cube.
inline constexpr std::uint32_t kNoCell = 0xFFFFFFFFu;

/// The crop region and the cube of cells, in the base frame.
struct WorkspaceCellParams {
  float center[3] = {0, 0, 0};  ///< crop sphere centre
  float radius2 = 0.0f;         ///< squared crop radius; <= 0: no sphere test
  bool use_box = false;         ///< also test the box
  float box_min[3] = {0, 0, 0};
  float box_max[3] = {0, 0, 0};
  double inv_resolution = 20.0;    ///< 1 / voxel size
  std::int32_t lo[3] = {0, 0, 0};  ///< key of the cube's first cell
  std::uint32_t n[3] = {0, 0, 0};  ///< cells per axis
};

/// cell[i] = ux + n0·(uy + n1·uz) with u = key − lo, the key computed with OctoMap's
/// rounding (floor(inv_resolution · c) in double), when point i passes the crop (sphere
/// |p − c|² <= r², box inclusive) and its key lies in the cube; kNoCell otherwise. Points
/// must be finite. SIMD (AVX-512 or AVX2 when the CPU has it: kernels/simd.hpp).
void workspaceCells(const float* x, const float* y, const float* z, std::size_t n,
                    const WorkspaceCellParams& params, std::uint32_t* cell) noexcept;

/// Plain scalar reference of `workspaceCells` (std::floor); identical output.
void workspaceCellsReference(const float* x, const float* y, const float* z, std::size_t n,
                             const WorkspaceCellParams& params, std::uint32_t* cell) noexcept;

}  // namespace dangermap::kernels
