// The robot's capsules as an Embree scene: exact ray hits against a plain reference and a
// marched ground truth, and the exact self-filter mask.
#include <gtest/gtest.h>

#include <random>

#include "dangermap/error.hpp"
#include "dangermap/kernels/capsule_scene.hpp"

namespace dangermap::kernels {
namespace {

// First t in [0, t_max] where the ray enters the capsule, by marching and bisection.
double marchedHit(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const CapsuleD& c,
                  double t_max) {
  auto inside = [&](double t) { return capsulePointDistance<double>(c, o + t * d) <= 0.0; };
  if (inside(0.0)) return 0.0;
  const double step = 1e-3 / d.norm();
  for (double t = step; t <= t_max + step; t += step) {
    if (!inside(t)) continue;
    double lo = t - step, hi = t;
    for (int i = 0; i < 60; ++i) {
      const double mid = 0.5 * (lo + hi);
      (inside(mid) ? hi : lo) = mid;
    }
    return hi;
  }
  return std::numeric_limits<double>::infinity();
}

std::vector<Capsule> someCapsules(std::mt19937& rng, int n) {
  std::uniform_real_distribution<float> u(-0.6f, 0.6f), r(0.02f, 0.12f);
  std::vector<Capsule> out;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3f a(u(rng), u(rng), u(rng));
    const Eigen::Vector3f b =
        i % 4 == 0 ? a : Eigen::Vector3f(a + 0.5f * Eigen::Vector3f(u(rng), u(rng), u(rng)));
    out.push_back({a, b, r(rng)});
  }
  return out;
}

TEST(CapsuleScene, RayCapsuleHitMatchesMarching) {
  std::mt19937 rng(21);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int hits = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const CapsuleD c = someCapsules(rng, 1 + trial % 4).back().cast<double>();
    const Eigen::Vector3d o(2.0 * u(rng), 2.0 * u(rng), 2.0 * u(rng));
    // Aim near the capsule half of the time.
    Eigen::Vector3d target = 0.5 * (c.a + c.b) + 0.15 * Eigen::Vector3d(u(rng), u(rng), u(rng));
    if (trial % 2) target = Eigen::Vector3d(u(rng), u(rng), u(rng));
    const Eigen::Vector3d d = target - o;
    const double t = rayCapsuleHit(o, d, c);
    const double ref = marchedHit(o, d, c, 3.0);
    if (std::isinf(ref)) {
      EXPECT_TRUE(std::isinf(t) || t > 3.0) << trial;
      continue;
    }
    ++hits;
    ASSERT_NEAR(t, ref, 2e-3 / d.norm()) << trial;
  }
  EXPECT_GT(hits, 50);
  // A ray starting inside hits at 0; a sphere (a == b) works; a ray pointing away misses.
  const CapsuleD c{{0, 0, 0}, {0, 0, 1}, 0.1};
  EXPECT_EQ(rayCapsuleHit({0.05, 0, 0.5}, {1, 0, 0}, c), 0.0);
  EXPECT_NEAR(rayCapsuleHit({1, 0, 0.5}, {-1, 0, 0}, c), 0.9, 1e-12);
  EXPECT_NEAR(rayCapsuleHit({0, 0, 2}, {0, 0, -1}, c), 0.9, 1e-12);  // the top cap
  EXPECT_TRUE(std::isinf(rayCapsuleHit({1, 0, 0.5}, {1, 0, 0}, c)));
  EXPECT_NEAR(rayCapsuleHit({1, 0, 0}, {-2, 0, 0}, CapsuleD{{0, 0, 0}, {0, 0, 0}, 0.2}), 0.4,
              1e-12);
}

TEST(CapsuleScene, EmbreeFirstHitEqualsTheReference) {
  std::mt19937 rng(22);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  CapsuleScene scene;
  EXPECT_TRUE(std::isinf(scene.firstHit({0, 0, 0}, {1, 0, 0})));  // empty
  scene.build(someCapsules(rng, 9));
  EXPECT_EQ(scene.size(), 9u);
  int hits = 0;
  for (int i = 0; i < 20000; ++i) {
    const Eigen::Vector3d o(2.0 * u(rng), 2.0 * u(rng), 2.0 * u(rng));
    const Eigen::Vector3d d(u(rng), u(rng), u(rng));
    const double t_max = i % 3 == 0 ? std::numeric_limits<double>::infinity() : 1.5;
    const double a = scene.firstHit(o, d, t_max), b = scene.firstHitReference(o, d, t_max);
    if (std::isinf(b)) {
      ASSERT_TRUE(std::isinf(a)) << i;
    } else {
      ++hits;
      ASSERT_EQ(a, b) << i;  // the same exact test decides
    }
  }
  EXPECT_GT(hits, 200);
  EXPECT_THROW(scene.build({Capsule{{0, 0, 0}, {1, 0, 0}, -0.1f}}), Error);
  EXPECT_THROW(scene.build({Capsule{{0, 0, std::nanf("")}, {1, 0, 0}, 0.1f}}), Error);
}

TEST(CapsuleScene, MaskMarksExactlyThePixelsThatSeeTheRobot) {
  // A camera 1.5 m in front of a vertical "link" standing before a wall; depth noise of up
  // to ±1 cm along each ray. The mask must follow the rays, not the noisy points.
  const CapsuleD link{{0.0, 0.0, 0.2}, {0.0, 0.0, 0.8}, 0.06};
  CapsuleScene scene;
  scene.build({link.cast<float>()});
  // Optical frame: z (viewing) along base −x, x along base +y, y along base −z.
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear().col(0) = Eigen::Vector3d(0, 1, 0);
  T.linear().col(1) = Eigen::Vector3d(0, 0, -1);
  T.linear().col(2) = Eigen::Vector3d(-1, 0, 0);
  T.translation() = Eigen::Vector3d(1.5, 0.0, 0.5);
  const int W = 120, H = 90;
  const double f = 100.0;
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> noise(-0.01, 0.01);
  PointsSoA pts;
  std::vector<std::uint8_t> truth;
  for (int v = 0; v < H; ++v) {
    for (int u = 0; u < W; ++u) {
      const Eigen::Vector3d ray_cam((u - W / 2.0) / f, (v - H / 2.0) / f, 1.0);
      const Eigen::Vector3d dir = T.linear() * ray_cam;
      const double t_link = rayCapsuleHit(T.translation(), dir, link);
      const double t_wall = (T.translation().x() + 0.5) / -dir.x();  // wall at x = −0.5
      const bool on_link = t_link < t_wall;
      const double t = (on_link ? t_link : t_wall) * (1.0 + noise(rng) / (ray_cam.norm()));
      const Eigen::Vector3d p = ray_cam * t;
      pts.push_back(float(p.x()), float(p.y()), float(p.z()));
      truth.push_back(on_link ? 1 : 0);
    }
  }
  pts.push_back(std::nanf(""), 0.0f, 1.0f);
  truth.push_back(0);
  std::vector<std::uint8_t> mask;
  const std::size_t marked = scene.maskHitPoints(pts, T, 0.02, mask);
  ASSERT_EQ(mask.size(), truth.size());
  std::size_t on = 0;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    on += truth[i];
    ASSERT_EQ(mask[i], truth[i]) << "pixel " << i;
  }
  EXPECT_EQ(marked, on);
  EXPECT_GT(on, 300u);
}

}  // namespace
}  // namespace dangermap::kernels
