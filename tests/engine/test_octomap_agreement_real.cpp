// Agreement of the integrator's occupied and free key sets with OctoMap's computeUpdate on
// the simulated rig's Kinect V2 frames and on the real scans Debian's liboctomap-dev ships.
#include <gtest/gtest.h>
#include <octomap/OcTree.h>

#include <filesystem>

#include "common/octomap_keys.hpp"
#include "dangermap/engine/integrator.hpp"
#include "dangermap/hw/sim/rig.hpp"
#include "dangermap/io/octomap_scans.hpp"
#include "dangermap/kernels/transform_crop.hpp"

namespace dangermap {
namespace {

using engine::Integrator;
using engine::IntegratorConfig;
using engine::RayMode;
using kernels::Frame;
using kernels::VoxelKey;

// Both sides get the same base-frame points: dangermap's transform kernel output.
void expectAgreement(const Frame& f, const IntegratorConfig& cfg, const char* what) {
  kernels::PointsSoA base;
  kernels::transformCrop(f.points, f.T_base_cam.cast<float>(), cfg.preprocess.crop, base);
  octomap::Pointcloud cloud;
  for (std::size_t i = 0; i < base.size(); ++i) cloud.push_back(base.x[i], base.y[i], base.z[i]);
  const Eigen::Vector3f o = f.T_base_cam.translation().cast<float>();
  const octomap::point3d origin(o.x(), o.y(), o.z());
  Integrator integ(cfg);
  std::vector<VoxelKey> occ, fr;
  integ.computeUpdateKeys(f, occ, fr);
  octomap::OcTree tree(cfg.map.resolution_m);
  octomap::KeySet free_cells, occupied_cells;
  if (cfg.ray_mode == RayMode::kExact) {
    tree.computeUpdate(cloud, origin, free_cells, occupied_cells, cfg.max_range_m);
  } else {
    tree.computeDiscreteUpdate(cloud, origin, free_cells, occupied_cells, cfg.max_range_m);
  }
  const auto ref_occ = testing::fromOctomap(occupied_cells);
  const auto ref_free = testing::fromOctomap(free_cells);
  const std::size_t d_occ = testing::symmetricDifference(occ, ref_occ);
  const std::size_t d_free = testing::symmetricDifference(fr, ref_free);
  std::cout << "  " << what << " " << engine::toString(cfg.ray_mode) << ": occupied " << occ.size()
            << " (" << d_occ << " differ), free " << fr.size() << " (" << d_free << " differ)\n";
  ASSERT_GT(ref_occ.size(), 100u);
  EXPECT_LE(double(d_occ), 1e-3 * ref_occ.size());
  EXPECT_LE(double(d_free), 1e-3 * ref_free.size());
}

IntegratorConfig plain(RayMode mode) {
  IntegratorConfig c;
  c.ray_mode = mode;
  c.backend = engine::FreeSpaceBackend::kDda;
  c.preprocess.downsample = false;
  c.preprocess.outlier_stage = engine::OutlierStage::kOff;
  c.preprocess.cropped_points_clear_space = false;  // OctoMap never sees cropped points
  c.preprocess.flying_pixel_filter = false;         // OctoMap gets every point
  return c;
}

TEST(OctomapAgreementReal, SimulatedRigFrames) {
  auto rig = hw::sim::SimulatedRig::paper(3);
  std::vector<Frame> frames;
  rig.framesUntil(0.5, frames);
  int checked = 0;
  for (const auto& f : frames) {
    if (f.camera_id > 2 || checked >= 6) continue;  // Kinect V2 ×2 and the Kinect V1
    for (RayMode mode : {RayMode::kExact, RayMode::kDiscretized}) {
      // The integrator crops itself; OctoMap gets the same cropped points.
      expectAgreement(f, plain(mode), "rig");
    }
    ++checked;
  }
  EXPECT_EQ(checked, 6);
}

TEST(OctomapAgreementReal, LiboctomapExampleScans) {
  int checked = 0;
  for (const char* name : {"spherical_scan.graph", "scan.dat.bz2"}) {
    const std::string path = io::defaultOctomapScanPath(name);
    if (!std::filesystem::exists(path)) continue;
    const auto frames = io::readOctomapScans(path);
    ASSERT_FALSE(frames.empty());
    for (RayMode mode : {RayMode::kExact, RayMode::kDiscretized}) {
      auto cfg = plain(mode);
      cfg.preprocess.crop.radius_m = 0.0f;  // outdoor/corridor scans: no workspace crop
      cfg.map.resolution_m = 0.1;
      cfg.max_range_m = 10.0;  // OctoMap maxrange semantics: longer rays are cut
      expectAgreement(frames.front(), cfg, name);
    }
    ++checked;
  }
  if (checked == 0) GTEST_SKIP() << "liboctomap-dev example scans not installed";
}

}  // namespace
}  // namespace dangermap
