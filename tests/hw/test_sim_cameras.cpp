#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <thread>
#include <vector>

#include "dangermap/error.hpp"
#include "dangermap/hw/sim/depth_camera.hpp"
#include "dangermap/hw/sim/rig.hpp"
#include "dangermap/hw/sim/scene.hpp"

namespace dangermap::hw::sim {
namespace {

constexpr double kPi = 3.14159265358979323846;

Eigen::Isometry3d at(double x, double y, double z) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

Eigen::Vector3d pointInBase(const kernels::Frame& f, std::size_t i) {
  return f.T_base_cam * f.points.point(i).cast<double>();
}

bool valid(const kernels::Frame& f, std::size_t i) { return std::isfinite(f.points.z[i]); }

std::size_t countValid(const kernels::Frame& f) {
  std::size_t n = 0;
  for (std::size_t i = 0; i < f.points.size(); ++i) n += valid(f, i) ? 1 : 0;
  return n;
}

bool bitIdentical(const kernels::Frame& a, const kernels::Frame& b) {
  const std::size_t n = a.points.size();
  if (n != b.points.size()) return false;
  return std::memcmp(a.points.x.data(), b.points.x.data(), n * sizeof(float)) == 0 &&
         std::memcmp(a.points.y.data(), b.points.y.data(), n * sizeof(float)) == 0 &&
         std::memcmp(a.points.z.data(), b.points.z.data(), n * sizeof(float)) == 0;
}

DepthCameraModel noiseless(DepthCameraModel m) {
  m.noise_enabled = false;
  return m;
}

TEST(SimScene, PlaneHitsAreExact) {
  Scene scene;
  Eigen::Isometry3d T_plane = at(0.2, -0.1, 0.05);
  T_plane.linear() = (Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()) *
                      Eigen::AngleAxisd(-0.2, Eigen::Vector3d::UnitY()))
                         .toRotationMatrix();
  scene.addPlane(3.0, 2.0, T_plane);
  scene.commit();
  const DepthCameraModel model = noiseless(kinectV2());
  const Eigen::Isometry3d T_base_cam =
      lookAt({1.5, 1.0, 1.4}, {0.2, -0.1, 0.0}, Eigen::Vector3d::UnitZ());
  kernels::Frame frame;
  model.renderDepth(scene, T_base_cam, 0.0, 0, frame);
  const Eigen::Vector3d n = T_plane.linear().col(2);
  std::size_t n_valid = 0;
  double worst = 0.0;
  for (std::size_t i = 0; i < frame.points.size(); ++i) {
    if (!valid(frame, i)) continue;
    ++n_valid;
    const Eigen::Vector3d local = T_plane.inverse() * pointInBase(frame, i);
    worst = std::max(worst, std::abs(n.dot(pointInBase(frame, i) - T_plane.translation())));
    EXPECT_LE(std::abs(local.x()), 1.5 + 1e-6);
    EXPECT_LE(std::abs(local.y()), 1.0 + 1e-6);
  }
  EXPECT_GT(n_valid, frame.points.size() / 4);
  EXPECT_LT(worst, 1e-6);
}

TEST(SimScene, SphereHitsAreExact) {
  Scene scene;
  const Eigen::Vector3d centre(0.4, 0.2, 0.3);
  const double radius = 0.25;
  scene.addSphere(radius, centre);
  scene.commit();
  for (const DepthCameraModel& model : {noiseless(kinectV2()), noiseless(kinectV1())}) {
    kernels::Frame frame;
    model.renderDepth(scene, lookAt({1.9, -0.7, 1.1}, centre), 0.0, 0, frame);
    std::size_t n_valid = 0;
    double worst = 0.0;
    for (std::size_t i = 0; i < frame.points.size(); ++i) {
      if (!valid(frame, i)) continue;
      ++n_valid;
      worst = std::max(worst, std::abs((pointInBase(frame, i) - centre).norm() - radius));
    }
    EXPECT_GT(n_valid, 1000u) << model.name;
    EXPECT_LT(worst, 1e-6) << model.name;
  }
}

TEST(SimScene, BoxFaceLandsWhereExpectedInBaseFrame) {
  Scene scene;
  scene.addAxisAlignedBox({-0.2, -0.3, 0.0}, {0.4, 0.3, 0.5});
  scene.commit();
  // Looking along −x at the +x face (x = 0.4) from 1.6 m away, optical axis through (0.4,
  // 0, 0.25): the centre of the image lands at the middle of the face.
  const Eigen::Isometry3d T_base_cam = lookAt({2.0, 0.0, 0.25}, {0.0, 0.0, 0.25});
  DepthCameraModel model = noiseless(kinectV1());
  kernels::Frame frame;
  model.renderDepth(scene, T_base_cam, 1.5, 7, frame);
  EXPECT_EQ(frame.stamp_s, 1.5);
  EXPECT_TRUE(frame.T_base_cam.isApprox(T_base_cam));
  const int u = 320;
  const int v = 240;
  // cx = 319.5: pixel 320 is half a pixel right of the axis.
  const Eigen::Vector3d p = pointInBase(frame, static_cast<std::size_t>(v) * 640 + u);
  EXPECT_NEAR(p.x(), 0.4, 1e-6);
  EXPECT_NEAR(p.y(), 0.5 * 1.6 / 525.0, 1e-6);  // looking along −x, image right is base +y
  EXPECT_NEAR(p.z(), 0.25 - 0.5 * 1.6 / 525.0, 1e-6);
  std::size_t on_face = 0;
  for (std::size_t i = 0; i < frame.points.size(); ++i) {
    if (!valid(frame, i)) continue;
    const Eigen::Vector3d q = pointInBase(frame, i);
    EXPECT_NEAR(q.x(), 0.4, 1e-6);
    EXPECT_LE(std::abs(q.y()), 0.3 + 1e-6);
    EXPECT_GE(q.z(), -1e-6);
    EXPECT_LE(q.z(), 0.5 + 1e-6);
    ++on_face;
  }
  EXPECT_GT(on_face, 10000u);
}

TEST(SimScene, CapsuleAndPosedBoxMatchReferenceOnRandomRays) {
  Scene scene;
  scene.addCapsule(0.05, 0.3, segmentPose({0.1, 0.1, 0.2}, {0.3, -0.1, 0.4}));
  Eigen::Isometry3d T_box = at(-0.2, 0.3, 0.1);
  T_box.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  scene.addBox({0.2, 0.3, 0.1}, T_box);
  scene.addSphere(0.1, {0.0, -0.3, 0.3});
  scene.addPlane(2.0, 2.0, at(0.0, 0.0, -0.05));
  scene.commit();
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  int hits = 0;
  int mismatched = 0;
  for (int i = 0; i < 20000; ++i) {
    const Eigen::Vector3d origin(1.5 * unit(rng), 1.5 * unit(rng), 1.0 + 0.5 * unit(rng));
    const Eigen::Vector3d target(0.4 * unit(rng), 0.4 * unit(rng), 0.2 + 0.2 * unit(rng));
    const Eigen::Vector3d dir = target - origin;
    const RayHit fast = scene.intersect(origin, dir);
    const RayHit ref = scene.intersectReference(origin, dir);
    // Exact agreement: Embree only picks the candidates, the arithmetic is the reference's.
    if (fast.hit != ref.hit || (fast.hit && (fast.solid != ref.solid || fast.t != ref.t))) {
      ++mismatched;
    }
    hits += ref.hit ? 1 : 0;
  }
  EXPECT_GT(hits, 10000);
  EXPECT_EQ(mismatched, 0);
}

TEST(SimScene, CommitAppliesPosesAndValidatesInput) {
  Scene scene;
  const SolidId ball = scene.addSphere(0.1, {0.0, 0.0, 0.0});
  EXPECT_TRUE(scene.hasPendingChanges());
  EXPECT_FALSE(scene.intersect({0, 0, 2}, {0, 0, -1}).hit);  // not committed yet
  scene.commit();
  EXPECT_FALSE(scene.hasPendingChanges());
  EXPECT_NEAR(scene.intersect({0, 0, 2}, {0, 0, -1}).t, 1.9, 1e-12);
  scene.setPose(ball, at(0.0, 0.0, 0.5));
  EXPECT_NEAR(scene.intersect({0, 0, 2}, {0, 0, -1}).t, 1.9, 1e-12);  // old state until commit
  scene.commit();
  EXPECT_NEAR(scene.intersect({0, 0, 2}, {0, 0, -1}).t, 1.4, 1e-12);
  EXPECT_EQ(scene.kind(ball), SolidKind::kSphere);
  EXPECT_TRUE(scene.pose(ball).isApprox(at(0.0, 0.0, 0.5)));
  EXPECT_THROW(scene.setPose(7, at(0, 0, 0)), Error);
  EXPECT_THROW(scene.addSphere(-1.0, {0, 0, 0}), Error);
  EXPECT_THROW(scene.addBox({0.1, 0.0, 0.1}, at(0, 0, 0)), Error);
  Eigen::Isometry3d sheared = Eigen::Isometry3d::Identity();
  sheared.linear()(0, 1) = 0.5;
  EXPECT_THROW(scene.addPlane(1.0, 1.0, sheared), Error);
  EXPECT_THROW(scene.addAxisAlignedBox({0, 0, 0}, {1, -1, 1}), Error);
  EXPECT_THROW(segmentPose({1, 1, 1}, {1, 1, 1}), Error);
  // Moving keeps the solids and the BVH.
  Scene moved = std::move(scene);
  EXPECT_NEAR(moved.intersect({0, 0, 2}, {0, 0, -1}).t, 1.4, 1e-12);
  Scene other;
  other.addSphere(1.0, {5, 5, 5});
  other.commit();
  other = std::move(moved);
  EXPECT_NEAR(other.intersect({0, 0, 2}, {0, 0, -1}).t, 1.4, 1e-12);
}

TEST(SimCamera, RangeLimitsGiveNaN) {
  const DepthCameraModel model = noiseless(kinectV2());  // 0.5–4.5 m
  const Eigen::Isometry3d T_base_cam = lookAt({0, 0, 0}, {1, 0, 0});
  auto wallAt = [&](double x) {
    Scene scene;
    Eigen::Isometry3d T = at(x, 0.0, 0.0);
    T.linear() = Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
    scene.addPlane(40.0, 40.0, T);
    scene.commit();
    kernels::Frame frame;
    model.renderDepth(scene, T_base_cam, 0.0, 0, frame);
    return frame;
  };
  const kernels::Frame near = wallAt(0.3);
  const kernels::Frame far = wallAt(5.0);
  const kernels::Frame good = wallAt(2.0);
  EXPECT_EQ(countValid(near), 0u);
  EXPECT_EQ(countValid(far), 0u);
  EXPECT_EQ(countValid(good), good.points.size());
  for (std::size_t i = 0; i < near.points.size(); ++i) {
    EXPECT_TRUE(std::isnan(near.points.x[i]) && std::isnan(near.points.y[i]));
  }
  // A wall at 4.4 m: the centre is in range, the corners (depth is z, but also the same
  // 4.4 m) are too; at 4.6 m nothing is.
  EXPECT_EQ(countValid(wallAt(4.4)), good.points.size());
  EXPECT_EQ(countValid(wallAt(4.6)), 0u);
  // Nothing to hit: all NaN.
  Scene empty;
  kernels::Frame none;
  model.renderDepth(empty, T_base_cam, 0.0, 0, none);
  EXPECT_EQ(none.points.size(), 512u * 424u);
  EXPECT_EQ(countValid(none), 0u);
}

TEST(SimCamera, SameSeedSameFrameDifferentSeedDifferentNoise) {
  DefaultScene world = defaultScene();
  world.updateScene(3.0);
  const std::vector<RigCamera> rig = paperRig(5);
  for (const RigCamera& camera : rig) {
    kernels::Frame a, b, c, d, serial, reference;
    camera.model.renderDepth(world.scene, camera.T_base_cam, 3.0, 11, a);
    camera.model.renderDepth(world.scene, camera.T_base_cam, 3.0, 11, b);
    tbb::task_arena one_thread(1);
    one_thread.execute(
        [&] { camera.model.renderDepth(world.scene, camera.T_base_cam, 3.0, 11, serial); });
    EXPECT_TRUE(bitIdentical(a, b)) << camera.model.name;
    EXPECT_TRUE(bitIdentical(a, serial)) << camera.model.name;
    DepthCameraModel other = camera.model;
    other.seed += 1;
    other.renderDepth(world.scene, camera.T_base_cam, 3.0, 11, c);
    EXPECT_FALSE(bitIdentical(a, c)) << camera.model.name;
    camera.model.renderDepth(world.scene, camera.T_base_cam, 3.0, 12, d);
    EXPECT_FALSE(bitIdentical(a, d)) << camera.model.name;
    // The Embree packet path against the brute-force scalar reference: identical to the
    // bit, since the callbacks intersect the exact rays with the reference's arithmetic.
    camera.model.renderDepthReference(world.scene, camera.T_base_cam, 3.0, 11, reference);
    std::size_t differ = 0;
    for (std::size_t i = 0; i < a.points.size(); ++i) {
      const bool same =
          (std::isnan(a.points.z[i]) && std::isnan(reference.points.z[i])) ||
          (a.points.x[i] == reference.points.x[i] && a.points.y[i] == reference.points.y[i] &&
           a.points.z[i] == reference.points.z[i]);
      differ += same ? 0 : 1;
    }
    EXPECT_EQ(differ, 0u) << camera.model.name;
    EXPECT_GT(countValid(a), a.points.size() / 2) << camera.model.name;
  }
}

TEST(SimCamera, CachedRendersOfAFixedCameraEqualFullRenders) {
  // The static solids' depth is reused and only the moving ones are traced: frame for frame
  // the same as the full render (noise on and off), while the obstacle moves, a static box
  // is added and a once-static box starts moving.
  DefaultScene world = defaultScene();
  const std::vector<RigCamera> rig = paperRig(2);
  std::vector<DepthRenderCache> caches(3);
  SolidId late = 0;
  for (int step = 0; step < 6; ++step) {
    const double t = 0.7 * step;
    world.updateScene(t);
    if (step == 2) {
      late = world.scene.addBox({0.2, 0.2, 0.2}, at(0.5, 0.0, 0.1));
      world.scene.commit();
    }
    if (step >= 4) {
      world.scene.setPose(late, at(0.5, 0.1 * step, 0.1));
      world.scene.commit();
    }
    for (int c = 0; c < 3; ++c) {
      for (const bool noise : {true, false}) {
        DepthCameraModel model = rig[c].model;
        model.noise_enabled = noise;
        kernels::Frame full, cached;
        model.renderDepth(world.scene, rig[c].T_base_cam, t, step, full);
        model.renderDepth(world.scene, rig[c].T_base_cam, t, step, cached, caches[c]);
        EXPECT_TRUE(bitIdentical(full, cached)) << model.name << " step " << step;
        EXPECT_EQ(cached.stamp_s, t);
        EXPECT_TRUE(cached.T_base_cam.isApprox(rig[c].T_base_cam));
      }
    }
  }
  // Rebuilt for the first frame, the added box and the box that began to move only.
  for (const DepthRenderCache& cache : caches) EXPECT_EQ(cache.rebuilds(), 3u);
  // Another pose rebuilds (and still agrees).
  kernels::Frame full, cached;
  const Eigen::Isometry3d moved = lookAt({1.8, 0.4, 1.0}, {0.3, 0.0, 0.2});
  rig[0].model.renderDepth(world.scene, moved, 9.0, 1, full);
  rig[0].model.renderDepth(world.scene, moved, 9.0, 1, cached, caches[0]);
  EXPECT_TRUE(bitIdentical(full, cached));
  EXPECT_EQ(caches[0].rebuilds(), 4u);
}

TEST(SimCamera, ViewCoveredNearerThanMinRangeIsAllInvalid) {
  // A box filling the view 4 cm in front of a camera whose range starts at 0.2 m: every
  // pixel is invalid, as when the carried object fills the wrist camera's view; a box that
  // leaves a corner of the view free does not take the shortcut and keeps its far pixels.
  for (const DepthCameraModel& model : {intelF200(3), kinectV2(3), kinectV1(3)}) {
    Scene scene;
    // The floor in the middle of the camera's range.
    const double floor_z = 1.0 - 0.5 * (model.camera.min_range_m + model.camera.max_range_m);
    scene.addPlane(20.0, 20.0, at(0.0, 0.0, floor_z));
    const SolidId box = scene.addBox({3.0, 3.0, 0.02}, at(0.0, 0.0, 0.95));
    scene.commit();
    const Eigen::Isometry3d T_base_cam = lookAt({0, 0, 1.0}, {0, 0, 0}, {1, 0, 0});
    kernels::Frame frame, reference;
    model.renderDepth(scene, T_base_cam, 0.0, 4, frame);
    model.renderDepthReference(scene, T_base_cam, 0.0, 4, reference);
    EXPECT_EQ(countValid(frame), 0u) << model.name;
    EXPECT_EQ(countValid(reference), 0u) << model.name;
    EXPECT_EQ(frame.points.size(),
              static_cast<std::size_t>(model.camera.width) * model.camera.height);
    // Shifted so that half of the view sees the floor.
    scene.setPose(box, at(1.5, 0.0, 0.95));
    scene.commit();
    model.renderDepth(scene, T_base_cam, 0.0, 4, frame);
    model.renderDepthReference(scene, T_base_cam, 0.0, 4, reference);
    EXPECT_GT(countValid(frame), frame.points.size() / 10) << model.name;
    EXPECT_TRUE(bitIdentical(frame, reference)) << model.name;
  }
}

TEST(SimCamera, ConcurrentRendersOfOneSceneAgree) {
  DefaultScene world = defaultScene();
  world.updateScene(2.0);
  const std::vector<RigCamera> rig = paperRig(8);
  std::vector<kernels::Frame> together(rig.size()), alone(rig.size());
  std::vector<std::thread> threads;
  for (std::size_t c = 0; c < rig.size(); ++c) {
    threads.emplace_back(
        [&, c] { rig[c].model.renderDepth(world.scene, rig[c].T_base_cam, 2.0, 5, together[c]); });
  }
  for (std::thread& t : threads) t.join();
  for (std::size_t c = 0; c < rig.size(); ++c) {
    rig[c].model.renderDepth(world.scene, rig[c].T_base_cam, 2.0, 5, alone[c]);
    EXPECT_TRUE(bitIdentical(together[c], alone[c])) << rig[c].model.name;
  }
}

/// Standard deviation of noisy − true depth of a fronto-parallel wall at depth z.
double measuredSigma(const DepthCameraModel& model, double z) {
  Scene scene;
  Eigen::Isometry3d T = at(z, 0.0, 0.0);
  T.linear() = Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  scene.addPlane(40.0, 40.0, T);
  scene.commit();
  kernels::Frame frame;
  model.renderDepth(scene, lookAt({0, 0, 0}, {1, 0, 0}), 0.0, 3, frame);
  double sum = 0.0;
  double sum2 = 0.0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < frame.points.size(); ++i) {
    if (!valid(frame, i)) continue;
    const double e = frame.points.z[i] - z;
    sum += e;
    sum2 += e * e;
    ++n;
  }
  EXPECT_GT(n, frame.points.size() * 9 / 10);
  const double mean = sum / n;
  return std::sqrt(sum2 / n - mean * mean);
}

