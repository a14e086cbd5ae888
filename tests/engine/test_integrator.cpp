#include <gtest/gtest.h>
#include <octomap/OcTree.h>

#include <array>
#include <atomic>
#include <map>
#include <numeric>
#include <set>
#include <thread>
#include <tuple>

#include "common/octomap_keys.hpp"
#include "common/simd_levels.hpp"
#include "common/synthetic.hpp"
#include "dangermap/engine/integrator.hpp"
#include "dangermap/error.hpp"
#include "dangermap/kernels/transform_crop.hpp"
#include "dangermap/kernels/voxel_downsample.hpp"

namespace dangermap {
namespace {

using engine::FrameStatus;
using engine::FreeSpaceBackend;
using engine::Integrator;
using engine::IntegratorConfig;
using engine::OutlierStage;
using engine::RayMode;
using kernels::Frame;
using kernels::VoxelKey;
using testing::Box;

IntegratorConfig plainConfig(RayMode mode, FreeSpaceBackend backend) {
  IntegratorConfig c;
  c.ray_mode = mode;
  c.backend = backend;
  c.preprocess.downsample = false;
  c.preprocess.outlier_stage = OutlierStage::kOff;
  c.num_threads = 2;
  return c;
}

Frame cameraFrame(double stamp, int camera, const std::vector<Box>& boxes,
                  const Eigen::Vector3d& eye, int w = 160, int h = 120) {
  return testing::renderBoxes(boxes, testing::lookAt(eye, {0.0, 0.0, 0.3}), w, h, 0.6 * w, stamp,
                              camera, 0.002, 11 + camera);
}

std::set<VoxelKey> costedKeys(const engine::MapReader& m) {
  std::set<VoxelKey> s;
  m.forEachCosted([&](const VoxelKey& k, float) { s.insert(k); });
  return s;
}

TEST(IntegratorAdmission, RejectsBadFramesAndLeavesTheMapAsItWas) {
  Integrator integ(plainConfig(RayMode::kDiscretized, FreeSpaceBackend::kDda));
  const auto boxes = testing::defaultBoxes();
  const Eigen::Vector3d eye(1.8, 1.2, 1.2);
  ASSERT_EQ(integ.integrate(cameraFrame(1.0, 0, boxes, eye)).status, FrameStatus::kIntegrated);
  const auto before = costedKeys(integ.map());
  ASSERT_GT(before.size(), 100u);

  const std::size_t non_finite_before = integ.counters().points_non_finite;
  Frame empty;
  empty.stamp_s = 2.0;
  EXPECT_EQ(integ.integrate(empty).status, FrameStatus::kEmpty);

  Frame nans = cameraFrame(3.0, 0, boxes, eye);
  for (std::size_t i = 0; i < nans.points.size(); ++i) {
    nans.points.x[i] =
        (i % 2) ? std::numeric_limits<float>::quiet_NaN() : std::numeric_limits<float>::infinity();
  }
  const auto st = integ.integrate(nans);
  EXPECT_EQ(st.status, FrameStatus::kEmpty);
  EXPECT_EQ(st.non_finite, nans.points.size());

  EXPECT_EQ(integ.integrate(cameraFrame(0.5, 0, boxes, eye)).status, FrameStatus::kOutOfOrder);
  EXPECT_EQ(integ.integrate(cameraFrame(1.0, 0, boxes, eye)).status, FrameStatus::kOutOfOrder);
  EXPECT_EQ(integ.integrate(cameraFrame(4.0, 40, boxes, eye)).status, FrameStatus::kBadCamera);
  EXPECT_EQ(integ.integrate(cameraFrame(-1.0, -1, boxes, eye)).status, FrameStatus::kBadCamera);
  EXPECT_EQ(integ.integrate(cameraFrame(std::nan(""), 0, boxes, eye)).status,
            FrameStatus::kBadStamp);

  EXPECT_EQ(costedKeys(integ.map()), before);
  EXPECT_DOUBLE_EQ(integ.map().cameraStamp(0), 1.0);
  const auto& c = integ.counters();
  EXPECT_EQ(c.frames_integrated, 1u);
  EXPECT_EQ(c.frames_empty, 2u);
  EXPECT_EQ(c.frames_out_of_order, 2u);
  EXPECT_EQ(c.frames_bad_camera, 2u);
  EXPECT_EQ(c.frames_bad_stamp, 1u);
  EXPECT_EQ(c.points_non_finite - non_finite_before, nans.points.size());

  // A camera other than 0 may still deliver an older stamp: cameras are independent.
  EXPECT_EQ(integ.integrate(cameraFrame(0.5, 1, boxes, {-1.8, 1.2, 1.2})).status,
            FrameStatus::kIntegrated);
}

TEST(IntegratorAdmission, NonFinitePointsAreDroppedAndCounted) {
  Integrator integ(plainConfig(RayMode::kExact, FreeSpaceBackend::kDda));
  Frame f = cameraFrame(1.0, 0, testing::defaultBoxes(), {1.8, 1.2, 1.2});
  Frame g = f;
  std::size_t poisoned = 0;
  for (std::size_t i = 0; i < g.points.size(); i += 7) {
    g.points.y[i] = std::numeric_limits<float>::infinity();
    ++poisoned;
  }
  Integrator ref(plainConfig(RayMode::kExact, FreeSpaceBackend::kDda));
  const auto st = integ.integrate(g);
  EXPECT_EQ(st.status, FrameStatus::kIntegrated);
  EXPECT_GE(st.non_finite, poisoned);
  // Every voxel marked comes from a finite point: the costed set is a subset of the clean one.
  ref.integrate(f);
  const auto clean = costedKeys(ref.map());
  for (const auto& k : costedKeys(integ.map())) EXPECT_TRUE(clean.count(k));
}

TEST(IntegratorFreeSpace, VacatedVoxelsDecayOccludedVoxelsHold) {
  auto cfg = plainConfig(RayMode::kExact, FreeSpaceBackend::kDda);
  Integrator integ(cfg);
  // A wall behind the workspace (outside the crop) that the camera sees through the space.
  auto scene = testing::defaultBoxes();
  scene.push_back({{-1.7, -2.0, -0.05}, {-1.6, 2.0, 2.0}});
  auto with = scene;
  const Box person{{0.0, -0.1, 0.0}, {0.1, 0.0, 0.8}};
  with.push_back(person);
  const Eigen::Vector3d eye(1.8, 0.3, 1.0);
  integ.integrate(cameraFrame(0.0, 0, with, eye));
  const auto& map = integ.map();
  // A voxel on the person's camera-facing side and one hidden behind the table box.
  const VoxelKey front = map.keyOf({0.095, -0.05, 0.6});
  ASSERT_FLOAT_EQ(map.cost(front), 0.999f);
  // The person leaves: the camera now sees through its voxels to the floor.
  const auto st = integ.integrate(cameraFrame(0.1, 0, scene, eye));
  EXPECT_GT(st.observed_free, 0u);
  EXPECT_NEAR(map.cost(front), 0.999f + std::log(0.999f) * 0.1f * 0.3f, 1e-6f);
  EXPECT_FALSE(map.isOccupiedNow(front));
  // Floor voxels right behind the table box (as seen from the camera) are never crossed:
  // they keep whatever they had. Put a cost there and check that it holds.
  const VoxelKey hidden = map.keyOf({0.2, -0.05, -0.02});
  integ.map().setCost(hidden, 0.7f, 0.1);
  integ.integrate(cameraFrame(0.2, 0, scene, eye));
  EXPECT_FLOAT_EQ(map.cost(hidden), 0.7f);
}

// OctoMap gets the points our pipeline sees: base-frame points p with the sensor at o, given
// to dangermap as camera-frame points p − o under a pure translation (so both sides hold the
// same floats).
struct SharedInput {
  Frame frame;
  octomap::Pointcloud cloud;
  octomap::point3d origin;
};

SharedInput shareFrame(const Frame& camera_frame, float crop_radius) {
  SharedInput s;
  const Eigen::Isometry3f T = camera_frame.T_base_cam.cast<float>();
  const Eigen::Vector3f o = T.translation();
  s.origin = octomap::point3d(o.x(), o.y(), o.z());
  s.frame = camera_frame;
  s.frame.organised = false;
  s.frame.points.clear();
  s.frame.T_base_cam = Eigen::Isometry3d::Identity();
  s.frame.T_base_cam.translation() = o.cast<double>();
  for (std::size_t i = 0; i < camera_frame.points.size(); ++i) {
    const Eigen::Vector3f p = T * camera_frame.points.point(i);
    if (!p.allFinite() || p.norm() > crop_radius) continue;
    const Eigen::Vector3f rel = p - o;
    s.frame.points.push_back(rel.x(), rel.y(), rel.z());
    const Eigen::Vector3f back(rel.x() + o.x(), rel.y() + o.y(), rel.z() + o.z());
    s.cloud.push_back(back.x(), back.y(), back.z());
  }
  return s;
}

void expectAgreement(RayMode mode, const Frame& camera_frame) {
  const SharedInput in = shareFrame(camera_frame, 1.5f);
  ASSERT_GT(in.cloud.size(), 1000u);
  Integrator integ(plainConfig(mode, FreeSpaceBackend::kDda));
  std::vector<VoxelKey> occ, fr;
  integ.computeUpdateKeys(in.frame, occ, fr);

  octomap::OcTree tree(0.05);
  octomap::KeySet free_cells, occupied_cells;
  if (mode == RayMode::kExact) {
    tree.computeUpdate(in.cloud, in.origin, free_cells, occupied_cells, -1.0);
  } else {
    tree.computeDiscreteUpdate(in.cloud, in.origin, free_cells, occupied_cells, -1.0);
  }
  const auto ref_occ = testing::fromOctomap(occupied_cells);
  const auto ref_free = testing::fromOctomap(free_cells);
  const std::size_t d_occ = testing::symmetricDifference(occ, ref_occ);
  const std::size_t d_free = testing::symmetricDifference(fr, ref_free);
  std::cout << "  " << engine::toString(mode) << ": occupied " << occ.size() << " (OctoMap "
            << ref_occ.size() << ", " << d_occ << " differ), free " << fr.size() << " (OctoMap "
            << ref_free.size() << ", " << d_free << " differ)\n";
  EXPECT_LE(double(d_occ), 1e-3 * ref_occ.size());
  EXPECT_LE(double(d_free), 1e-3 * ref_free.size());
}

TEST(IntegratorOctomapAgreement, ExactModeMatchesComputeUpdate) {
  for (int cam = 0; cam < 3; ++cam) {
    const Eigen::Vector3d eye = cam == 0   ? Eigen::Vector3d(1.9, 1.1, 1.3)
                                : cam == 1 ? Eigen::Vector3d(-1.6, 1.6, 1.1)
                                           : Eigen::Vector3d(0.1, 0.05, 2.3);
    expectAgreement(RayMode::kExact, cameraFrame(0.0, cam, testing::defaultBoxes(), eye, 256, 212));
  }
}

TEST(IntegratorOctomapAgreement, DiscretizedModeMatchesComputeDiscreteUpdate) {
  for (int cam = 0; cam < 3; ++cam) {
    const Eigen::Vector3d eye = cam == 0   ? Eigen::Vector3d(1.9, 1.1, 1.3)
                                : cam == 1 ? Eigen::Vector3d(-1.6, 1.6, 1.1)
                                           : Eigen::Vector3d(0.1, 0.05, 2.3);
    expectAgreement(RayMode::kDiscretized,
                    cameraFrame(0.0, cam, testing::defaultBoxes(), eye, 256, 212));
  }
}

// A sequence in which an obstacle moves: the three backends must leave identical maps.
std::vector<Frame> movingObstacleSequence(int width = 200, int height = 160) {
  std::vector<Frame> frames;
  const Eigen::Vector3d eye(1.9, 0.8, 1.2);
  for (int i = 0; i < 8; ++i) {
    auto boxes = testing::defaultBoxes();
    const double y = -0.6 + 0.15 * i;
    boxes.push_back({{-0.1, y, 0.0}, {0.0, y + 0.1, 0.9}});
    frames.push_back(cameraFrame(0.1 * i, 0, boxes, eye, width, height));
  }
  return frames;
}

std::map<VoxelKey, float> costs(const engine::MapReader& m) {
  std::map<VoxelKey, float> out;
  m.forEachCosted([&](const VoxelKey& k, float c) { out[k] = c; });
  return out;
}

// At every SIMD level this CPU has: the projective backend's tile tests differ by level.
TEST(IntegratorBackends, ProjectiveAndEmbreeEqualDdaOnCostedVoxels) {
  for (const kernels::SimdLevel level : test::simdLevelsOnThisCpu()) {
    const test::ScopedSimdCap cap(level);
    SCOPED_TRACE(kernels::toString(level));
    const auto frames = movingObstacleSequence();
    Integrator dda(plainConfig(RayMode::kExact, FreeSpaceBackend::kDda));
    Integrator proj(plainConfig(RayMode::kExact, FreeSpaceBackend::kProjective));
    Integrator emb(plainConfig(RayMode::kExact, FreeSpaceBackend::kEmbree));
    std::size_t free_total = 0;
    for (const auto& f : frames) {
      const auto a = dda.integrate(f);
      const auto b = proj.integrate(f);
      const auto c = emb.integrate(f);
      EXPECT_EQ(b.backend, FreeSpaceBackend::kProjective);
      EXPECT_EQ(c.backend, FreeSpaceBackend::kEmbree);
      EXPECT_EQ(a.observed_free, b.observed_free) << "projective, stamp " << f.stamp_s;
      EXPECT_EQ(a.observed_free, c.observed_free) << "embree, stamp " << f.stamp_s;
      free_total += a.observed_free;
    }
    EXPECT_GT(free_total, 50u);
    auto listDifferences = [](const std::map<VoxelKey, float>& a,
                              const std::map<VoxelKey, float>& b, const char* name) {
      std::size_t n = 0;
      for (const auto& [k, c] : a) {
        auto it = b.find(k);
        if (it == b.end() || it->second != c) {
          if (n++ < 10) {
            std::cout << "  " << name << " differs at (" << k.x << ", " << k.y << ", " << k.z
                      << "): dda " << c << ", other " << (it == b.end() ? 0.0f : it->second)
                      << "\n";
          }
        }
      }
      return n;
    };
    EXPECT_EQ(listDifferences(costs(dda.map()), costs(proj.map()), "projective"), 0u);
    EXPECT_EQ(listDifferences(costs(dda.map()), costs(emb.map()), "embree"), 0u);
  }
}

// The projective backend's pixel pass runs in bands of 16 rows and takes 4×4 tile and 16×16
// coarse maxima: an image whose sides are multiples of neither, with and without a maximum
// range (which cuts rays in the pixel pass), gives the DDA's answer.
TEST(IntegratorBackends, ProjectiveEqualsDdaOnImagesOfAnySize) {
  for (const double max_range : {-1.0, 1.6}) {
    SCOPED_TRACE(max_range);
    auto cd = plainConfig(RayMode::kExact, FreeSpaceBackend::kDda);
    auto cp = plainConfig(RayMode::kExact, FreeSpaceBackend::kProjective);
    cd.max_range_m = cp.max_range_m = max_range;
    Integrator dda(cd), proj(cp);
    std::size_t free_total = 0;
    for (const auto& f : movingObstacleSequence(203, 157)) {
      const auto a = dda.integrate(f);
      const auto b = proj.integrate(f);
      ASSERT_EQ(b.backend, FreeSpaceBackend::kProjective);
      EXPECT_EQ(a.observed_free, b.observed_free) << "stamp " << f.stamp_s;
      free_total += a.observed_free;
    }
    EXPECT_GT(free_total, 50u);
    EXPECT_EQ(costs(dda.map()), costs(proj.map()));
  }
}

// The projective backend tries first the pixel that crossed a voxel on the camera's last
// frame. A camera that moves between frames (a wrist camera) makes those hints wrong; the
// answer must still be the DDA's.
TEST(IntegratorBackends, ProjectiveEqualsDdaWhenTheCameraMoves) {
  for (const kernels::SimdLevel level : test::simdLevelsOnThisCpu()) {
    const test::ScopedSimdCap cap(level);
    SCOPED_TRACE(kernels::toString(level));
    // Exact mode: the projective backend casts a ray per pixel in either mode (the DDA per
    // endpoint voxel in discretized mode).
    Integrator dda(plainConfig(RayMode::kExact, FreeSpaceBackend::kDda));
    Integrator proj(plainConfig(RayMode::kExact, FreeSpaceBackend::kProjective));
    std::size_t free_total = 0;
    for (int i = 0; i < 8; ++i) {
      auto boxes = testing::defaultBoxes();
      const double y = -0.6 + 0.15 * i;
      boxes.push_back({{-0.1, y, 0.0}, {0.0, y + 0.1, 0.9}});
      // Still for three frames (the hints hold), then a new viewpoint every frame.
      const double a = i < 3 ? 0.0 : 0.25 * (i - 2);
      const Eigen::Vector3d eye(1.9 * std::cos(a) - 0.8 * std::sin(a),
                                1.9 * std::sin(a) + 0.8 * std::cos(a), 1.2 + 0.05 * i);
      const Frame f = cameraFrame(0.1 * i, 0, boxes, eye, 200, 160);
      const auto sa = dda.integrate(f);
      const auto sb = proj.integrate(f);
      ASSERT_EQ(sb.backend, FreeSpaceBackend::kProjective);
      EXPECT_EQ(sa.observed_free, sb.observed_free) << "frame " << i;
      free_total += sa.observed_free;
    }
    EXPECT_GT(free_total, 50u);
    EXPECT_EQ(costs(dda.map()), costs(proj.map()));
  }
}

TEST(IntegratorThreads, OneAndTwoThreadsGiveTheSameMap) {
  const auto frames = movingObstacleSequence();
  auto c1 = plainConfig(RayMode::kDiscretized, FreeSpaceBackend::kDda);
  c1.num_threads = 1;
  for (const bool split : {true, false}) {
    auto c2 = c1;
    c2.num_threads = 2;
    c2.split_single_frames = split;
    Integrator one(c1), two(c2);
    for (const auto& f : frames) {
      one.integrate(f);
      two.integrate(f);
    }
    EXPECT_EQ(costs(one.map()), costs(two.map())) << "split " << split;
  }
}

using CostedVoxel = std::tuple<int, int, int, float, double>;  // key, cost, last update

// The map's costed voxels with their cost and last update, in the map's order.
std::vector<CostedVoxel> costedVoxels(const Integrator& integ) {
  std::vector<CostedVoxel> m;
  integ.map().forEachCosted([&](const VoxelKey& k, float cost) {
    m.emplace_back(k.x, k.y, k.z, cost, integ.map().lastUpdate(k));
  });
  return m;
}

// The counts of a frame that the thread tests compare.
void appendCounts(const engine::FrameStats& st, std::vector<std::size_t>& n) {
  n.insert(n.end(), {st.occupied_voxels, st.observed_free, st.rays, st.outliers, st.apply.decayed,
                     st.apply.removed});
}

// The snapshot's occupied-now centres, in order (read by the reflex monitor by index).
std::vector<std::array<float, 3>> occupiedNowCentres(const Integrator& integ) {
  std::vector<std::array<float, 3>> centres;
  for (const auto& p : integ.snapshot()->occupiedNowCentres()) {
    centres.push_back({p.x(), p.y(), p.z()});
  }
  return centres;
}

// Every parallel stage (transform ranges, endpoint dedup by slabs, projective free space by
// block tasks) against the one-thread run: the same map, voxel for voxel and in the same
// order, the same stamps and the same per-frame counts, in each mode and backend and with the
// default pipeline. Frames of 256×200 pixels, so that the transform splits into ranges.
TEST(IntegratorThreads, OneTwoAndThreeThreadsGiveTheSameMapInEveryMode) {
  const std::vector<Frame> frames = movingObstacleSequence(256, 200);
  struct Case {
    const char* name;
    IntegratorConfig config;
  };
  std::vector<Case> cases;
  cases.push_back({"discretized/dda", plainConfig(RayMode::kDiscretized, FreeSpaceBackend::kDda)});
  cases.push_back(
      {"discretized/auto", plainConfig(RayMode::kDiscretized, FreeSpaceBackend::kAuto)});
  cases.push_back(
      {"exact/projective", plainConfig(RayMode::kExact, FreeSpaceBackend::kProjective)});
  cases.push_back({"exact/embree", plainConfig(RayMode::kExact, FreeSpaceBackend::kEmbree)});
  cases.push_back({"default pipeline", IntegratorConfig{}});
  for (auto& c : cases) {
    std::vector<std::vector<CostedVoxel>> maps;
    std::vector<std::vector<std::size_t>> counts;
    std::vector<std::vector<std::array<float, 3>>> occupied_now;
    for (int threads : {1, 2, 3}) {
      c.config.num_threads = threads;
      Integrator integ(c.config);
      std::vector<std::size_t> n;
      for (const auto& f : frames) appendCounts(integ.integrate(f), n);
      maps.push_back(costedVoxels(integ));
      counts.push_back(std::move(n));
      occupied_now.push_back(occupiedNowCentres(integ));
    }
    ASSERT_GT(maps[0].size(), 100u) << c.name;
    ASSERT_GT(occupied_now[0].size(), 100u) << c.name;
    for (std::size_t t = 1; t < maps.size(); ++t) {
      EXPECT_EQ(maps[0], maps[t]) << c.name << ", " << t + 1 << " threads";
      EXPECT_EQ(counts[0], counts[t]) << c.name << ", " << t + 1 << " threads";
      EXPECT_EQ(occupied_now[0], occupied_now[t]) << c.name << ", " << t + 1 << " threads";
    }
  }
}

// Batches of frames from three cameras (three frames, one, two), which the threads take a
// frame each: the same map, counts and occupied-now layer as on one thread.
TEST(IntegratorThreads, BatchesGiveTheSameMapOnOneTwoAndThreeThreads) {
  const std::array<Eigen::Vector3d, 3> eyes{Eigen::Vector3d(1.9, 0.8, 1.2),
                                            Eigen::Vector3d(1.4, -1.3, 1.0),
                                            Eigen::Vector3d(-0.3, 0.2, 2.0)};
  std::vector<std::vector<Frame>> batches;
  for (int i = 0; i < 6; ++i) {
    auto boxes = testing::defaultBoxes();
    const double y = -0.6 + 0.2 * i;
    boxes.push_back({{-0.1, y, 0.0}, {0.0, y + 0.1, 0.9}});
    std::vector<Frame> batch;
    for (int cam = 0; cam < 3; ++cam) {
      if (i % 3 == 1 && cam != 0) continue;  // a batch of one frame
      if (i % 3 == 2 && cam == 0) continue;  // a batch of two
      batch.push_back(cameraFrame(0.1 * i + 0.01 * cam, cam, boxes, eyes[cam], 256, 200));
    }
    batches.push_back(std::move(batch));
  }
  for (IntegratorConfig config :
       {plainConfig(RayMode::kDiscretized, FreeSpaceBackend::kAuto), IntegratorConfig{}}) {
    std::vector<std::vector<CostedVoxel>> maps;
    std::vector<std::vector<std::size_t>> counts;
    std::vector<std::vector<std::array<float, 3>>> occupied_now;
    for (int threads : {1, 2, 3}) {
      config.num_threads = threads;
      Integrator integ(config);
      std::vector<std::size_t> n;
      for (const auto& b : batches) {
        for (const auto& st : integ.integrateBatch(b)) {
          ASSERT_EQ(st.status, FrameStatus::kIntegrated);
          appendCounts(st, n);
        }
      }
      maps.push_back(costedVoxels(integ));
      counts.push_back(std::move(n));
      occupied_now.push_back(occupiedNowCentres(integ));
    }
    ASSERT_GT(maps[0].size(), 100u);
    ASSERT_GT(occupied_now[0].size(), 100u);
    for (std::size_t t = 1; t < maps.size(); ++t) {
      EXPECT_EQ(maps[0], maps[t]) << t + 1 << " threads";
      EXPECT_EQ(counts[0], counts[t]) << t + 1 << " threads";
      EXPECT_EQ(occupied_now[0], occupied_now[t]) << t + 1 << " threads";
    }
  }
}

TEST(IntegratorSnapshot, ReadersSeeConsistentSnapshotsDuringIntegration) {
  const auto frames = movingObstacleSequence();
  // One integrator thread (TBB runs inline) against one reader thread: what TSan checks here
  // is the snapshot hand-over, not TBB's own scheduling (TBB is not built for TSan).
  auto cfg = plainConfig(RayMode::kDiscretized, FreeSpaceBackend::kDda);
  cfg.num_threads = 1;
  Integrator integ(cfg);
  integ.integrate(frames[0]);
  std::atomic<bool> stop{false};
  std::atomic<int> reads{0};
  std::atomic<int> bad{0};
  std::thread reader([&] {
    while (!stop.load()) {
      const auto snap = integ.snapshot();
      std::size_t n = 0;
      snap->forEachCosted([&](const VoxelKey& k, float c) {
        ++n;
        if (!(c > 0.0f && c <= 0.999f) || snap->cost(k) != c) ++bad;
      });
      if (n != snap->costedCount()) ++bad;
      ++reads;
    }
  });
  std::uint64_t last_seq = 0;
  for (int rep = 0; rep < 5; ++rep) {
    for (std::size_t i = 1; i < frames.size(); ++i) {
      Frame f = frames[i];
      f.stamp_s += rep;
      integ.integrate(f);
      const auto snap = integ.snapshot();
      EXPECT_GT(snap->sequence(), last_seq);
      last_seq = snap->sequence();
    }
  }
  // A snapshot taken earlier does not change while the map moves on.
  const auto held = integ.snapshot();
  const auto held_costs = costs(*held);
  Frame f = frames[1];
  f.stamp_s = 100.0;
  integ.integrate(f);
  EXPECT_EQ(costs(*held), held_costs);
  stop = true;
  reader.join();
  EXPECT_GT(reads.load(), 0);
  EXPECT_EQ(bad.load(), 0);
}

TEST(IntegratorSnapshot, OccupiedNowCentresAreGatheredOnceForConcurrentReaders) {
  const auto frames = movingObstacleSequence();
  auto cfg = plainConfig(RayMode::kDiscretized, FreeSpaceBackend::kDda);
  cfg.num_threads = 1;
  Integrator integ(cfg);
  for (const auto& f : frames) integ.integrate(f);
  const auto held = integ.snapshot();
  // The keys the centres must come from, taken before the map moves on.
  std::vector<std::array<float, 3>> expected;
  for (const auto& k : held->occupiedNowKeys(held->latestStamp())) {
    const Eigen::Vector3f c = held->centreOf(k).cast<float>();
    expected.push_back({c.x(), c.y(), c.z()});
  }
  ASSERT_FALSE(expected.empty());
  // The map moves on (the obstacle elsewhere, later) before anybody reads the centres.
  Frame later = frames.front();
  later.stamp_s = frames.back().stamp_s + 10.0;
  integ.integrate(later);
  // Four readers ask the held snapshot at once: one gathers, all see the same centres.
  std::vector<std::vector<std::array<float, 3>>> seen(4);
  std::vector<double> nearest(4);
  const Eigen::Vector3d probe(0.3, 0.1, 0.2);
  {
    std::vector<std::thread> readers;
    for (int t = 0; t < 4; ++t) {
      readers.emplace_back([&, t] {
        nearest[t] = held->nearestOccupiedNow(probe).first;
        for (const auto& p : held->occupiedNowCentres()) seen[t].push_back({p.x(), p.y(), p.z()});
      });
    }
    for (auto& r : readers) r.join();
  }
  double brute = std::numeric_limits<double>::infinity();
  for (const auto& c : expected) {
    brute = std::min(brute, (Eigen::Vector3d(c[0], c[1], c[2]) - probe).norm());
  }
  for (int t = 0; t < 4; ++t) {
    EXPECT_EQ(seen[t], expected) << "reader " << t;
    EXPECT_NEAR(nearest[t], brute, 1e-6) << "reader " << t;
  }
}

TEST(IntegratorConfig, InvalidConfigThrows) {
  IntegratorConfig c;
  c.num_threads = -2;
  EXPECT_THROW(Integrator{c}, Error);
  c = IntegratorConfig{};
  c.max_cameras = 33;
  EXPECT_THROW(Integrator{c}, Error);
  c = IntegratorConfig{};
  c.preprocess.crop.min_range_m = 5.0f;
  c.preprocess.crop.max_range_m = 1.0f;
  EXPECT_THROW(Integrator{c}, Error);
}

}  // namespace
}  // namespace dangermap

