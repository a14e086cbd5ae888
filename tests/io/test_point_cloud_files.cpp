#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <random>
#include <string>
#include <tuple>

#include "dangermap/error.hpp"
#include "dangermap/io/point_cloud_files.hpp"
#include "io_test_support.hpp"

namespace dangermap::io {
namespace {

using test::ScratchDirTest;

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

Eigen::Isometry3d somePose() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1.0, -2.0, 0.5).normalized()).matrix();
  T.translation() = Eigen::Vector3d(0.25, -1.5, 2.0);
  return T;
}

// An organised 7 × 5 image with a NaN pixel in every other row, or an unorganised cloud.
kernels::Frame makeFrame(bool organised) {
  std::mt19937 rng(42);
  std::uniform_real_distribution<float> u(-3.0f, 3.0f);
  kernels::Frame f;
  f.organised = organised;
  f.T_base_cam = somePose();
  const int w = organised ? 7 : 50, h = organised ? 5 : 1;
  if (organised) {
    f.camera.width = w;
    f.camera.height = h;
  }
  for (int i = 0; i < w * h; ++i) {
    if (organised && i % 11 == 3) {
      f.points.push_back(kNaN, kNaN, kNaN);
    } else {
      f.points.push_back(u(rng), u(rng), u(rng) * 1e-3f);
    }
  }
  return f;
}

// Equal bit for bit, NaN matching NaN.
void expectSamePoints(const kernels::PointsSoA& a, const kernels::PointsSoA& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    const Eigen::Vector3f pa = a.point(i), pb = b.point(i);
    for (int k = 0; k < 3; ++k) {
      if (std::isnan(pa[k])) {
        EXPECT_TRUE(std::isnan(pb[k])) << "point " << i << " axis " << k;
      } else {
        EXPECT_EQ(pa[k], pb[k]) << "point " << i << " axis " << k;
      }
    }
  }
}

void expectSamePose(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b, double tol = 1e-6) {
  EXPECT_TRUE(a.matrix().isApprox(b.matrix(), tol)) << "\n" << a.matrix() << "\nvs\n" << b.matrix();
}

void writeText(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

std::string errorOf(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected dangermap::Error";
  return {};
}

// (extension, binary, organised)
class PointCloudRoundTrip
    : public ScratchDirTest,
      public ::testing::WithParamInterface<std::tuple<std::string, bool, bool>> {};

TEST_P(PointCloudRoundTrip, PointsPoseAndLayoutSurvive) {
  const auto& [ext, binary, organised] = GetParam();
  const kernels::Frame in = makeFrame(organised);
  const std::string file = path("cloud" + ext);
  writePointCloud(file, in, binary);
  const kernels::Frame out = readPointCloud(file);

  EXPECT_EQ(out.organised, organised);
  EXPECT_EQ(out.camera.width, in.camera.width);
  EXPECT_EQ(out.camera.height, in.camera.height);
  EXPECT_EQ(out.camera.fx, 0.0) << "intrinsics are unknown";
  EXPECT_EQ(out.camera_id, 0);
  expectSamePoints(in.points, out.points);
  expectSamePose(in.T_base_cam, out.T_base_cam);
}

INSTANTIATE_TEST_SUITE_P(AllFormats, PointCloudRoundTrip,
                         ::testing::Combine(::testing::Values(std::string(".pcd"),
                                                              std::string(".ply")),
                                            ::testing::Bool(), ::testing::Bool()),
                         [](const auto& info) {
                           return std::string(std::get<0>(info.param) == ".pcd" ? "Pcd" : "Ply") +
                                  (std::get<1>(info.param) ? "Binary" : "Ascii") +
                                  (std::get<2>(info.param) ? "Organised" : "Unorganised");
                         });

using PointCloudFiles = ScratchDirTest;

TEST_F(PointCloudFiles, UpperCaseExtensionAndEmptyCloud) {
  kernels::Frame empty;
  writePointCloud(path("empty.PCD"), empty);
  const kernels::Frame out = readPointCloud(path("empty.PCD"));
  EXPECT_TRUE(out.points.empty());
  EXPECT_FALSE(out.organised);
}

TEST_F(PointCloudFiles, ViewpointRoundTrip) {
  kernels::Frame f = makeFrame(false);
  const std::string file = path("vp.pcd");
  writePointCloud(file, f, /*binary=*/false);
  expectSamePose(readPcdViewpoint(file), f.T_base_cam);
}

TEST_F(PointCloudFiles, HandWrittenPcdViewpointAndDoubleFields) {
  // VIEWPOINT tx ty tz qw qx qy qz: a 90° turn about y, not normalised in the file.
  const std::string file = path("hand.pcd");
  writeText(file,
            "# .PCD v0.7 - Point Cloud Data file format\n"
            "VERSION 0.7\nFIELDS x y z intensity\nSIZE 8 8 8 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
            "WIDTH 2\nHEIGHT 1\nVIEWPOINT 1 2 3 2 0 2 0\nPOINTS 2\nDATA ascii\n"
            "0.5 -1.25 3 7\n1e-3 2 nan 1\n");
  Eigen::Isometry3d expected = Eigen::Isometry3d::Identity();
  expected.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitY()).matrix();
  expected.translation() = Eigen::Vector3d(1, 2, 3);
  expectSamePose(readPcdViewpoint(file), expected);

  const kernels::Frame f = readPointCloud(file);
  expectSamePose(f.T_base_cam, expected);
  ASSERT_EQ(f.points.size(), 2u);
  EXPECT_EQ(f.points.x[0], 0.5f);
  EXPECT_EQ(f.points.y[0], -1.25f);
  EXPECT_EQ(f.points.z[0], 3.0f);
  EXPECT_EQ(f.points.x[1], 1e-3f);
  EXPECT_TRUE(std::isnan(f.points.z[1]));
  EXPECT_FALSE(f.organised);
}

