// VoxelBoxScene::markCrossed against a plain double-precision slab test of every segment
// against every box, and its agreement with the 3D-DDA on costed voxels.
//
// Grazing: a segment that passes within kGrazing_m of a box's surface without clearly
// entering or clearly missing it (it crosses the box grown by kGrazing_m but not the box
// shrunk by it) is left out of the comparisons. Embree runs in float, whose rounding at a
// few metres is ~1e-7 m, and a voxel face is shared by two boxes, so which side such a
// segment falls on is not defined by the data; random input hits this rarely, and the
// number left out is printed.

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <set>
#include <thread>
#include <unordered_map>
#include <vector>

#include "dangermap/error.hpp"
#include "dangermap/kernels/embree_boxes.hpp"
#include "dangermap/kernels/ray_traversal.hpp"

namespace dangermap::kernels {
namespace {

constexpr double kGrazing_m = 1e-5;

// Does the segment's open parameter interval (0, 1) meet the closed box [lo, hi]? The same
// contract as markCrossed, in double precision.
bool segmentCrossesBox(const Segment& s, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  const Eigen::Vector3d o = s.origin.cast<double>();
  const Eigen::Vector3d d = s.end.cast<double>() - o;
  if (d.isZero(0.0)) return false;
  double t_enter = -std::numeric_limits<double>::infinity();
  double t_exit = std::numeric_limits<double>::infinity();
  for (int i = 0; i < 3; ++i) {
    if (d[i] == 0.0) {
      if (o[i] < lo[i] || o[i] > hi[i]) return false;
      continue;
    }
    double t0 = (lo[i] - o[i]) / d[i];
    double t1 = (hi[i] - o[i]) / d[i];
    if (t0 > t1) std::swap(t0, t1);
    t_enter = std::max(t_enter, t0);
    t_exit = std::min(t_exit, t1);
  }
  return t_enter <= t_exit && t_exit > 0.0 && t_enter < 1.0;
}

enum class Verdict { kMiss, kCross, kGrazing };

Verdict referenceVerdict(const Segment& s, const VoxelKey& k, double res) {
  const Eigen::Vector3d lo(k.x * res, k.y * res, k.z * res);
  const Eigen::Vector3d hi = lo + Eigen::Vector3d::Constant(res);
  const Eigen::Vector3d eps = Eigen::Vector3d::Constant(kGrazing_m);
  const bool loose = segmentCrossesBox(s, lo - eps, hi + eps);
  const bool tight = segmentCrossesBox(s, lo + eps, hi - eps);
  if (loose != tight) return Verdict::kGrazing;
  return loose ? Verdict::kCross : Verdict::kMiss;
}

// Distinct keys: clusters around random centres (surfaces near the robot) plus a uniform
// sprinkle, inside the 2 m cube around the origin.
std::vector<VoxelKey> makeKeys(std::size_t n, double res, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> spread(0.0, 0.12);
  std::set<VoxelKey> keys;
  const Grid grid(res);
  while (keys.size() < n) {
    const Eigen::Vector3d centre(u(rng), u(rng), u(rng));
    for (int j = 0; j < 50 && keys.size() < n; ++j) {
      const Eigen::Vector3d p = centre + Eigen::Vector3d(spread(rng), spread(rng), spread(rng));
      keys.insert(pointToKey(p, grid.inv_resolution));
    }
    keys.insert(pointToKey(Eigen::Vector3d(u(rng), u(rng), u(rng)), grid.inv_resolution));
  }
  std::vector<VoxelKey> out(keys.begin(), keys.end());
  std::shuffle(out.begin(), out.end(), rng);
  out.resize(n);
  return out;
}

// Camera rays, random chords, short and axis-aligned segments.
std::vector<Segment> makeSegments(std::size_t n, double res, std::mt19937& rng) {
  std::uniform_real_distribution<float> u(-1.2f, 1.2f);
  std::uniform_real_distribution<float> u01(0.0f, 1.0f);
  std::vector<Segment> segments;
  const Eigen::Vector3f camera(0.1f, -1.8f, 0.6f);
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3f p(u(rng), u(rng), u(rng));
    switch (i % 5) {
      case 0:
      case 1:
        segments.push_back({camera, p});
        break;
      case 2:
        segments.push_back({Eigen::Vector3f(u(rng), u(rng), u(rng)), p});
        break;
      case 3: {  // short: inside one box or across a few
        const Eigen::Vector3f d(u(rng), u(rng), u(rng));
        segments.push_back({p, p + d.normalized() * static_cast<float>(res) * 3.0f * u01(rng)});
        break;
      }
      default: {  // axis-aligned
        Eigen::Vector3f e = p;
        e[static_cast<int>(rng() % 3)] += u(rng);
        segments.push_back({p, e});
        break;
      }
    }
  }
  return segments;
}

// Degenerate on purpose: from voxel corners along lattice directions (through edges and
// corners exactly) and along voxel faces.
std::vector<Segment> makeLatticeSegments(std::size_t n, double res, std::mt19937& rng) {
  std::uniform_int_distribution<int> cell(-20, 20);
  std::uniform_int_distribution<int> unit(-1, 1);
  std::vector<Segment> segments;
  const auto corner = [&]() -> Eigen::Vector3f {
    return Eigen::Vector3f(static_cast<float>(cell(rng) * res), static_cast<float>(cell(rng) * res),
                           static_cast<float>(cell(rng) * res));
  };
  while (segments.size() < n) {
    const Eigen::Vector3f o = corner();
    Eigen::Vector3f d(static_cast<float>(unit(rng)), static_cast<float>(unit(rng)),
                      static_cast<float>(unit(rng)));
    if (d.isZero(0.0f)) continue;
    if (segments.size() % 2 == 0) {
      // Along a face: keep one lattice coordinate, offset another into the voxel interior.
      d = Eigen::Vector3f::Zero();
      d[static_cast<int>(rng() % 3)] = 1.0f;
    }
    const float length = static_cast<float>((1 + rng() % 30) * res);
    Eigen::Vector3f e = o + length * d;
    if (segments.size() % 4 == 0)
      e[(static_cast<int>(rng() % 2) + 1) % 3] += 0.3f * static_cast<float>(res);
    segments.push_back({o, e});
  }
  return segments;
}

TEST(EmbreeBoxes, MatchesSlabReference) {
  std::mt19937 rng(4242);
  const double res = 0.05;
  std::size_t pairs = 0, grazing = 0, crossed_total = 0;
  for (const std::size_t n_boxes : {1u, 37u, 1000u, 8000u}) {
    const std::vector<VoxelKey> keys = makeKeys(n_boxes, res, rng);
    VoxelBoxScene scene;
    scene.build(keys, res);
    ASSERT_EQ(scene.size(), keys.size());
    const std::vector<Segment> segments = makeSegments(1000, res, rng);

    // All at once (the parallel path) against the union of the reference.
    std::vector<std::uint8_t> all;
    scene.markCrossed(segments, all);
    ASSERT_EQ(all.size(), keys.size());
    std::vector<int> expected_any(keys.size(), 0);  // 1 cross, 2 only grazing
    // One segment at a time, each against the reference.
    int mismatches = 0;
    for (const Segment& s : segments) {
      std::vector<std::uint8_t> one;
      scene.markCrossed({s}, one);
      for (std::size_t b = 0; b < keys.size(); ++b) {
        const Verdict v = referenceVerdict(s, keys[b], res);
        ++pairs;
        if (v == Verdict::kGrazing) {
          ++grazing;
          if (expected_any[b] == 0) expected_any[b] = 2;
          continue;
        }
        if (v == Verdict::kCross) {
          expected_any[b] = 1;
          ++crossed_total;
        }
        if ((one[b] != 0) != (v == Verdict::kCross) && ++mismatches <= 5) {
          ADD_FAILURE() << "box (" << keys[b].x << ", " << keys[b].y << ", " << keys[b].z
                        << ") segment (" << s.origin.transpose() << ") -> (" << s.end.transpose()
                        << "): Embree " << int{one[b]} << ", reference " << (v == Verdict::kCross);
        }
      }
    }
    EXPECT_EQ(mismatches, 0) << n_boxes << " boxes";
    for (std::size_t b = 0; b < keys.size(); ++b) {
      if (expected_any[b] != 2) {
        EXPECT_EQ(all[b] != 0, expected_any[b] == 1) << "box " << b;
      }
    }
  }
  std::printf("[ EmbreeBoxes ] %zu segment-box pairs, %zu crossings, %zu grazing left out\n", pairs,
              crossed_total, grazing);
  EXPECT_GT(crossed_total, 2000u);
}

// Whether point p lies within kGrazing_m of voxel k (inside or on its boundary).
bool nearBox(const Eigen::Vector3f& p, const VoxelKey& k, double res) {
  const Eigen::Vector3d q = p.cast<double>();
  const Eigen::Vector3d lo(k.x * res, k.y * res, k.z * res);
  return ((q.array() >= lo.array() - kGrazing_m) && (q.array() <= lo.array() + res + kGrazing_m))
      .all();
}

struct DdaAgreement {
  std::size_t agreeing = 0;  // costed voxels both report
  std::size_t dda_only = 0;  // disagreements, by side
  std::size_t embree_only = 0;
  std::size_t grazing = 0;   // disagreements on a grazing pass
  std::size_t endpoint = 0;  // disagreements on a voxel an endpoint lies on
  std::size_t unexplained = 0;
};

// The free-space question the DDA backend answers per ray is "which costed voxels lie on
// computeRayKeys(origin, end)": box keys ∩ DDA keys, the end voxel excluded by the DDA.
// markCrossed with the box holding the end point (by floor, the DDA's end key) removed must
// give the same set, except
//  - grazing passes (see the top of the file), where the float DDA and the geometry may
//    pick different voxels, and
//  - voxels an endpoint lies on (within kGrazing_m): an end exactly on a face or corner
//    touches several voxels. The DDA's end key is the floor one, and the voxel the segment
//    really ends in is dropped by OctoMap's "next face beyond the length" test or not,
//    depending on rounding; an origin on a face gives the DDA an origin voxel the segment
//    leaves at once, which the open interval does not count.
DdaAgreement compareWithDda(const VoxelBoxScene& scene, const std::vector<VoxelKey>& keys,
                            const std::vector<Segment>& segments, double res) {
  const Grid grid(res);
  std::unordered_map<VoxelKey, std::size_t> index;
  for (std::size_t i = 0; i < keys.size(); ++i) index[keys[i]] = i;
  DdaAgreement r;
  for (const Segment& s : segments) {
    std::set<std::size_t> dda;
    forEachRayKey(s.origin, s.end, grid, [&](const VoxelKey& k) {
      const auto it = index.find(k);
      if (it != index.end()) dda.insert(it->second);
    });
    std::vector<std::uint8_t> marks;
    scene.markCrossed({s}, marks);
    const auto end_box = index.find(pointToKey(s.end.cast<double>(), grid.inv_resolution));
    if (end_box != index.end()) marks[end_box->second] = 0;
    for (std::size_t b = 0; b < keys.size(); ++b) {
      const bool in_dda = dda.count(b) != 0;
      const bool in_embree = marks[b] != 0;
      if (in_dda == in_embree) {
        r.agreeing += in_dda;
        continue;
      }
      (in_dda ? r.dda_only : r.embree_only)++;
      if (referenceVerdict(s, keys[b], res) == Verdict::kGrazing) {
        ++r.grazing;
      } else if (nearBox(s.origin, keys[b], res) || nearBox(s.end, keys[b], res)) {
        ++r.endpoint;
      } else if (++r.unexplained <= 5) {
        ADD_FAILURE() << "box (" << keys[b].x << ", " << keys[b].y << ", " << keys[b].z << "): DDA "
                      << in_dda << ", Embree " << in_embree << " for segment ("
                      << s.origin.transpose() << ") -> (" << s.end.transpose() << ")";
      }
    }
  }
  return r;
}

TEST(EmbreeBoxes, AgreesWithDdaOnCostedVoxels) {
  std::mt19937 rng(77);
  const double res = 0.05;
  const std::vector<VoxelKey> keys = makeKeys(8000, res, rng);
  VoxelBoxScene scene;
  scene.build(keys, res);
  const struct {
    const char* name;
    std::vector<Segment> segments;
  } corpora[] = {{"random", makeSegments(6000, res, rng)},
                 {"lattice (degenerate on purpose)", makeLatticeSegments(2000, res, rng)}};
  for (const auto& corpus : corpora) {
    const DdaAgreement r = compareWithDda(scene, keys, corpus.segments, res);
    std::printf(
        "[ EmbreeBoxes ] DDA vs Embree, %zu %s segments: %zu costed voxels agree, %zu DDA-only, "
        "%zu Embree-only; of these %zu grazing, %zu on an endpoint voxel, %zu unexplained\n",
        corpus.segments.size(), corpus.name, r.agreeing, r.dda_only, r.embree_only, r.grazing,
        r.endpoint, r.unexplained);
    EXPECT_EQ(r.unexplained, 0u) << corpus.name;
    EXPECT_GT(r.agreeing, 2000u) << corpus.name;
  }
}

TEST(EmbreeBoxes, EdgeCases) {
  const double res = 0.05;
  VoxelBoxScene scene;
  std::vector<std::uint8_t> crossed = {7, 7};
  // Before any build, and with an empty key set: no boxes, nothing to mark.
  scene.markCrossed({{Eigen::Vector3f::Zero(), Eigen::Vector3f::Ones()}}, crossed);
  EXPECT_TRUE(crossed.empty());
  scene.build({}, res);
  EXPECT_EQ(scene.size(), 0u);
  scene.markCrossed({{Eigen::Vector3f::Zero(), Eigen::Vector3f::Ones()}}, crossed);
  EXPECT_TRUE(crossed.empty());

  // Boxes (0,0,0), (1,0,0), (5,0,0), (0,3,0).
  scene.build({{0, 0, 0}, {1, 0, 0}, {5, 0, 0}, {0, 3, 0}}, res);
  ASSERT_EQ(scene.size(), 4u);
  scene.markCrossed({}, crossed);  // empty segment list: sized, all clear
  EXPECT_EQ(crossed, (std::vector<std::uint8_t>{0, 0, 0, 0}));

  const auto marks = [&](const Segment& s) {
    std::vector<std::uint8_t> m;
    scene.markCrossed({s}, m);
    return m;
  };
  // Inside one box: crossed, though it meets no face.
  EXPECT_EQ(marks({{0.01f, 0.01f, 0.01f}, {0.02f, 0.03f, 0.04f}}),
            (std::vector<std::uint8_t>{1, 0, 0, 0}));
  // Axis-aligned through two boxes, ending inside the third.
  EXPECT_EQ(marks({{-0.1f, 0.025f, 0.025f}, {0.27f, 0.025f, 0.025f}}),
            (std::vector<std::uint8_t>{1, 1, 1, 0}));
  // Zero length: the open interval is empty.
  EXPECT_EQ(marks({{0.01f, 0.01f, 0.01f}, {0.01f, 0.01f, 0.01f}}),
            (std::vector<std::uint8_t>{0, 0, 0, 0}));
  // Two zero direction components, passing beside the boxes.
  EXPECT_EQ(marks({{0.025f, 0.075f, -1.0f}, {0.025f, 0.075f, 1.0f}}),
            (std::vector<std::uint8_t>{0, 0, 0, 0}));
  EXPECT_EQ(marks({{0.025f, 0.175f, -1.0f}, {0.025f, 0.175f, 1.0f}}),
            (std::vector<std::uint8_t>{0, 0, 0, 1}));

  // Marks accumulate across calls; a bad segment throws and leaves `crossed` as it was.
  crossed.assign(4, 0);
  scene.markCrossed({{{0.01f, 0.01f, 0.01f}, {0.02f, 0.02f, 0.02f}}}, crossed);
  scene.markCrossed({{{0.26f, 0.01f, 0.01f}, {0.27f, 0.02f, 0.02f}}}, crossed);
  EXPECT_EQ(crossed, (std::vector<std::uint8_t>{1, 0, 1, 0}));
  const float nan = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(scene.markCrossed({{{-0.1f, 0.025f, 0.025f}, {0.27f, 0.025f, 0.025f}},
                                  {{nan, 0.0f, 0.0f}, {0.0f, 0.0f, 0.0f}}},
                                 crossed),
               dangermap::Error);
  EXPECT_EQ(crossed, (std::vector<std::uint8_t>{1, 0, 1, 0}));

  EXPECT_THROW(scene.build({{0, 0, 0}}, 0.0), dangermap::Error);
  EXPECT_THROW(scene.build({{0, 0, 0}}, std::numeric_limits<double>::quiet_NaN()),
               dangermap::Error);
}

TEST(EmbreeBoxes, ConcurrentQueriesOnOneScene) {
  std::mt19937 rng(9);
  const double res = 0.05;
  const std::vector<VoxelKey> keys = makeKeys(2000, res, rng);
  VoxelBoxScene scene;
  scene.build(keys, res);
  const std::vector<Segment> segments = makeSegments(20000, res, rng);
  std::vector<std::uint8_t> serial;
  for (const Segment& s : segments) scene.markCrossed({s}, serial);
  std::vector<std::uint8_t> a, b;
  std::thread ta([&] { scene.markCrossed(segments, a); });
  std::thread tb([&] { scene.markCrossed(segments, b); });
  ta.join();
  tb.join();
  EXPECT_EQ(a, serial);
  EXPECT_EQ(b, serial);
  // Rebuilding replaces the boxes.
  scene.build({keys.begin(), keys.begin() + 10}, res);
  scene.markCrossed(segments, a);
  EXPECT_EQ(a.size(), 10u);
}

}  // namespace
}  // namespace dangermap::kernels