TEST(SimCamera, NoiseStatisticsMatchTheModel) {
  struct Case {
    DepthCameraModel model;
    double z;
  };
  DepthCameraModel v1 = kinectV1(9);
  v1.noise.disparity_step_px = 0.0;  // Gaussian part alone
  const std::vector<Case> cases = {{kinectV2(9), 1.0}, {kinectV2(9), 3.0},  {v1, 1.0},
                                   {v1, 2.5},          {intelF200(9), 0.5}, {intelF200(9), 1.0}};
  for (const Case& c : cases) {
    const double expected = c.model.noise.sigmaAt(c.z);
    const double measured = measuredSigma(c.model, c.z);
    EXPECT_NEAR(measured, expected, 0.3 * expected) << c.model.name << " at " << c.z << " m";
  }
  EXPECT_NEAR(kinectV2().noise.sigmaAt(1.0), 1.5e-3, 0.5e-3);
  EXPECT_NEAR(intelF200().noise.sigmaAt(0.5), 1.0e-3, 0.2e-3);
  EXPECT_NEAR(kinectV1().noise.sigmaAt(2.0), 1.5e-3 * 4.0, 1e-12);
  // Noise off: exact.
  EXPECT_LT(measuredSigma(noiseless(kinectV2()), 2.0), 1e-7);
}

