#include <gtest/gtest.h>
#include <tbb/task_arena.h>

#include <random>
#include <tuple>

#include "dangermap/engine/danger_map.hpp"
#include "dangermap/error.hpp"
#include "dangermap/kernels/decay.hpp"

namespace dangermap {
namespace {

using engine::DangerMap;
using engine::FrameUpdate;
using engine::MapConfig;
using kernels::VoxelKey;

TEST(Decay, BatchedKernelEqualsScalarRecursion) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> cost(1e-6f, 1.0f), dt(0.0f, 0.3f);
  const std::size_t n = 100003;
  std::vector<float> c(n), d(n);
  for (std::size_t i = 0; i < n; ++i) {
    c[i] = cost(rng);
    d[i] = dt(rng);
  }
  c[0] = 1.0f;  // ln(1) = 0: no decay
  c[1] = 0.999f;
  c[2] = std::numeric_limits<float>::min();
  std::vector<float> fast = c, ref = c;
  // Several steps, so errors would compound.
  for (int step = 0; step < 10; ++step) {
    kernels::decayCosts(fast.data(), d.data(), n, 0.3f, 0.01f);
    kernels::decayCostsReference(ref.data(), d.data(), n, 0.3f, 0.01f);
    for (std::size_t i = 0; i < n; ++i) {
      if (fast[i] == 0.0f || ref[i] == 0.0f) {
        // Both must agree on leaving unless the value sits at the floor within 1e-6.
        if (fast[i] != ref[i]) {
          ASSERT_NEAR(std::max(fast[i], ref[i]), 0.01f, 1e-6f) << "i=" << i;
          fast[i] = ref[i] = 0.0f;
        }
        continue;
      }
      ASSERT_NEAR(fast[i], ref[i], 1e-6f) << "i=" << i << " step=" << step;
    }
  }
  EXPECT_EQ(fast[0], 1.0f);
}

TEST(Decay, DecayTimeMatchesThePaper) {
  // Eq. 1 from 0.999 to 0 at α = 0.3: 34 steps of 0.72 s = 24.48 s, 32 of 0.765 s.
  EXPECT_NEAR(kernels::decayTimeSeconds(0.3, 0.72), 24.48, 1e-9);
  EXPECT_NEAR(kernels::decayTimeSeconds(0.3, 0.765), 24.48, 1e-9);
  EXPECT_NEAR(kernels::decayTimeSeconds(0.3, 1.0 / 15.0), 21.4, 1e-9);
  // The continuous limit |li(0.999)| / α = 21.10 s.
  EXPECT_NEAR(kernels::decayTimeSeconds(0.3, 1e-4), 21.10, 0.01);
  double previous = kernels::decayTimeSeconds(0.3, 0.1);
  for (double dt : {0.03, 0.01, 0.003, 0.001}) {
    const double t = kernels::decayTimeSeconds(0.3, dt);
    EXPECT_LT(std::abs(t - 21.10), std::abs(previous - 21.10) + 1e-9);
    previous = t;
  }
}

FrameUpdate update(double stamp, std::vector<VoxelKey> occ, std::vector<VoxelKey> free,
                   int camera = 0) {
  FrameUpdate u;
  u.camera_id = camera;
  u.stamp_s = stamp;
  u.occupied = std::move(occ);
  u.observed_free = std::move(free);
  return u;
}

TEST(DangerMapDecay, OccupiedResetsObservedFreeDecaysUnobservedHolds) {
  MapConfig cfg;
  DangerMap map(cfg);
  const VoxelKey a{1, 2, 3}, b{-4, 5, 6};
  map.apply(update(0.0, {a, b}, {}));
  EXPECT_FLOAT_EQ(map.cost(a), 0.999f);
  EXPECT_FLOAT_EQ(map.cost(b), 0.999f);
  EXPECT_EQ(map.costedCount(), 2u);

  // a seen free, b not observed: a decays by Eq. 1, b holds.
  map.apply(update(0.5, {}, {a}));
  const float expected = 0.999f + std::log(0.999f) * 0.5f * 0.3f;
  EXPECT_NEAR(map.cost(a), expected, 1e-6f);
  EXPECT_FLOAT_EQ(map.cost(b), 0.999f);

  // Seen occupied again: back to 0.999.
  map.apply(update(1.0, {a}, {}));
  EXPECT_FLOAT_EQ(map.cost(a), 0.999f);
}

TEST(DangerMapDecay, DecayToZeroTakes24_48sAt0_72s) {
  MapConfig cfg;
  DangerMap map(cfg);
  const VoxelKey a{0, 0, 0};
  map.apply(update(0.0, {a}, {}));
  double t = 0.0;
  int steps = 0;
  while (map.cost(a) > 0.0f && steps < 1000) {
    t += 0.72;
    ++steps;
    map.apply(update(t, {}, {a}));
  }
  EXPECT_EQ(steps, 34);
  EXPECT_NEAR(t, 24.48, 1e-9);
  EXPECT_EQ(map.costedCount(), 0u);
  EXPECT_EQ(map.blockCount(), 0u);  // the empty block is released
}

TEST(DangerMapDecay, DeltaTIsPerVoxelAndCappedByTheHoldGap) {
  MapConfig cfg;
  cfg.hold_gap_s = 0.2;
  DangerMap map(cfg);
  const VoxelKey a{0, 0, 0}, b{3, 0, 0};
  map.apply(update(0.0, {a}, {}));
  map.apply(update(0.1, {b}, {}));
  // Both seen free at 0.15: a decays by 0.15 s, b by 0.05 s.
  map.apply(update(0.15, {}, {a, b}));
  EXPECT_NEAR(map.cost(a), 0.999f + std::log(0.999f) * 0.15f * 0.3f, 1e-6f);
  EXPECT_NEAR(map.cost(b), 0.999f + std::log(0.999f) * 0.05f * 0.3f, 1e-6f);
  // Unobserved for 5 s, then seen: only the hold gap (0.2 s) decays.
  const float before = map.cost(a);
  map.apply(update(5.15, {}, {a}));
  EXPECT_NEAR(map.cost(a), before + std::log(before) * 0.2f * 0.3f, 1e-6f);
}

TEST(DangerMapDecay, DecayUnobservedSwitch) {
  MapConfig cfg;
  cfg.decay_unobserved = true;
  DangerMap map(cfg);
  const VoxelKey a{0, 0, 0};
  map.apply(update(0.0, {a}, {}));
  map.apply(update(1.0, {}, {}));
  EXPECT_NEAR(map.cost(a), 0.999f + std::log(0.999f) * 1.0f * 0.3f, 1e-6f);
}

TEST(DangerMapDecay, OccupiedNowFollowsEachCamerasLatestFrame) {
  MapConfig cfg;
  cfg.occupied_now_window_s = 0.2;
  DangerMap map(cfg);
  const VoxelKey a{0, 0, 0}, b{1, 0, 0};
  map.apply(update(0.0, {a}, {}, 0));
  map.apply(update(0.05, {b}, {}, 1));
  EXPECT_TRUE(map.isOccupiedNow(a));
  EXPECT_TRUE(map.isOccupiedNow(b));
  // Camera 0's next frame no longer sees a.
  map.apply(update(0.1, {}, {}, 0));
  EXPECT_FALSE(map.isOccupiedNow(a));
  EXPECT_TRUE(map.isOccupiedNow(b));
  EXPECT_FLOAT_EQ(map.cost(a), 0.999f);  // still costed: danger remains, "now" does not
  // Camera 1 goes silent: its voxels stop being "now" once its frame is older than 0.2 s.
  map.apply(update(0.4, {}, {}, 0));
  EXPECT_FALSE(map.isOccupiedNow(b));
  EXPECT_TRUE(map.isOccupiedNow(b, 0.1));
}

// An update of at least kParallelApplyKeys keys is split over the arena's threads by block:
// the same costs, stamps, occupied-now layer and block order as on one thread, voxel for
// voxel, also when an update creates blocks next to existing ones and two cameras share
// voxels.
TEST(DangerMapDecay, ALargeUpdateSplitOverThreadsGivesTheSameMap) {
  std::vector<VoxelKey> slab, half, grown;
  for (int x = 0; x < 64; ++x) {
    for (int y = 0; y < 64; ++y) {
      for (int z = 0; z < 20; ++z) {
        slab.push_back({x - 32, y - 32, z});
        if ((x + y + z) % 2 == 0) half.push_back({x - 32, y - 32, z});
      }
    }
  }
  // Half of the slab plus voxels above it, in blocks that do not exist yet, interleaved in
  // ascending (z, y, x) order as the integrator produces them.
  for (int z = 0; z < 30; ++z) {
    for (int y = 0; y < 64; y += 3) {
      for (int x = 0; x < 64; x += 2) grown.push_back({x - 32, y - 32, z});
    }
  }
  ASSERT_GE(slab.size(), DangerMap::kParallelApplyKeys);
  ASSERT_GE(grown.size(), DangerMap::kParallelApplyKeys);
  using Voxel = std::tuple<int, int, int, float, double, bool, bool>;
  auto run = [&](int threads) {
    DangerMap map(MapConfig{});
    map.setWorkspace({-2.0, -2.0, -0.5}, {2.0, 2.0, 1.5});
    std::vector<engine::ApplyStats> stats;
    tbb::task_arena arena(threads);
    arena.execute([&] {
      stats.push_back(map.apply(update(0.0, slab, {})));
      stats.push_back(map.apply(update(0.5, half, slab)));      // half stays occupied, half decays
      stats.push_back(map.apply(update(0.6, grown, half, 1)));  // camera 1 adds blocks
      stats.push_back(map.apply(update(1.0, {}, slab)));        // all seen free by camera 0
    });
    std::vector<Voxel> m;
    map.forEachCosted([&](const VoxelKey& k, float cost) {
      m.emplace_back(k.x, k.y, k.z, cost, map.lastUpdate(k), map.isOccupiedNow(k),
                     map.isOccupiedNow(k, 0.1));
    });
    std::vector<std::size_t> counts;
    for (const auto& st : stats) {
      counts.insert(counts.end(), {st.reset, st.decayed, st.removed, st.held});
    }
    return std::make_pair(m, counts);
  };
  const auto one = run(1);
  ASSERT_EQ(one.second[0], slab.size());
  EXPECT_EQ(one.second[5], slab.size() - half.size());  // the second update decayed the rest
  for (int threads : {2, 4}) {
    const auto split = run(threads);
    EXPECT_EQ(one.first, split.first) << threads << " threads";
    EXPECT_EQ(one.second, split.second) << threads << " threads";
  }
}

TEST(DangerMapDecay, SetCostValidates) {
  DangerMap map(MapConfig{});
  EXPECT_THROW(map.setCost({0, 0, 0}, 1.5f, 0.0), Error);
  EXPECT_THROW(map.setCost({0, 0, 0}, -0.1f, 0.0), Error);
  map.setCost({0, 0, 0}, 0.5f, 0.0);
  EXPECT_FLOAT_EQ(map.cost({0, 0, 0}), 0.5f);
  map.setCost({0, 0, 0}, 0.0f, 1.0);
  EXPECT_EQ(map.costedCount(), 0u);
}

TEST(MapConfig, ValidateRejectsBadValues) {
  MapConfig c;
  c.resolution_m = -1;
  EXPECT_THROW(c.validate(), Error);
  c = MapConfig{};
  c.alpha = 0;
  EXPECT_THROW(c.validate(), Error);
  c = MapConfig{};
  c.cost_floor = 1.0f;
  EXPECT_THROW(c.validate(), Error);
  EXPECT_THROW(DangerMap{c}, Error);
  try {
    MapConfig bad;
    bad.resolution_m = -0.25;
    bad.validate();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("-0.25"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace dangermap