TEST_F(PointCloudFiles, HandWrittenPly) {
  const std::string file = path("hand.ply");
  writeText(file,
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            "property float z\nproperty uchar red\nend_header\n"
            "1 2 3 255\n-4 5.5 6 0\n0 0 0.125 9\n");
  const kernels::Frame f = readPointCloud(file);
  ASSERT_EQ(f.points.size(), 3u);
  EXPECT_EQ(f.points.point(1), Eigen::Vector3f(-4.0f, 5.5f, 6.0f));
  EXPECT_EQ(f.points.z[2], 0.125f);
  expectSamePose(f.T_base_cam, Eigen::Isometry3d::Identity());
}

// PCL's camera element: translation, then the rotation's rows, then intrinsics PCL ignores.
const char* kPlyCameraHeader =
    "element camera 1\n"
    "property float view_px\nproperty float view_py\nproperty float view_pz\n"
    "property float x_axisx\nproperty float x_axisy\nproperty float x_axisz\n"
    "property float y_axisx\nproperty float y_axisy\nproperty float y_axisz\n"
    "property float z_axisx\nproperty float z_axisy\nproperty float z_axisz\n"
    "property float focal\nproperty int viewportx\nproperty int viewporty\n";

Eigen::Isometry3d quarterTurnAboutZ() {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).matrix();
  T.translation() = Eigen::Vector3d(0.5, -1, 2);
  return T;
}

TEST_F(PointCloudFiles, PlyCameraPoseAfterAFaceList) {
  const std::string file = path("faces.ply");
  writeText(file, std::string("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                              "property float y\nproperty float z\nelement face 2\n"
                              "property list uchar int vertex_indices\n") +
                      kPlyCameraHeader + "end_header\n1 2 3\n4 5 6\n7 8 9\n3 0 1 2\n1 2\n" +
                      "0.5 -1 2  0 -1 0  1 0 0  0 0 1  0 3 1\n");
  const kernels::Frame f = readPointCloud(file);
  ASSERT_EQ(f.points.size(), 3u);
  expectSamePose(f.T_base_cam, quarterTurnAboutZ());
}

TEST_F(PointCloudFiles, BigEndianPlyWithCamera) {
  std::string bytes = std::string("ply\nformat binary_big_endian 1.0\nelement vertex 2\n") +
                      "property float x\nproperty float y\nproperty float z\n" + kPlyCameraHeader +
                      "end_header\n";
  auto put = [&bytes](auto v) {
    char b[sizeof(v)];
    std::memcpy(b, &v, sizeof(v));
    for (std::size_t i = sizeof(v); i-- > 0;) bytes.push_back(b[i]);  // little → big endian
  };
  for (const float v : {1.0f, -2.5f, 3.0f, 0.25f, 0.0f, -8.0f}) put(v);
  for (const float v :
       {0.5f, -1.0f, 2.0f, 0.0f, -1.0f, 0.0f, 1.0f, 0.0f, 0.0f, 0.0f, 0.0f, 1.0f, 0.0f}) {
    put(v);
  }
  put(std::int32_t{2});
  put(std::int32_t{1});
  writeText(path("be.ply"), bytes);
  const kernels::Frame f = readPointCloud(path("be.ply"));
  ASSERT_EQ(f.points.size(), 2u);
  EXPECT_EQ(f.points.point(0), Eigen::Vector3f(1.0f, -2.5f, 3.0f));
  EXPECT_EQ(f.points.point(1), Eigen::Vector3f(0.25f, 0.0f, -8.0f));
  expectSamePose(f.T_base_cam, quarterTurnAboutZ());
}