TEST(SimCamera, KinectV1DepthsAreDisparityQuantised) {
  const DepthCameraModel model = kinectV1(2);
  Scene scene;
  scene.addSphere(0.4, {2.0, 0.0, 0.0});
  scene.commit();
  kernels::Frame frame;
  model.renderDepth(scene, lookAt({0, 0, 0}, {1, 0, 0}), 0.0, 0, frame);
  const double bf = model.noise.baseline_m * model.camera.fx;
  std::size_t n = 0;
  for (std::size_t i = 0; i < frame.points.size(); ++i) {
    if (!valid(frame, i)) continue;
    const double steps = bf / frame.points.z[i] / model.noise.disparity_step_px;
    EXPECT_NEAR(steps, std::round(steps), 1e-3);
    ++n;
  }
  EXPECT_GT(n, 10000u);
}

TEST(SimCamera, FlyingPixelsOnlyAtDepthEdges) {
  Scene scene;
  Eigen::Isometry3d wall = at(3.0, 0.0, 0.0);
  wall.linear() = Eigen::AngleAxisd(kPi / 2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  scene.addPlane(40.0, 40.0, wall);
  scene.addAxisAlignedBox({1.4, -0.3, -0.3}, {1.6, 0.3, 0.3});
  scene.addSphere(0.2, {2.0, 0.6, 0.3});
  scene.commit();
  const DepthCameraModel model = kinectV2(4);
  const Eigen::Isometry3d T_base_cam = lookAt({0, 0, 0}, {1, 0, 0});
  kernels::Frame noisy, exact;
  model.renderDepth(scene, T_base_cam, 0.0, 0, noisy);
  noiseless(model).renderDepth(scene, T_base_cam, 0.0, 0, exact);
  const int w = model.camera.width;
  const int h = model.camera.height;
  auto trueDepth = [&](int u, int v) {
    return exact.points.z[static_cast<std::size_t>(v) * w + u];
  };
  auto onEdge = [&](int u, int v) {
    float lo = trueDepth(u, v), hi = lo;
    for (int dv = -1; dv <= 1; ++dv) {
      for (int du = -1; du <= 1; ++du) {
        const int uu = std::clamp(u + du, 0, w - 1), vv = std::clamp(v + dv, 0, h - 1);
        lo = std::min(lo, trueDepth(uu, vv));
        hi = std::max(hi, trueDepth(uu, vv));
      }
    }
    return hi - lo > model.noise.flying_pixel_min_jump_m;
  };
  std::size_t flying = 0;
  std::size_t edge_pixels = 0;
  for (int v = 0; v < h; ++v) {
    for (int u = 0; u < w; ++u) {
      const std::size_t i = static_cast<std::size_t>(v) * w + u;
      ASSERT_TRUE(valid(exact, i));
      const bool edge = onEdge(u, v);
      edge_pixels += edge ? 1 : 0;
      if (!valid(noisy, i)) continue;
      const double z = exact.points.z[i];
      if (std::abs(noisy.points.z[i] - z) > 6.0 * model.noise.sigmaAt(z)) {
        EXPECT_TRUE(edge) << "flying pixel away from an edge at (" << u << ", " << v << ")";
        ++flying;
      }
    }
  }
  EXPECT_GT(edge_pixels, 1000u);
  // About flying_pixel_probability of the edge pixels, less those mixed close to a surface.
  EXPECT_GT(flying, edge_pixels / 10);
  EXPECT_LT(flying, edge_pixels / 2);
}

TEST(SimCamera, ValidateRejectsBadModels) {
  DepthCameraModel m = kinectV2();
  EXPECT_NO_THROW(m.validate());
  m.camera.width = 0;
  EXPECT_THROW(m.validate(), Error);
  m = kinectV2();
  m.camera.min_range_m = 5.0;
  EXPECT_THROW(m.validate(), Error);
  m = kinectV2();
  m.rate_hz = 0.0;
  EXPECT_THROW(m.validate(), Error);
  m = kinectV2();
  m.noise.flying_pixel_probability = 1.5;
  EXPECT_THROW(m.validate(), Error);
  Scene scene;
  kernels::Frame frame;
  Eigen::Isometry3d scaled = Eigen::Isometry3d::Identity();
  scaled.linear() *= 2.0;
  EXPECT_THROW(kinectV2().renderDepth(scene, scaled, 0.0, 0, frame), Error);
  EXPECT_THROW(lookAt({0, 0, 1}, {0, 0, 0}), Error);  // looking along up
}

TEST(SimRig, PaperRigLayout) {
  const std::vector<RigCamera> rig = paperRig();
  ASSERT_EQ(rig.size(), 4u);
  const Eigen::Vector3d base = Eigen::Vector3d::Zero();
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(rig[i].model.name, "Kinect V2");
    const Eigen::Vector3d eye = rig[i].T_base_cam.translation();
    EXPECT_NEAR(eye.head<2>().norm(), 2.2, 0.3);
    EXPECT_NEAR(eye.z(), 1.2, 0.2);
    EXPECT_NEAR(std::abs(std::atan2(eye.y(), eye.x())), kPi / 4, 1e-9);
    // Facing the robot: the base is in front of the camera.
    EXPECT_GT((rig[i].T_base_cam.inverse() * base).z(), 1.5);
  }
  EXPECT_EQ(rig[2].model.name, "Kinect V1");
  EXPECT_NEAR(rig[2].T_base_cam.linear().col(2).z(), -1.0, 1e-9);  // looking down
  EXPECT_NEAR(rig[2].T_base_cam.translation().z(), 2.2, 1e-9);
  EXPECT_EQ(rig[3].model.name, "Intel F200");
  EXPECT_NEAR(rig[3].T_base_cam.translation().z(), 0.6, 1e-9);
  EXPECT_DOUBLE_EQ(rig[3].model.rate_hz, 30.0);
  EXPECT_NE(rig[0].model.seed, rig[1].model.seed);
}