namespace dangermap {
namespace {

// The default pipeline (downsample at the map resolution fused with the voxel pass, centroid
// outlier test): isolated flying points are not occupied; surfaces are.
TEST(IntegratorDefaultPipeline, CentroidOutlierTestDropsIsolatedPoints) {
  IntegratorConfig cfg;  // defaults: downsample, outliers after downsample, discretized
  cfg.num_threads = 1;
  Integrator integ(cfg);
  Frame f = cameraFrame(0.0, 0, testing::defaultBoxes(), {1.8, 0.9, 1.2}, 200, 160);
  // Replace a few pixels by isolated points hanging in the air, 30 cm apart.
  std::vector<VoxelKey> lonely;
  const Eigen::Isometry3d T_cam_base = f.T_base_cam.inverse();
  for (int i = 0; i < 6; ++i) {
    const Eigen::Vector3d p_base(0.9 - 0.3 * i, -0.8 + 0.3 * i, 0.9 + 0.05 * i);
    const Eigen::Vector3f q = (T_cam_base * p_base).cast<float>();
    const std::size_t pixel = 1000 + 3000 * i;
    f.points.x[pixel] = q.x();
    f.points.y[pixel] = q.y();
    f.points.z[pixel] = q.z();
    lonely.push_back(integ.map().keyOf(f.T_base_cam * q.cast<double>()));
  }
  const auto st = integ.integrate(f);
  ASSERT_EQ(st.status, FrameStatus::kIntegrated);
  EXPECT_GE(st.outliers, lonely.size());
  for (const auto& k : lonely) EXPECT_FLOAT_EQ(integ.map().cost(k), 0.0f) << k.x;
  // The table top and pillar are there.
  EXPECT_FLOAT_EQ(integ.map().costAt({0.45, -0.05, 0.34}), 0.999f);
  EXPECT_FLOAT_EQ(integ.map().costAt({-0.36, 0.45, 0.5}), 0.999f);
  // Few surface voxels are lost.
  EXPECT_LT(st.outliers, st.occupied_voxels / 20 + lonely.size());
}

// The default pipeline's outlier test on the leaf centroids (PreprocessConfig: the mean
// distance to the k nearest centroids among the 26 neighbouring voxels, each capped at 2·res
// and the missing ones counted at 2·res; outliers above mean + m·σ, σ of the sample) written
// out plainly over kernels::transformCropReference and kernels::voxelDownsampleReference,
// against the fused pass: the same voxels kept, the same count dropped. The frame has points
// hanging in the air, alone and in pairs, so that both sides drop some.
TEST(IntegratorDefaultPipeline, CentroidOutlierTestEqualsAPlainReference) {
  IntegratorConfig cfg;  // downsample at the map resolution, outliers after it
  cfg.preprocess.flying_pixel_filter = false;
  cfg.num_threads = 1;
  Frame f = cameraFrame(0.0, 0, testing::defaultBoxes(), {1.8, 0.9, 1.2}, 200, 160);
  const Eigen::Isometry3d T_cam_base = f.T_base_cam.inverse();
  for (int i = 0; i < 12; ++i) {
    // Pairs 7 cm apart (neighbouring voxels, so each has one centroid near it) and singles.
    const Eigen::Vector3d p_base(0.9 - 0.15 * i, -0.8 + 0.14 * i, 0.8 + 0.03 * (i % 3));
    for (int twin = 0; twin < (i % 2 == 0 ? 2 : 1); ++twin) {
      const Eigen::Vector3f q =
          (T_cam_base * (p_base + Eigen::Vector3d(0.0, 0.0, 0.07 * twin))).cast<float>();
      const std::size_t pixel = 900 + 2400 * i + 7 * twin;
      f.points.x[pixel] = q.x();
      f.points.y[pixel] = q.y();
      f.points.z[pixel] = q.z();
    }
  }
  Integrator integ(cfg);
  const auto st = integ.integrate(f);
  ASSERT_EQ(st.status, FrameStatus::kIntegrated);

  // The reference.
  const double res = cfg.map.resolution_m;
  kernels::PointsSoA base, centroids;
  kernels::transformCropReference(f.points, f.T_base_cam.cast<float>(), cfg.preprocess.crop, base);
  kernels::voxelDownsampleReference(base, {static_cast<float>(res), 0}, centroids);
  std::map<VoxelKey, Eigen::Vector3f> leaf;
  for (std::size_t i = 0; i < centroids.size(); ++i) {
    leaf[integ.map().keyOf(centroids.point(i).cast<double>())] = centroids.point(i);
  }
  const int k = cfg.preprocess.outliers.mean_k;
  const double cap = 2.0 * res;
  std::map<VoxelKey, double> mean_dist;
  for (const auto& [key, c] : leaf) {
    std::vector<double> d;
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          if (dx == 0 && dy == 0 && dz == 0) continue;
          const auto it = leaf.find({key.x + dx, key.y + dy, key.z + dz});
          if (it != leaf.end()) d.push_back(std::min(double((it->second - c).norm()), cap));
        }
      }
    }
    std::sort(d.begin(), d.end());
    d.resize(static_cast<std::size_t>(k), cap);  // the missing ones at 2·res
    mean_dist[key] = std::accumulate(d.begin(), d.end(), 0.0) / k;
  }
  double sum = 0.0;
  for (const auto& [key, m] : mean_dist) sum += m;
  const double mean = sum / static_cast<double>(mean_dist.size());
  double ss = 0.0;
  for (const auto& [key, m] : mean_dist) ss += (m - mean) * (m - mean);
  const double sigma = std::sqrt(ss / static_cast<double>(mean_dist.size() - 1));
  const double threshold = mean + cfg.preprocess.outliers.stddev_mul * sigma;
  std::set<VoxelKey> kept;
  std::size_t dropped = 0;
  for (const auto& [key, m] : mean_dist) {
    if (m > threshold) {
      ++dropped;
    } else {
      kept.insert(key);
    }
  }
  EXPECT_GE(dropped, 6u);  // at least the singles
  EXPECT_EQ(st.outliers, dropped);
  EXPECT_EQ(st.occupied_voxels, kept.size());
  // On an empty map the voxels kept are the costed ones.
  EXPECT_EQ(costedKeys(integ.map()), kept);
}