TEST_F(PointCloudFiles, MissingFileNamesThePath) {
  const std::string file = path("nowhere.pcd");
  const std::string msg = errorOf([&] { readPointCloud(file); });
  EXPECT_NE(msg.find(file), std::string::npos) << msg;
  EXPECT_NE(msg.find("no such file"), std::string::npos) << msg;
  EXPECT_NE(errorOf([&] { readPcdViewpoint(file); }).find(file), std::string::npos);
  EXPECT_NE(errorOf([&] { readPointCloud(path("nowhere.ply")); }).find("no such file"),
            std::string::npos);
}

TEST_F(PointCloudFiles, UnknownExtensionRejected) {
  writeText(path("cloud.xyz"), "1 2 3\n");
  const std::string msg = errorOf([&] { readPointCloud(path("cloud.xyz")); });
  EXPECT_NE(msg.find("cloud.xyz"), std::string::npos) << msg;
  EXPECT_NE(msg.find("unknown extension"), std::string::npos) << msg;
  EXPECT_THROW(writePointCloud(path("cloud"), makeFrame(false)), Error);
  EXPECT_THROW(pointCloudFormatFromPath("a.pcd.gz"), Error);
  EXPECT_EQ(pointCloudFormatFromPath("dir.ply/a.Pcd"), PointCloudFormat::kPcd);
}

TEST_F(PointCloudFiles, CorruptFilesRejected) {
  const std::string garbage = "this is not a point cloud\n\x01\x02\x03";
  for (const std::string name : {"garbage.pcd", "garbage.ply", "empty.pcd", "empty.ply"}) {
    writeText(path(name), name.rfind("garbage", 0) == 0 ? garbage : "");
    const std::string msg = errorOf([&] { readPointCloud(path(name)); });
    EXPECT_NE(msg.find(path(name)), std::string::npos) << msg;
  }
  // Binary files cut 20 bytes into their point data.
  for (const std::string ext : {".pcd", ".ply"}) {
    const std::string full = path("full" + ext), cut = path("cut" + ext);
    writePointCloud(full, makeFrame(true), /*binary=*/true);
    std::ifstream in(full, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), {});
    const std::string end_of_header = ext == ".pcd" ? "DATA binary\n" : "end_header\n";
    const std::size_t data_start = bytes.find(end_of_header) + end_of_header.size();
    ASSERT_LT(data_start, bytes.size());
    writeText(cut, bytes.substr(0, data_start + 20));
    const std::string msg = errorOf([&] { readPointCloud(cut); });
    EXPECT_NE(msg.find(cut), std::string::npos) << msg;
  }
  // A PCD without a z field.
  writeText(path("noz.pcd"),
            "VERSION 0.7\nFIELDS x y\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\nWIDTH 1\nHEIGHT 1\n"
            "POINTS 1\nDATA ascii\n1 2\n");
  EXPECT_NE(errorOf([&] { readPointCloud(path("noz.pcd")); }).find("'z'"), std::string::npos);
}

TEST_F(PointCloudFiles, BadFramesAndUnwritablePathsRejected) {
  kernels::Frame f = makeFrame(true);
  f.camera.width = 6;  // 6 × 5 != 35 points
  const std::string msg = errorOf([&] { writePointCloud(path("bad.pcd"), f); });
  EXPECT_NE(msg.find("35"), std::string::npos) << msg;
  for (const bool binary : {true, false}) {
    for (const std::string ext : {".pcd", ".ply"}) {
      const std::string file = path("no_such_dir/cloud" + ext);
      EXPECT_NE(errorOf([&] { writePointCloud(file, makeFrame(false), binary); }).find(file),
                std::string::npos);
    }
  }
}

}  // namespace
}  // namespace dangermap::io
