#include <gtest/gtest.h>
#include <octomap/ScanGraph.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "dangermap/error.hpp"
#include "dangermap/io/octomap_scans.hpp"
#include "io_test_support.hpp"

namespace dangermap::io {
namespace {

using test::ScratchDirTest;

void writeText(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::binary) << text;
}

std::string readBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

// What every loader promises: stamps 0, 1, …, camera 0, finite points and poses.
std::size_t checkFramesAndCountPoints(const std::vector<kernels::Frame>& frames) {
  std::size_t points = 0;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const kernels::Frame& f = frames[i];
    EXPECT_EQ(f.stamp_s, static_cast<double>(i));
    EXPECT_EQ(f.camera_id, 0);
    EXPECT_FALSE(f.organised);
    EXPECT_EQ(f.camera.fx, 0.0);
    EXPECT_TRUE(f.T_base_cam.matrix().allFinite());
    EXPECT_TRUE(f.T_base_cam.linear().isUnitary(1e-5));
    std::size_t non_finite = 0;
    for (std::size_t k = 0; k < f.points.size(); ++k) non_finite += !f.points.point(k).allFinite();
    EXPECT_EQ(non_finite, 0u) << "frame " << i;
    points += f.points.size();
  }
  return points;
}

TEST(OctomapScans, DefaultPathIsDebians) {
  EXPECT_EQ(defaultOctomapScanPath("scan.dat.bz2"),
            "/usr/share/doc/liboctomap-dev/examples/data/scan.dat.bz2");
}

TEST(OctomapScans, DebianSphericalScanGraphLoads) {
  const std::string file = defaultOctomapScanPath("spherical_scan.graph");
  if (!std::filesystem::exists(file)) GTEST_SKIP() << file << " not installed";
  const auto frames = readScanGraph(file);
  ASSERT_GT(frames.size(), 0u);
  EXPECT_GT(checkFramesAndCountPoints(frames), 0u);
  EXPECT_EQ(readOctomapScans(file).size(), frames.size());
}

TEST(OctomapScans, DebianCompressedScanLoads) {
  const std::string file = defaultOctomapScanPath("scan.dat.bz2");
  if (!std::filesystem::exists(file)) GTEST_SKIP() << file << " not installed";
  // A bare point list: one scan at the origin, as octovis opens it.
  const auto frames = readScanLog(file);
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_GT(checkFramesAndCountPoints(frames), 80000u);
  EXPECT_TRUE(frames[0].T_base_cam.isApprox(Eigen::Isometry3d::Identity()));
  EXPECT_EQ(readOctomapScans(file).size(), 1u);
}

using OctomapScanFiles = ScratchDirTest;

TEST_F(OctomapScanFiles, TruncatedBzip2Rejected) {
  const std::string file = defaultOctomapScanPath("scan.dat.bz2");
  if (!std::filesystem::exists(file)) GTEST_SKIP() << file << " not installed";
  const std::string bytes = readBytes(file);
  writeText(path("cut.dat.bz2"), bytes.substr(0, bytes.size() / 2));
  try {
    readScanLog(path("cut.dat.bz2"));
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(path("cut.dat.bz2")), std::string::npos) << e.what();
  }
  // Concatenated streams decompress to the concatenated texts.
  EXPECT_EQ(bzip2Decompress(bytes + bytes).size(), 2 * bzip2Decompress(bytes).size());
  EXPECT_THROW(bzip2Decompress("BZh9 not really bzip2"), Error);
}

TEST_F(OctomapScanFiles, BarePointListIsOneScanAtTheOrigin) {
  writeText(path("points.dat"), "1 2 3\n-4 5.5 6e-1\n  7 8 9  \n\n");
  const auto frames = readScanLog(path("points.dat"));
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(checkFramesAndCountPoints(frames), 3u);
  EXPECT_EQ(frames[0].points.point(1), Eigen::Vector3f(-4.0f, 5.5f, 0.6f));
  EXPECT_TRUE(frames[0].T_base_cam.isApprox(Eigen::Isometry3d::Identity()));
}

