#pragma once
/// @file
/// Reading and writing point clouds as PCD or PLY files (through PCL's readers and
/// writers, which stay private to the io library). Only the x, y and z fields are read or
/// written; other fields in a file are ignored.

#include <Eigen/Geometry>
#include <string>

#include "dangermap/kernels/types.hpp"

namespace dangermap::io {

/// The point-cloud file formats dangermap reads and writes.
enum class PointCloudFormat {
  kPcd,  ///< PCL's PCD (VIEWPOINT header field = sensor pose)
  kPly,  ///< Stanford PLY (PCL's optional `camera` element = sensor pose)
};

/// The format of `path` from its extension, `.pcd` or `.ply` (case-insensitive). Throws
/// dangermap::Error naming the path for any other extension.
PointCloudFormat pointCloudFormatFromPath(const std::string& path);

/// Reads a PCD or PLY file (by extension) into a frame.
///
/// - Points are the file's x, y, z fields (float or double), in the sensor frame.
/// - An organised cloud (height > 1) gives `organised = true`, `camera.width`/`height` set
///   to the image size and the points in row-major order, NaN points kept as NaN. An
///   unorganised cloud gives `organised = false`, `camera.width = height = 0`.
/// - The file's sensor pose (PCD VIEWPOINT, PLY camera element) becomes `T_base_cam`
///   (identity when the file has none).
/// - Intrinsics are unknown: `camera.fx = fy = cx = cy = 0`; the range limits are
///   `min_range_m = 0`, `max_range_m = +inf`. `camera_id` and `stamp_s` are 0.
///
/// Throws dangermap::Error naming the file and the reason when the file is missing,
/// unreadable, corrupt, lacks an x, y or z field, or has an unknown extension.
kernels::Frame readPointCloud(const std::string& path);

/// Writes `frame.points` to a PCD or PLY file (by extension), binary or ASCII, with
/// `frame.T_base_cam` as the sensor pose (PCD VIEWPOINT, PLY camera element; stored in
/// float precision). An organised frame is written as a `camera.width × camera.height`
/// cloud, NaN points included; an unorganised frame as `size × 1`. ASCII files keep every
/// float exactly (9 significant digits). Throws dangermap::Error when an organised frame's
/// size does not match its image size, the extension is unknown or the write fails.
void writePointCloud(const std::string& path, const kernels::Frame& frame, bool binary = true);

/// Reads only the header of a PCD file and returns its VIEWPOINT (PCL's
/// `sensor_origin_` and `sensor_orientation_`) as the sensor pose in the base frame. The
/// quaternion is normalised; a file without VIEWPOINT gives the identity. Throws
/// dangermap::Error naming the file when it is missing or its header is unreadable, or
/// the VIEWPOINT is not finite or has a zero quaternion.
Eigen::Isometry3d readPcdViewpoint(const std::string& path);

}  // namespace dangermap::io
