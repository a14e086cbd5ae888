// PCD and PLY files through PCL. This is the only translation unit of dangermap that
// includes PCL's io headers.

#include <pcl/PCLPointCloud2.h>
#include <pcl/io/pcd_io.h>
#include <pcl/io/ply_io.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <vector>

#include "dangermap/error.hpp"
#include "dangermap/io/point_cloud_files.hpp"
#include "file_checks.hpp"
#include "point_cloud_headers.hpp"

namespace dangermap::io {
namespace {

std::string lowerExtension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

// Throws unless `path` is a regular file we can open; PCL's own messages are less clear.
using detail::requireReadableFile;

Eigen::Isometry3d poseFromViewpoint(const Eigen::Vector4f& origin, const Eigen::Quaternionf& q,
                                    const std::string& path, const char* what) {
  const Eigen::Vector4d qd(q.w(), q.x(), q.y(), q.z());
  if (!origin.head<3>().allFinite() || !qd.allFinite() || !(qd.norm() > 1e-12)) {
    throw makeError(what, ": '", path, "' has an invalid sensor pose (origin [",
                    origin.head<3>().transpose(), "], quaternion w x y z [", qd.transpose(), "])");
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = origin.head<3>().cast<double>();
  T.linear() = Eigen::Quaterniond(qd[0], qd[1], qd[2], qd[3]).normalized().toRotationMatrix();
  return T;
}

// One scalar of any PCL field type, as double.
bool readScalar(const std::uint8_t* p, std::uint8_t datatype, double& out) {
  auto load = [p](auto v) {
    std::memcpy(&v, p, sizeof(v));
    return static_cast<double>(v);
  };
  switch (datatype) {
    case pcl::PCLPointField::INT8:
      out = load(std::int8_t{});
      return true;
    case pcl::PCLPointField::UINT8:
      out = load(std::uint8_t{});
      return true;
    case pcl::PCLPointField::INT16:
      out = load(std::int16_t{});
      return true;
    case pcl::PCLPointField::UINT16:
      out = load(std::uint16_t{});
      return true;
    case pcl::PCLPointField::INT32:
      out = load(std::int32_t{});
      return true;
    case pcl::PCLPointField::UINT32:
      out = load(std::uint32_t{});
      return true;
    case pcl::PCLPointField::FLOAT32:
      out = load(float{});
      return true;
    case pcl::PCLPointField::FLOAT64:
      out = load(double{});
      return true;
    default:
      return false;
  }
}

std::size_t scalarSize(std::uint8_t datatype) {
  switch (datatype) {
    case pcl::PCLPointField::INT8:
    case pcl::PCLPointField::UINT8:
      return 1;
    case pcl::PCLPointField::INT16:
    case pcl::PCLPointField::UINT16:
      return 2;
    case pcl::PCLPointField::INT32:
    case pcl::PCLPointField::UINT32:
    case pcl::PCLPointField::FLOAT32:
      return 4;
    case pcl::PCLPointField::FLOAT64:
      return 8;
    default:
      return 0;
  }
}

// Copies the x, y, z fields of a PCL blob into `frame.points`, checking every offset
// against the blob's size so that a corrupt header cannot read out of bounds.
void blobToPoints(const pcl::PCLPointCloud2& cloud, const std::string& path,
                  kernels::Frame& frame) {
  const char* names[3] = {"x", "y", "z"};
  const pcl::PCLPointField* fields[3] = {nullptr, nullptr, nullptr};
  for (const auto& f : cloud.fields) {
    for (int a = 0; a < 3; ++a) {
      if (f.name == names[a] && fields[a] == nullptr) fields[a] = &f;
    }
  }
  for (int a = 0; a < 3; ++a) {
    if (fields[a] == nullptr) {
      throw makeError("readPointCloud: '", path, "' has no '", names[a], "' field");
    }
    const std::size_t sz = scalarSize(fields[a]->datatype);
    if (sz == 0) {
      throw makeError("readPointCloud: '", path, "' field '", names[a],
                      "' has unsupported PCL datatype ", int{fields[a]->datatype});
    }
    if (fields[a]->offset + sz > cloud.point_step) {
      throw makeError("readPointCloud: '", path, "' is corrupt: field '", names[a], "' at offset ",
                      fields[a]->offset, " exceeds the point size ", cloud.point_step);
    }
  }
  const std::size_t w = cloud.width, h = cloud.height;
  const std::size_t n = w * h;
  if (n > 0 && (static_cast<std::size_t>(cloud.point_step) * w > cloud.row_step ||
                static_cast<std::size_t>(cloud.row_step) * h > cloud.data.size())) {
    throw makeError("readPointCloud: '", path, "' is corrupt: ", w, " x ", h, " points of ",
                    cloud.point_step, " bytes need more than the ", cloud.data.size(),
                    " bytes read");
  }
  frame.points.resize(n);
  float* out[3] = {frame.points.x.data(), frame.points.y.data(), frame.points.z.data()};
  for (std::size_t r = 0; r < h; ++r) {
    for (std::size_t c = 0; c < w; ++c) {
      const std::uint8_t* pt = cloud.data.data() + r * cloud.row_step + c * cloud.point_step;
      for (int a = 0; a < 3; ++a) {
        double v = 0.0;
        readScalar(pt + fields[a]->offset, fields[a]->datatype, v);
        out[a][r * w + c] = static_cast<float>(v);
      }
    }
  }
}

// The header checks PCDReader::read relies on but does not make itself.
void checkPcdHeader(const pcl::PCLPointCloud2& header, int data_type, const std::string& path) {
  if (header.fields.empty() || header.point_step == 0) {
    throw makeError("readPointCloud: '", path, "' is not a PCD file (no FIELDS in its header)");
  }
  if (data_type < 0 || data_type > 2) {
    throw makeError("readPointCloud: '", path, "' has an unknown PCD DATA type ", data_type);
  }
  std::size_t bytes = 0;
  for (const auto& f : header.fields) {
    const std::size_t sz = scalarSize(f.datatype);
    if (sz == 0 || f.count == 0) {
      throw makeError("readPointCloud: '", path, "' is corrupt: field '", f.name,
                      "' has an invalid SIZE/TYPE/COUNT");
    }
    if (f.offset != bytes) {
      throw makeError("readPointCloud: '", path, "' is corrupt: field '", f.name, "' at offset ",
                      f.offset, ", expected ", bytes);
    }
    bytes += sz * f.count;
  }
  if (bytes != header.point_step) {
    throw makeError("readPointCloud: '", path, "' is corrupt: fields take ", bytes,
                    " bytes but the point size is ", header.point_step);
  }
}

}  // namespace

PointCloudFormat pointCloudFormatFromPath(const std::string& path) {
  const std::string ext = lowerExtension(path);
  if (ext == ".pcd") return PointCloudFormat::kPcd;
  if (ext == ".ply") return PointCloudFormat::kPly;
  throw makeError("point cloud file '", path, "': unknown extension '", ext,
                  "' (expected .pcd or .ply)");
}

kernels::Frame readPointCloud(const std::string& path) {
  const PointCloudFormat format = pointCloudFormatFromPath(path);
  requireReadableFile(path, "readPointCloud");

  pcl::PCLPointCloud2 cloud;
  Eigen::Vector4f origin = Eigen::Vector4f::Zero();
  Eigen::Quaternionf orientation = Eigen::Quaternionf::Identity();
  detail::PlyLayout ply_layout;
  int status = -1;
  try {
    if (format == PointCloudFormat::kPcd) {
      // PCL's PCDReader::read crashes on some headers readHeader accepts (no FIELDS line,
      // for one); read and check the header first.
      detail::precheckPcdHeader(path, "readPointCloud");
      pcl::PCDReader reader;
      int version = 0, data_type = 0;
      unsigned int data_idx = 0;
      status = reader.readHeader(path, cloud, origin, orientation, version, data_type, data_idx);
      if (status >= 0) checkPcdHeader(cloud, data_type, path);
      if (status >= 0 && static_cast<std::size_t>(cloud.width) * cloud.height > 0) {
        status = reader.read(path, cloud, origin, orientation, version);
      }
    } else {
      ply_layout = detail::scanPlyHeader(path);
      pcl::PLYReader reader;
      int version = 0;
      status = reader.read(path, cloud, origin, orientation, version);
    }
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    throw makeError("readPointCloud: cannot parse '", path, "': ", e.what());
  }
  if (status < 0) {
    throw makeError("readPointCloud: cannot parse '", path, "': PCL's ",
                    format == PointCloudFormat::kPcd ? "PCD" : "PLY",
                    " reader failed (corrupt or truncated file?), status ", status);
  }

  kernels::Frame frame;
  blobToPoints(cloud, path, frame);
  if (format == PointCloudFormat::kPcd) {
    frame.T_base_cam = poseFromViewpoint(origin, orientation, path, "readPointCloud");
  } else {
    // PCL 1.13's PLYReader parses the camera element but hands back an identity pose.
    frame.T_base_cam =
        detail::readPlyCameraPose(path, ply_layout).value_or(Eigen::Isometry3d::Identity());
  }
  frame.organised = cloud.height > 1;
  frame.camera = kernels::CameraModel{};
  if (frame.organised) {
    frame.camera.width = static_cast<int>(cloud.width);
    frame.camera.height = static_cast<int>(cloud.height);
  }
  frame.camera.max_range_m = std::numeric_limits<double>::infinity();
  return frame;
}

void writePointCloud(const std::string& path, const kernels::Frame& frame, bool binary) {
  const PointCloudFormat format = pointCloudFormatFromPath(path);
  const std::size_t n = frame.points.size();
  if (frame.points.y.size() != n || frame.points.z.size() != n) {
    throw makeError("writePointCloud '", path, "': x, y, z arrays differ in size (", n, ", ",
                    frame.points.y.size(), ", ", frame.points.z.size(), ")");
  }
  pcl::PCLPointCloud2 cloud;
  if (frame.organised) {
    if (frame.camera.width <= 0 || frame.camera.height <= 0 ||
        static_cast<std::size_t>(frame.camera.width) * frame.camera.height != n) {
      throw makeError("writePointCloud '", path, "': organised frame has ", n,
                      " points but its image is ", frame.camera.width, " x ", frame.camera.height);
    }
    cloud.width = static_cast<std::uint32_t>(frame.camera.width);
    cloud.height = static_cast<std::uint32_t>(frame.camera.height);
  } else {
    if (n > std::numeric_limits<std::uint32_t>::max()) {
      throw makeError("writePointCloud '", path, "': too many points (", n, ")");
    }
    cloud.width = static_cast<std::uint32_t>(n);
    cloud.height = 1;
  }
  const char* names[3] = {"x", "y", "z"};
  for (std::uint32_t a = 0; a < 3; ++a) {
    pcl::PCLPointField f;
    f.name = names[a];
    f.offset = 4 * a;
    f.datatype = pcl::PCLPointField::FLOAT32;
    f.count = 1;
    cloud.fields.push_back(f);
  }
  cloud.point_step = 12;
  cloud.row_step = cloud.point_step * cloud.width;
  cloud.is_bigendian = false;
  cloud.data.resize(n * 12);
  bool dense = true;
  for (std::size_t i = 0; i < n; ++i) {
    const float xyz[3] = {frame.points.x[i], frame.points.y[i], frame.points.z[i]};
    dense = dense && std::isfinite(xyz[0]) && std::isfinite(xyz[1]) && std::isfinite(xyz[2]);
    std::memcpy(cloud.data.data() + 12 * i, xyz, sizeof(xyz));
  }
  cloud.is_dense = dense;

  const Eigen::Isometry3d& T = frame.T_base_cam;
  if (!T.matrix().allFinite()) {
    throw makeError("writePointCloud '", path, "': T_base_cam is not finite");
  }
  Eigen::Vector4f origin = Eigen::Vector4f::Zero();
  origin.head<3>() = T.translation().cast<float>();
  const Eigen::Quaternionf orientation(Eigen::Quaterniond(T.rotation()).normalized().cast<float>());

  constexpr int kFloatDigits = std::numeric_limits<float>::max_digits10;
  int status = -1;
  try {
    if (format == PointCloudFormat::kPcd) {
      pcl::PCDWriter writer;
      status = binary ? writer.writeBinary(path, cloud, origin, orientation)
                      : writer.writeASCII(path, cloud, origin, orientation, kFloatDigits);
    } else {
      pcl::PLYWriter writer;
      status = binary ? writer.writeBinary(path, cloud, origin, orientation, true)
                      : writer.writeASCII(path, cloud, origin, orientation, kFloatDigits, true);
    }
  } catch (const std::exception& e) {
    throw makeError("writePointCloud: cannot write '", path, "': ", e.what());
  }
  if (status < 0) {
    throw makeError("writePointCloud: cannot write '", path, "': PCL's writer failed, status ",
                    status);
  }
}

Eigen::Isometry3d readPcdViewpoint(const std::string& path) {
  requireReadableFile(path, "readPcdViewpoint");
  detail::precheckPcdHeader(path, "readPcdViewpoint");
  pcl::PCLPointCloud2 header;
  Eigen::Vector4f origin = Eigen::Vector4f::Zero();
  Eigen::Quaternionf orientation = Eigen::Quaternionf::Identity();
  int version = 0, data_type = 0;
  unsigned int data_idx = 0;
  int status = -1;
  try {
    pcl::PCDReader reader;
    status = reader.readHeader(path, header, origin, orientation, version, data_type, data_idx);
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    throw makeError("readPcdViewpoint: cannot parse '", path, "': ", e.what());
  }
  if (status < 0) {
    throw makeError("readPcdViewpoint: cannot parse the PCD header of '", path, "', status ",
                    status);
  }
  return poseFromViewpoint(origin, orientation, path, "readPcdViewpoint");
}

}  // namespace dangermap::io