// The fused pass (crop, keys, deduplication and leaf centroids in one sweep through the
// workspace cells) against the separate passes it replaces (the crop, kernels::voxelDownsample,
// then the keys), which a max range (here longer than any ray) selects: the same map and the
// same per-frame counts, in both ray modes and with the flying-pixel filter and the crop's
// pass-through rays of the default pipeline.
TEST(IntegratorDefaultPipeline, FusedDownsampleEqualsTheSeparatePasses) {
  const std::vector<Frame> frames = movingObstacleSequence(256, 200);
  for (const RayMode mode : {RayMode::kDiscretized, RayMode::kExact}) {
    IntegratorConfig fused_cfg;
    fused_cfg.ray_mode = mode;
    fused_cfg.preprocess.outlier_stage = OutlierStage::kOff;
    fused_cfg.preprocess.crop.radius_m = 1.2f;  // the scene reaches past it: pass-through rays
    fused_cfg.num_threads = 1;
    IntegratorConfig separate_cfg = fused_cfg;
    separate_cfg.max_range_m = 1000.0;
    Integrator fused(fused_cfg), separate(separate_cfg);
    std::size_t cropped = 0;
    for (const auto& f : frames) {
      const auto a = fused.integrate(f);
      const auto b = separate.integrate(f);
      ASSERT_EQ(a.status, FrameStatus::kIntegrated);
      ASSERT_EQ(b.status, FrameStatus::kIntegrated);
      EXPECT_EQ(a.occupied_voxels, b.occupied_voxels) << "stamp " << f.stamp_s;
      EXPECT_EQ(a.observed_free, b.observed_free) << "stamp " << f.stamp_s;
      EXPECT_EQ(a.cropped, b.cropped) << "stamp " << f.stamp_s;
      cropped += a.cropped;
    }
    EXPECT_GT(cropped, 0u);
    const auto a = costs(fused.map()), b = costs(separate.map());
    EXPECT_GT(a.size(), 100u);
    EXPECT_EQ(a, b) << (mode == RayMode::kExact ? "exact" : "discretized");
  }
}

