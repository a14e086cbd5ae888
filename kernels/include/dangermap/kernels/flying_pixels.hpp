#pragma once
/// @file
/// Flying pixels of organised depth frames: time-of-flight cameras mix the foreground and
/// background depths at an edge into points floating between the two surfaces. A pixel is
/// flying when its 3×3 neighbourhood holds both a nearer and a farther point by more than a
/// jump: it lies strictly between two surfaces. Where the background is past the camera's
/// range (a Kinect V2 of the paper's workcell sees the arm against the back wall about
/// 4.7 m away, beyond its 4.5 m), the background pixels have no return and the mixed pixels
/// no farther neighbour; so a pixel is flying too when, on a line through it (its row,
/// column or a diagonal), one neighbour is nearer by more than the jump and the opposite
/// one has no return. And a pixel with no neighbour within the jump of its depth is flying
/// (unsupported): a real surface continues into a neighbouring pixel, a mixed pixel whose
/// foreground neighbours are mixed as well floats alone. Edge pixels of a real surface have a
/// neighbour on their own surface and no nearer (foreground) neighbour, or no farther or unmeasured
/// (background) one opposite it, and stay; a background pixel whose nearer neighbour and unmeasured
/// one lie side by side (not opposite) stays too. Lost are real surfaces steeper than the jump per
/// pixel or thinner than a pixel in both image directions.

#include <cstdint>
#include <vector>

#include "dangermap/kernels/types.hpp"

namespace dangermap::kernels {

/// Marks (mask[i] = 1) the flying pixels of the organised frame `points_cam` (camera frame,
/// row-major `width` × `height`, invalid pixels non-finite, no return NaN): those whose
/// camera-frame depth z has a neighbour nearer than z − jump and one farther than z + jump,
/// or a neighbour nearer than z − jump opposite (through the pixel, in the 3×3 window) a NaN
/// neighbour, or no neighbour within [z − jump, z + jump]; jump = max(min_jump_m,
/// relative_jump · z). Returns the number marked; `mask`
/// is resized to the frame and cleared first. Nothing is marked when the size does not
/// match. Pure; SIMD (AVX2 when the CPU has it).
std::size_t markFlyingPixels(const PointsSoA& points_cam, int width, int height, float min_jump_m,
                             float relative_jump, std::vector<std::uint8_t>& mask);

/// The same test for the rows [row_begin, row_end) only, so that callers can split a frame
/// over threads: writes mask[i] (0 or 1) for every interior pixel of those rows and leaves
/// the other entries alone; `mask` holds width · height entries. Returns the number marked
/// in those rows; 0 when the size does not match. Pure.
std::size_t markFlyingPixelRows(const PointsSoA& points_cam, int width, int height, int row_begin,
                                int row_end, float min_jump_m, float relative_jump,
                                std::uint8_t* mask) noexcept;

/// Plain scalar reference of `markFlyingPixels`; identical output.
std::size_t markFlyingPixelsReference(const PointsSoA& points_cam, int width, int height,
                                      float min_jump_m, float relative_jump,
                                      std::vector<std::uint8_t>& mask);

}  // namespace dangermap::kernels