TEST(SimRig, FramesComeInStampOrderAtEachCameraRate) {
  SimulatedRig rig = SimulatedRig::paper(1);
  std::vector<kernels::Frame> first, second;
  rig.framesUntil(0.4, first);
  rig.framesUntil(0.7, second);
  EXPECT_THROW(rig.framesUntil(0.5, second), Error);
  EXPECT_DOUBLE_EQ(rig.lastTime(), 0.7);
  std::vector<kernels::Frame> all = first;
  all.insert(all.end(), second.begin(), second.end());
  for (const kernels::Frame& f : first) EXPECT_LE(f.stamp_s, 0.4);
  for (const kernels::Frame& f : second) EXPECT_GT(f.stamp_s, 0.4);
  std::vector<std::vector<double>> stamps(4);
  for (std::size_t i = 0; i < all.size(); ++i) {
    if (i > 0) {
      EXPECT_LE(all[i - 1].stamp_s, all[i].stamp_s);
    }
    const kernels::Frame& f = all[i];
    ASSERT_GE(f.camera_id, 0);
    ASSERT_LT(f.camera_id, 4);
    stamps[f.camera_id].push_back(f.stamp_s);
    EXPECT_TRUE(f.organised);
    EXPECT_EQ(f.points.size(), static_cast<std::size_t>(f.camera.width) * f.camera.height);
    EXPECT_GT(countValid(f), f.points.size() / 2) << "camera " << f.camera_id;
    EXPECT_TRUE(f.T_base_cam.isApprox(rig.cameras()[f.camera_id].T_base_cam));
  }
  for (int c = 0; c < 4; ++c) {
    const RigCamera& camera = rig.cameras()[c];
    const double period = 1.0 / camera.model.rate_hz;
    const auto expected = static_cast<std::size_t>(std::floor((0.7 - camera.phase_s) / period)) + 1;
    EXPECT_EQ(stamps[c].size(), expected) << "camera " << c;
    EXPECT_DOUBLE_EQ(stamps[c].front(), camera.phase_s);
    for (std::size_t k = 1; k < stamps[c].size(); ++k) {
      EXPECT_NEAR(stamps[c][k] - stamps[c][k - 1], period, 1e-12);
    }
  }
  EXPECT_EQ(stamps[3].size(), 21u);  // 30 FPS over 0.7 s, phase 1/120 s
  EXPECT_EQ(stamps[0].size(), 11u);  // 15 FPS, phase 0: 0, 1/15, …, 10/15
}

