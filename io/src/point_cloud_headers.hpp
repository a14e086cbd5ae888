#pragma once
// Internal to dangermap_io: header checks for PCD and PLY files made before PCL sees them,
// and the PLY camera-element pose, which PCL 1.13's PLYReader parses but never returns.
// No PCL here.

#include <Eigen/Geometry>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace dangermap::io::detail {

/// Throws dangermap::Error (prefixed with `what`) unless the PCD header of `path` is
/// well-formed enough and promises no more points than the file can hold. PCL's PCD
/// header reader sizes its buffer from WIDTH, HEIGHT, POINTS and SIZE before it looks at
/// the data, so without this a corrupt header makes it allocate and zero gigabytes.
void precheckPcdHeader(const std::string& path, const char* what);

/// A PLY scalar type.
struct PlyType {
  std::uint32_t size = 0;  ///< bytes (0: unknown type name)
  bool is_float = false;   ///< float32/float64
  bool is_signed = false;  ///< signed integer or float
};

/// One property of a PLY element.
struct PlyProperty {
  std::string name;
  PlyType type;                  ///< a scalar's type, or a list's value type
  bool is_list = false;          ///< `property list <count type> <value type> name`
  std::uint32_t count_size = 0;  ///< bytes of a list's count
};

/// One element of a PLY header.
struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::vector<PlyProperty> properties;
};

/// The parts of a PLY header this library needs.
struct PlyLayout {
  std::string format;              ///< ascii, binary_little_endian or binary_big_endian
  std::uint64_t header_bytes = 0;  ///< offset of the first data byte
  std::vector<PlyElement> elements;
};

/// Parses the header of PLY file `path` and checks that its element counts fit in the
/// file (PCL's reader allocates for them up front). Throws dangermap::Error naming the
/// file otherwise.
PlyLayout scanPlyHeader(const std::string& path);

/// The sensor pose in the first instance of the `camera` element PCL's PLYWriter writes
/// (view_px..pz = translation, x_axis*/y_axis*/z_axis* = rows of the rotation), or
/// nothing when the file has no such element. Throws dangermap::Error naming the file
/// when the element is there but cannot be read or is not a rotation.
std::optional<Eigen::Isometry3d> readPlyCameraPose(const std::string& path,
                                                   const PlyLayout& layout);

}  // namespace dangermap::io::detail
