#pragma once
/// @file
/// Loaders for OctoMap's scan files, in particular the real scans Debian's liboctomap-dev
/// ships in /usr/share/doc/liboctomap-dev/examples/data/ (`spherical_scan.graph`, a
/// binary octomap::ScanGraph, and `scan.dat.bz2`, a bzip2-compressed plain-ASCII scan log).
/// Each scan node becomes one unorganised frame: points in the sensor frame, `T_base_cam`
/// the node's 6D pose, `stamp_s` = 0, 1, 2, … in file order, `camera_id` 0, unknown
/// intrinsics (`fx = 0`) and range limits [0, +inf).

#include <string>
#include <vector>

#include "dangermap/kernels/types.hpp"

namespace dangermap::io {

/// The directory Debian's liboctomap-dev installs its example data to.
inline constexpr const char* kOctomapExampleDataDir = "/usr/share/doc/liboctomap-dev/examples/data";

/// `kOctomapExampleDataDir + "/" + name`, e.g. defaultOctomapScanPath("scan.dat.bz2").
/// Does not check that the file exists.
std::string defaultOctomapScanPath(const std::string& name);

/// Reads a binary octomap::ScanGraph file (`.graph`) with octomap::ScanGraph::readBinary.
/// Throws dangermap::Error naming the file when it is missing, unreadable, corrupt or has
/// no scan nodes.
std::vector<kernels::Frame> readScanGraph(const std::string& path);

/// Reads an OctoMap plain-ASCII scan file, in either of OctoMap's two text formats:
/// - a scan log (octomap::ScanGraph::readPlainASCII, log2graph): lines
///   `NODE x y z roll pitch yaw`, each followed by that scan's points `x y z`, one a line,
///   in the sensor frame; `#` comments;
/// - a bare point list `x y z` per line (octomap::Pointcloud::read, what octovis opens as
///   `.dat`; Debian's `scan.dat.bz2` is one): a single scan at the identity pose.
/// The file is decompressed with libbz2 when it starts with the bzip2 signature, whatever
/// its name. Throws dangermap::Error naming the file when it is missing, unreadable, not
/// valid bzip2, has unparseable text, or holds no scan.
std::vector<kernels::Frame> readScanLog(const std::string& path);

/// readScanGraph for `.graph` files, readScanLog otherwise.
std::vector<kernels::Frame> readOctomapScans(const std::string& path);

/// Decompresses a whole bzip2 buffer (concatenated streams included). Throws
/// dangermap::Error with `what` and libbz2's error when the data is not valid bzip2.
std::string bzip2Decompress(const std::string& compressed, const std::string& what = "data");

}  // namespace dangermap::io