// The flying-pixel filter follows the sensor: time-of-flight and unknown frames are filtered,
// structured-light and stereo frames only with flying_pixel_filter_all_sensors.
TEST(IntegratorDefaultPipeline, FlyingPixelFilterFollowsTheSensor) {
  Frame f = cameraFrame(0.0, 0, testing::defaultBoxes(), {1.8, 0.9, 1.2}, 200, 160);
  // Pixels pulled 40 % nearer than the surface behind them: no neighbour within the jump.
  std::size_t planted = 0;
  for (std::size_t pixel = 2000; pixel < f.points.size(); pixel += 2711) {
    if (!std::isfinite(f.points.z[pixel])) continue;
    f.points.x[pixel] *= 0.6f;
    f.points.y[pixel] *= 0.6f;
    f.points.z[pixel] *= 0.6f;
    ++planted;
  }
  ASSERT_GE(planted, 5u);
  auto flyingDropped = [&](kernels::DepthSensor sensor, bool all_sensors) {
    IntegratorConfig cfg;
    cfg.num_threads = 1;
    cfg.preprocess.flying_pixel_filter_all_sensors = all_sensors;
    Integrator integ(cfg);
    Frame g = f;
    g.camera.sensor = sensor;
    const auto st = integ.integrate(g);
    EXPECT_EQ(st.status, FrameStatus::kIntegrated);
    return st.flying_pixels;
  };
  EXPECT_GE(flyingDropped(kernels::DepthSensor::kTimeOfFlight, false), planted);
  EXPECT_GE(flyingDropped(kernels::DepthSensor::kUnknown, false), planted);
  EXPECT_EQ(flyingDropped(kernels::DepthSensor::kStructuredLight, false), 0u);
  EXPECT_EQ(flyingDropped(kernels::DepthSensor::kStereo, false), 0u);
  EXPECT_GE(flyingDropped(kernels::DepthSensor::kStructuredLight, true), planted);
}

// The default pipeline on organised frames clears space with every pixel (projective).
TEST(IntegratorDefaultPipeline, MovingObstacleLeavesADecayingTrail) {
  IntegratorConfig cfg;
  Integrator integ(cfg);
  const auto frames = movingObstacleSequence();
  for (const auto& f : frames) {
    const auto st = integ.integrate(f);
    EXPECT_EQ(st.backend, FreeSpaceBackend::kProjective);
  }
  // Where the obstacle started: costed, decayed below 0.999, not occupied now.
  const VoxelKey start = integ.map().keyOf({-0.025, -0.55, 0.2});  // the floor shows behind it
  const float c = integ.map().cost(start);
  EXPECT_GT(c, 0.5f);
  EXPECT_LT(c, 0.999f);
  EXPECT_FALSE(integ.map().isOccupiedNow(start));
  // Where it is now: occupied.
  EXPECT_FLOAT_EQ(integ.map().costAt({-0.025, -0.6 + 0.15 * 7 + 0.05, 0.5}), 0.999f);
}

}  // namespace
}  // namespace dangermap