TEST_F(OctomapScanFiles, PlainScanLogPosesAndPoints) {
  // NODE x y z roll pitch yaw: the second node is turned 90° about z.
  writeText(path("log.txt"),
            "# a comment\nNODE 0 0 0 0 0 0\n1 2 3\n4 5 6\n"
            "NODE 1 2 3 0 0 1.5707963267948966\n1 0 0");  // no final newline
  const auto frames = readScanLog(path("log.txt"));
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(checkFramesAndCountPoints(frames), 3u);
  EXPECT_EQ(frames[0].points.point(1), Eigen::Vector3f(4, 5, 6));
  EXPECT_TRUE(frames[0].T_base_cam.isApprox(Eigen::Isometry3d::Identity()));
  const Eigen::Vector3d p_base = frames[1].T_base_cam * frames[1].points.point(0).cast<double>();
  EXPECT_TRUE(p_base.isApprox(Eigen::Vector3d(1, 3, 3), 1e-6)) << p_base.transpose();
}

TEST_F(OctomapScanFiles, ScanGraphRoundTripThroughOctomap) {
  octomap::ScanGraph graph;
  for (int n = 0; n < 3; ++n) {
    auto* cloud = new octomap::Pointcloud();  // owned by the graph
    for (int k = 0; k <= n * 10; ++k) cloud->push_back(0.1f * k, -0.2f * n, 1.0f + k);
    graph.addNode(cloud, octomap::pose6d(n, 2.0 * n, -1.0, 0.1 * n, -0.2, 0.3 * n));
  }
  ASSERT_TRUE(graph.writeBinary(path("g.graph")));
  const auto frames = readScanGraph(path("g.graph"));
  ASSERT_EQ(frames.size(), 3u);
  for (int n = 0; n < 3; ++n) {
    const octomap::ScanNode* node = *(graph.begin() + n);
    ASSERT_EQ(frames[n].points.size(), node->scan->size());
    for (std::size_t k = 0; k < node->scan->size(); ++k) {
      const octomap::point3d p = (*node->scan)[k];
      EXPECT_EQ(frames[n].points.point(k), Eigen::Vector3f(p.x(), p.y(), p.z()));
    }
    // The frame's pose maps a point as octomap's Pose6D does.
    const octomap::point3d q = node->pose.transform(octomap::point3d(0.5f, -1.0f, 2.0f));
    const Eigen::Vector3d ours = frames[n].T_base_cam * Eigen::Vector3d(0.5, -1.0, 2.0);
    EXPECT_TRUE(ours.isApprox(Eigen::Vector3d(q.x(), q.y(), q.z()), 1e-5));
  }
}

TEST_F(OctomapScanFiles, MissingAndCorruptFilesRejected) {
  for (const std::string name : {"none.graph", "none.dat.bz2"}) {
    try {
      readOctomapScans(path(name));
      FAIL() << "expected an Error";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(path(name)), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("no such file"), std::string::npos) << e.what();
    }
  }
  writeText(path("garbage.graph"), "garbage, not a scan graph at all......");
  EXPECT_THROW(readScanGraph(path("garbage.graph")), Error);
  writeText(path("tiny.graph"), "ab");
  EXPECT_THROW(readScanGraph(path("tiny.graph")), Error);
  writeText(path("points_then_text.txt"), "1 2 3\n4 5 6\nseven 8 9\n");
  EXPECT_THROW(readScanLog(path("points_then_text.txt")), Error);
  writeText(path("points_then_node.txt"), "1 2 3\nNODE 0 0 0 0 0 0\n4 5 6\n");
  EXPECT_THROW(readScanLog(path("points_then_node.txt")), Error);
  writeText(path("text.txt"), "hello world\n");
  EXPECT_THROW(readScanLog(path("text.txt")), Error);
  writeText(path("empty.txt"), "");
  EXPECT_THROW(readScanLog(path("empty.txt")), Error);
}

}  // namespace
}  // namespace dangermap::io