TEST(SimRig, DeterministicForASeedWhateverTheCallPattern) {
  SimulatedRig a = SimulatedRig::paper(3);
  SimulatedRig b = SimulatedRig::paper(3);
  SimulatedRig c = SimulatedRig::paper(4);
  std::vector<kernels::Frame> fa, fb1, fb2, fc;
  a.framesUntil(0.25, fa);
  b.framesUntil(0.1, fb1);
  b.framesUntil(0.25, fb2);
  c.framesUntil(0.25, fc);
  fb1.insert(fb1.end(), fb2.begin(), fb2.end());
  ASSERT_EQ(fa.size(), fb1.size());
  ASSERT_EQ(fa.size(), fc.size());
  for (std::size_t i = 0; i < fa.size(); ++i) {
    EXPECT_EQ(fa[i].camera_id, fb1[i].camera_id);
    EXPECT_EQ(fa[i].stamp_s, fb1[i].stamp_s);
    EXPECT_TRUE(bitIdentical(fa[i], fb1[i])) << "frame " << i;
    EXPECT_FALSE(bitIdentical(fa[i], fc[i])) << "frame " << i;
  }
}

TEST(SimRig, ObstacleMovesSmoothlyAndIsSeen) {
  // Smooth path: the hand moves less than 2 cm between 30 FPS frames.
  for (double t = 0.0; t < 20.0; t += 1.0 / 30.0) {
    const ObstacleState s0 = DefaultScene::obstacleAt(t);
    const ObstacleState s1 = DefaultScene::obstacleAt(t + 1.0 / 30.0);
    EXPECT_LT((s1.hand_centre_base - s0.hand_centre_base).norm(), 0.02);
    EXPECT_NEAR((s0.elbow_base - s0.wrist_base).norm(), 0.26, 1e-12);
  }
  EXPECT_GT(DefaultScene::obstacleAt(0.0).hand_centre_base.x(), 0.85);  // outside reach
  EXPECT_LT(DefaultScene::obstacleAt(4.0).hand_centre_base.x(), 0.6);   // inside

  DefaultScene world = defaultScene();
  const DepthCameraModel overhead = noiseless(kinectV1());
  const Eigen::Isometry3d T_base_cam = paperRig()[2].T_base_cam;
  for (double t : {0.0, 4.0}) {
    world.updateScene(t);
    kernels::Frame frame;
    overhead.renderDepth(world.scene, T_base_cam, t, 0, frame);
    const Eigen::Vector3d hand = DefaultScene::obstacleAt(t).hand_centre_base;
    std::size_t on_hand = 0;
    for (std::size_t i = 0; i < frame.points.size(); ++i) {
      if (valid(frame, i) && std::abs((pointInBase(frame, i) - hand).norm() - 0.05) < 1e-6) {
        ++on_hand;
      }
    }
    EXPECT_GT(on_hand, 100u) << "t = " << t;
  }
}

}  // namespace
}  // namespace dangermap::hw::sim
