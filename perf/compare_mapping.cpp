// compare_mapping: OctoMap insertPointCloud and dangermap's integrator on the same frames, in
// one run. Prints a table and, as its last line, a JSON object of the figures.
//
// Input: Kinect V2 frames of the built-in simulated rig (the paper's layout, default scene
// with a moving forearm), cropped to 1.5 m around the base. Both sides get the same base-
// frame points (dangermap receives the organised camera frame with the cropped pixels set
// to NaN; OctoMap receives those points transformed by dangermap's own transform kernel, so
// the floats are identical). Also the real scans that Debian's liboctomap-dev ships.

#include <octomap/OcTree.h>
#include <pthread.h>
#include <sched.h>
#include <tbb/task_arena.h>

#include <atomic>
#include <iomanip>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "dangermap/engine/integrator.hpp"
#include "dangermap/hw/sim/rig.hpp"
#include "dangermap/io/octomap_scans.hpp"
#include "dangermap/kernels/transform_crop.hpp"
#include "perf_common.hpp"

using namespace dangermap;
using engine::FreeSpaceBackend;
using engine::Integrator;
using engine::IntegratorConfig;
using engine::RayMode;
using kernels::Frame;
using kernels::VoxelKey;
using perf::Clock;

namespace {

constexpr float kCropRadius = 1.5f;

struct SharedFrame {
  Frame frame;                // organised, camera frame, cropped pixels NaN
  octomap::Pointcloud cloud;  // the same points in the base frame
  octomap::point3d origin;
};

SharedFrame share(const Frame& f) {
  SharedFrame s;
  s.frame = f;
  kernels::CropParams crop;
  crop.radius_m = kCropRadius;
  kernels::PointsSoA base;
  std::vector<std::uint32_t> kept;
  const Eigen::Isometry3f T = f.T_base_cam.cast<float>();
  kernels::transformCrop(f.points, T, crop, base, &kept);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::vector<std::uint8_t> keep(f.points.size(), 0);
  for (auto i : kept) keep[i] = 1;
  for (std::size_t i = 0; i < f.points.size(); ++i) {
    if (!keep[i]) s.frame.points.x[i] = s.frame.points.y[i] = s.frame.points.z[i] = nan;
  }
  for (std::size_t i = 0; i < base.size(); ++i) s.cloud.push_back(base.x[i], base.y[i], base.z[i]);
  const Eigen::Vector3f o = T.translation();
  s.origin = octomap::point3d(o.x(), o.y(), o.z());
  return s;
}

IntegratorConfig comparisonConfig(RayMode mode, FreeSpaceBackend backend, int threads) {
  IntegratorConfig c;
  c.ray_mode = mode;
  c.backend = backend;
  c.num_threads = threads;
  c.preprocess.crop.radius_m = kCropRadius;  // a no-op on these frames; sizes the workspace
  c.preprocess.downsample = false;
  c.preprocess.outlier_stage = engine::OutlierStage::kOff;
  c.preprocess.cropped_points_clear_space = false;  // OctoMap never sees the cropped points
  c.preprocess.flying_pixel_filter = false;         // both sides get every point
  return c;
}

struct Timing {
  double preprocess_ms = NAN, freespace_ms = NAN, apply_ms = NAN;
  double median_ms = NAN;
  double p90_ms = NAN;
  std::size_t memory_bytes = 0;
  std::string backend;
};

Timing timeOctomap(const std::vector<SharedFrame>& frames, bool discretize) {
  octomap::OcTree tree(0.05);
  std::vector<double> ms;
  for (const auto& f : frames) {
    const auto t0 = Clock::now();
    tree.insertPointCloud(f.cloud, f.origin, -1.0, false, discretize);
    ms.push_back(perf::msSince(t0));
  }
  Timing t;
  t.median_ms = perf::median(ms);
  t.p90_ms = perf::percentile(ms, 0.9);
  t.memory_bytes = tree.memoryUsage();
  return t;
}

Timing timeDangermap(const std::vector<SharedFrame>& frames, RayMode mode, FreeSpaceBackend backend,
                     int threads) {
  Integrator integ(comparisonConfig(mode, backend, threads));
  std::vector<double> ms, pre, fs, ap;
  std::string used;
  for (const auto& f : frames) {
    const auto t0 = Clock::now();
    const auto st = integ.integrate(f.frame);
    ms.push_back(perf::msSince(t0));
    pre.push_back(st.preprocess_ms);
    fs.push_back(st.freespace_ms);
    ap.push_back(st.apply_ms);
    used = engine::toString(st.backend);
  }
  Timing t;
  t.preprocess_ms = perf::median(pre);
  t.freespace_ms = perf::median(fs);
  t.apply_ms = perf::median(ap);
  t.median_ms = perf::median(ms);
  t.p90_ms = perf::percentile(ms, 0.9);
  t.memory_bytes = integ.map().memoryBytes();
  t.backend = used;
  return t;
}

std::vector<VoxelKey> toKeys(const octomap::KeySet& set) {
  std::vector<VoxelKey> v;
  v.reserve(set.size());
  for (const auto& k : set) {
    v.push_back({int(k[0]) - kernels::kOctomapKeyOffset, int(k[1]) - kernels::kOctomapKeyOffset,
                 int(k[2]) - kernels::kOctomapKeyOffset});
  }
  std::sort(v.begin(), v.end());
  return v;
}

std::size_t differences(const std::vector<VoxelKey>& a, const std::vector<VoxelKey>& b) {
  std::vector<VoxelKey> d;
  std::set_symmetric_difference(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(d));
  return d.size();
}

// Agreement of one frame: 1 − |A Δ B| / |B| over occupied and free keys together.
double agreement(const Frame& ours_frame, const octomap::Pointcloud& cloud,
                 const octomap::point3d& origin, RayMode mode, const IntegratorConfig& cfg,
                 std::size_t* diff_out = nullptr) {
  Integrator integ(cfg);
  std::vector<VoxelKey> occ, fr;
  integ.computeUpdateKeys(ours_frame, occ, fr);
  octomap::OcTree tree(cfg.map.resolution_m);
  octomap::KeySet free_cells, occupied_cells;
  if (mode == RayMode::kExact) {
    tree.computeUpdate(cloud, origin, free_cells, occupied_cells, cfg.max_range_m);
  } else {
    tree.computeDiscreteUpdate(cloud, origin, free_cells, occupied_cells, cfg.max_range_m);
  }
  const auto ref_occ = toKeys(occupied_cells), ref_free = toKeys(free_cells);
  const std::size_t d = differences(occ, ref_occ) + differences(fr, ref_free);
  if (diff_out) *diff_out = d;
  const double total = double(ref_occ.size() + ref_free.size());
  return total > 0 ? 1.0 - d / total : 1.0;
}

// The machine's own ceiling for two threads: the best of three streaming reads of `words`
// 32-bit words from memory on one thread, then split over two (std::thread, no TBB), as
// GB/s. Stages that stream a frame from memory cannot scale past the ratio of the two.
std::pair<double, double> streamingBandwidth(std::size_t words) {
  std::vector<std::uint32_t> a(words, 1u);
  double gbs[2] = {0.0, 0.0};
  for (int threads = 1; threads <= 2; ++threads) {
    for (int rep = 0; rep < 3; ++rep) {
      std::vector<std::uint64_t> sums(threads, 0);
      const auto t0 = Clock::now();
      std::vector<std::thread> pool;
      for (int t = 0; t < threads; ++t) {
        pool.emplace_back([&, t] {
          const std::size_t b = words / threads * t, e = words / threads * (t + 1);
          std::uint64_t sum = 0;
          for (std::size_t i = b; i < e; ++i) sum += a[i];
          sums[t] = sum;
        });
      }
      for (auto& th : pool) th.join();
      const double s = perf::msSince(t0) * 1e-3;
      std::uint64_t total = 0;
      for (auto x : sums) total += x;
      if (total != words) std::cerr << "streaming read: bad sum\n";
      gbs[threads - 1] = std::max(gbs[threads - 1], double(words) * 4.0 / s * 1e-9);
    }
  }
  return {gbs[0], gbs[1]};
}

// The time for a cache line to go from one core to another and back: two threads, pinned to
// the first two CPUs this process may use, hand a counter back and forth; the median of three
// runs of 20,000 hand-overs, in ns per round trip (0 with fewer than two CPUs). Work that one
// thread writes and the other reads pays this latency per line, and so do the stages of one
// frame split over two threads. On a virtual machine the host may move the two virtual CPUs
// between cores that share a cache and cores that do not from one second to the next (this
// machine: about 100 ns, and 240–1150 ns). A thread that has waited long yields, so that the
// probe ends even where both threads share one CPU (then it reports the scheduler's time).
double coreRoundTripNs() {
  cpu_set_t allowed;
  CPU_ZERO(&allowed);
  if (sched_getaffinity(0, sizeof(allowed), &allowed) != 0) return 0.0;
  int cpus[2] = {-1, -1};
  for (int c = 0, found = 0; c < CPU_SETSIZE && found < 2; ++c) {
    if (CPU_ISSET(c, &allowed)) cpus[found++] = c;
  }
  if (cpus[1] < 0) return 0.0;
  auto pin = [](int cpu) {
    cpu_set_t one;
    CPU_ZERO(&one);
    CPU_SET(cpu, &one);
    pthread_setaffinity_np(pthread_self(), sizeof(one), &one);
  };
  constexpr int kHandOvers = 20000;
  auto waitFor = [](const std::atomic<int>& turn, int value) {
    for (int polls = 1; turn.load(std::memory_order_acquire) != value; ++polls) {
      if (polls % 4096 == 0) std::this_thread::yield();
    }
  };
  std::vector<double> runs;
  for (int run = 0; run < 3; ++run) {
    alignas(64) std::atomic<int> turn{0};
    double ns = 0.0;
    std::thread a([&] {
      pin(cpus[0]);
      const auto t0 = Clock::now();
      for (int i = 0; i < kHandOvers; ++i) {
        turn.store(2 * i + 1, std::memory_order_release);
        waitFor(turn, 2 * i + 2);
      }
      ns = perf::msSince(t0) * 1e6 / kHandOvers;
    });
    std::thread b([&] {
      pin(cpus[1]);
      for (int i = 0; i < kHandOvers; ++i) {
        waitFor(turn, 2 * i + 1);
        turn.store(2 * i + 2, std::memory_order_release);
      }
    });
    a.join();
    b.join();
    runs.push_back(ns);
  }
  return perf::median(runs);
}

// Rows [r0, r1) of an organised frame as a frame of their own (the principal point moved
// with them).
Frame frameRows(const Frame& f, int r0, int r1) {
  Frame g = f;
  const std::size_t w = static_cast<std::size_t>(f.camera.width);
  g.camera.height = r1 - r0;
  g.camera.cy -= r0;
  for (auto [to, from] : {std::pair{&g.points.x, &f.points.x}, std::pair{&g.points.y, &f.points.y},
                          std::pair{&g.points.z, &f.points.z}}) {
    to->assign(from->begin() + r0 * w, from->begin() + r1 * w);
  }
  return g;
}

// The machine's ceiling for one frame's work on two threads when the threads share nothing:
// each frame's rows are split in two and each part goes into a map of its own, on a thread of
// its own (one thread each), both parts of a frame started together. The split row is chosen
// so that the two parts take equally long on one thread. This is less work than the whole
// frame into one map (each map holds only its part's voxels), so the ratio bounds from above
// what splitting one frame over two threads can give on this machine at this moment.
struct HalvesCeiling {
  int split_row = 0;
  double whole_ms = 0.0;                 // the whole frame, one thread, median
  double top_ms = 0.0, bottom_ms = 0.0;  // each part alone, one thread, median
  double both_ms = 0.0;                  // both parts at once, median
};

HalvesCeiling privateHalvesCeiling(const std::vector<SharedFrame>& frames) {
  HalvesCeiling h;
  if (frames.empty() || !frames.front().frame.organised) return h;
  const IntegratorConfig cfg = comparisonConfig(RayMode::kDiscretized, FreeSpaceBackend::kAuto, 1);
  const int H = frames.front().frame.camera.height;
  auto pass = [&](const std::vector<Frame>& fs) {
    Integrator integ(cfg);
    std::vector<double> ms;
    for (const auto& f : fs) {
      const auto t0 = Clock::now();
      integ.integrate(f);
      ms.push_back(perf::msSince(t0));
    }
    return perf::median(ms);
  };
  auto parts = [&](int row, std::vector<Frame>& top, std::vector<Frame>& bottom) {
    top.clear();
    bottom.clear();
    for (const auto& f : frames) {
      top.push_back(frameRows(f.frame, 0, row));
      bottom.push_back(frameRows(f.frame, row, H));
    }
  };
  // The balanced split, by bisection (each step a pass over all the frames).
  std::vector<Frame> top, bottom;
  int lo = H / 8, hi = H - H / 8;
  while (hi - lo > 2) {
    const int mid = (lo + hi) / 2;
    parts(mid, top, bottom);
    (pass(top) < pass(bottom) ? lo : hi) = mid;
  }
  h.split_row = (lo + hi) / 2;
  parts(h.split_row, top, bottom);
  h.whole_ms = timeDangermap(frames, RayMode::kDiscretized, FreeSpaceBackend::kAuto, 1).median_ms;
  h.top_ms = pass(top);
  h.bottom_ms = pass(bottom);
  // Both parts at once: this thread takes the top rows, a second the bottom rows.
  Integrator a(cfg), b(cfg);
  std::atomic<int> go{-1}, done{-1};
  std::thread worker([&] {
    for (int i = 0; i < static_cast<int>(bottom.size()); ++i) {
      while (go.load(std::memory_order_acquire) < i) {
      }
      b.integrate(bottom[i]);
      done.store(i, std::memory_order_release);
    }
  });
  std::vector<double> ms;
  for (int i = 0; i < static_cast<int>(top.size()); ++i) {
    const auto t0 = Clock::now();
    go.store(i, std::memory_order_release);
    a.integrate(top[i]);
    while (done.load(std::memory_order_acquire) < i) {
    }
    ms.push_back(perf::msSince(t0));
  }
  worker.join();
  h.both_ms = perf::median(ms);
  return h;
}

// Cores whose round trip is below this share a cache (see coreRoundTripNs).
constexpr double kCoresNearNs = 200.0;

// Where the two CPUs were during a pass, from the round trips just before and after it.
const char* coresClass(double before_ns, double after_ns) {
  if (before_ns <= 0.0 || after_ns <= 0.0) return "unknown";
  if (before_ns < kCoresNearNs && after_ns < kCoresNearNs) return "near";
  if (before_ns >= kCoresNearNs && after_ns >= kCoresNearNs) return "apart";
  return "mixed";
}

}  // namespace

int main(int argc, char** argv) {
  perf::Args args{argc, argv};
  if (args.has("--help")) {
    std::cout << "compare_mapping [--seconds S] [--rounds N] [--tiny] [--no-scans]\n"
                 "  --seconds S  simulated seconds of the rig to use (default 4)\n"
                 "  --rounds N   timing rounds; each ratio is the median of the per-round\n"
                 "               ratios (default 5)\n"
                 "  --tiny       a very small run for CI (0.4 s, no scans)\n"
                 "  --no-scans   skip the liboctomap example scans\n";
    return 0;
  }
  const bool tiny = args.has("--tiny");
  const double seconds = tiny ? 0.4 : args.number("--seconds", 4.0);
  const bool scans = !tiny && !args.has("--no-scans");
  nlohmann::json out;

  // ---- Rig frames ------------------------------------------------------------------------
  std::cerr << "rendering " << seconds << " s of the paper rig...\n";
  auto rig = hw::sim::SimulatedRig::paper(1);
  std::vector<Frame> all;
  rig.framesUntil(seconds, all);
  std::vector<SharedFrame> kv2;
  for (const auto& f : all) {
    if (f.camera_id == 0) kv2.push_back(share(f));
  }
  std::size_t pts = 0;
  for (const auto& f : kv2) pts += f.cloud.size();
  std::cout << "Kinect V2 frames: " << kv2.size() << ", " << (kv2.empty() ? 0 : pts / kv2.size())
            << " points per frame after the 1.5 m crop (of " << 512 * 424 << ")\n\n";

  // ---- Timing: OctoMap vs dangermap, in rounds ------------------------------------------
  // This machine's speed drifts by up to 40 % within seconds, so every ratio is taken between
  // passes run next to each other: each round times OctoMap, then dangermap on one thread,
  // then on two threads, over all the frames (each pass into a fresh map), once for each
  // ray mode, then dangermap's other backends. A ratio is computed per round; the figure is
  // the median over the rounds, and every round's value is printed.
  const int rounds = tiny ? 1 : std::max(1, int(args.number("--rounds", 5)));
  std::vector<double> r_speedup_disc, r_speedup_exact, r_scaling, r_scaling_exact,
      r_speedup_disc_same, r_round_trip;
  std::vector<std::string> r_cores;
  std::map<std::string, std::vector<Timing>> per_round;
  Timing oct_exact, oct_disc, disc2, exact2;
  std::map<std::string, Timing> ours;
  for (int r = 0; r < rounds; ++r) {
    std::cerr << "timing round " << r + 1 << " of " << rounds << "...\n";
    const Timing od = timeOctomap(kv2, true);
    const Timing d1 = timeDangermap(kv2, RayMode::kDiscretized, FreeSpaceBackend::kAuto, 1);
    // The cores' round trip just before and just after the two-thread pass (~0.1 s): a round
    // is "near" when both are below kCoresNearNs, "apart" when both are above.
    const double rt_before = coreRoundTripNs();
    const Timing d2 = timeDangermap(kv2, RayMode::kDiscretized, FreeSpaceBackend::kAuto, 2);
    const double rt_after = coreRoundTripNs();
    r_round_trip.push_back(0.5 * (rt_before + rt_after));
    r_cores.push_back(coresClass(rt_before, rt_after));
    const Timing oe = timeOctomap(kv2, false);
    const Timing e1 = timeDangermap(kv2, RayMode::kExact, FreeSpaceBackend::kAuto, 1);
    const Timing e2 = timeDangermap(kv2, RayMode::kExact, FreeSpaceBackend::kAuto, 2);
    per_round["octomap/discretized"].push_back(od);
    per_round["octomap/exact"].push_back(oe);
    per_round["discretized/auto"].push_back(d1);
    per_round["exact/auto"].push_back(e1);
    per_round["discretized/auto 2 threads"].push_back(d2);
    per_round["exact/auto 2 threads"].push_back(e2);
    std::map<std::string, Timing> others;
    for (RayMode mode : {RayMode::kDiscretized, RayMode::kExact}) {
      for (FreeSpaceBackend b :
           {FreeSpaceBackend::kDda, FreeSpaceBackend::kEmbree, FreeSpaceBackend::kProjective}) {
        if (b == FreeSpaceBackend::kProjective && mode == RayMode::kDiscretized) continue;
        const std::string name = std::string(engine::toString(mode)) + "/" + engine::toString(b);
        others[name] = timeDangermap(kv2, mode, b, 1);
        per_round[name].push_back(others[name]);
      }
    }
    r_speedup_disc.push_back(od.median_ms / d1.median_ms);
    r_speedup_exact.push_back(oe.median_ms / e1.median_ms);
    r_scaling.push_back(d1.median_ms / d2.median_ms);
    r_scaling_exact.push_back(e1.median_ms / e2.median_ms);
    // The same free-space semantics as OctoMap's discretize=true (one ray per endpoint
    // voxel): the faster of the DDA and Embree backends.
    r_speedup_disc_same.push_back(od.median_ms / std::min(others["discretized/dda"].median_ms,
                                                          others["discretized/embree"].median_ms));
  }
  // The table shows, per configuration, the round with the median per-frame time.
  auto medianRound = [&](const std::string& name) {
    std::vector<Timing> v = per_round[name];
    std::sort(v.begin(), v.end(),
              [](const Timing& a, const Timing& b) { return a.median_ms < b.median_ms; });
    return v[v.size() / 2];
  };
  oct_disc = medianRound("octomap/discretized");
  oct_exact = medianRound("octomap/exact");
  disc2 = medianRound("discretized/auto 2 threads");
  exact2 = medianRound("exact/auto 2 threads");
  for (const auto& [name, v] : per_round) {
    if (name.rfind("octomap/", 0) == 0 || name.find("2 threads") != std::string::npos) continue;
    ours[name] = medianRound(name);
  }
  const Timing disc1 = ours["discretized/auto"];
  const Timing exact1 = ours["exact/auto"];

  std::cout << std::fixed << std::setprecision(3);
  std::cout << "Per Kinect V2 frame, 5 cm, free space + decay, median (p90) ms, the median of "
            << rounds << " rounds\n";
  std::cout << "  OctoMap insertPointCloud discretize=false   " << oct_exact.median_ms << " ("
            << oct_exact.p90_ms << ")\n";
  std::cout << "  OctoMap insertPointCloud discretize=true    " << oct_disc.median_ms << " ("
            << oct_disc.p90_ms << ")\n";
  auto printRow = [](const std::string& name, const char* threads, const Timing& t) {
    std::cout << "  dangermap " << std::left << std::setw(24) << name << " " << threads
              << std::right << t.median_ms << " (" << t.p90_ms << ")  backend " << t.backend
              << "  [pre " << t.preprocess_ms << ", free " << t.freespace_ms << ", apply "
              << t.apply_ms << "]\n";
  };
  for (const auto& [name, t] : ours) printRow(name, "1 thread  ", t);
  printRow("discretized/auto", "2 threads ", disc2);
  printRow("exact/auto", "2 threads ", exact2);
  auto printRounds = [](const char* label, const std::vector<double>& v) {
    std::cout << "  " << std::left << std::setw(36) << label << std::right;
    for (double x : v) std::cout << " " << std::setw(7) << x;
    std::cout << "   median " << perf::median(v) << "\n";
  };
  std::cout << "  per round (each ratio between passes run one after the other):\n";
  auto roundMs = [&](const std::string& name) {
    std::vector<double> v;
    for (const auto& t : per_round[name]) v.push_back(t.median_ms);
    return v;
  };
  printRounds("OctoMap discretize=true, ms", roundMs("octomap/discretized"));
  printRounds("dangermap discretized, 1 thread, ms", roundMs("discretized/auto"));
  printRounds("dangermap discretized, 2 threads, ms", roundMs("discretized/auto 2 threads"));
  printRounds("speedup discretized (auto backend)", r_speedup_disc);
  printRounds("speedup discretized, one ray/voxel", r_speedup_disc_same);
  printRounds("speedup exact", r_speedup_exact);
  printRounds("two-thread scaling discretized", r_scaling);
  printRounds("two-thread scaling exact", r_scaling_exact);
  printRounds("core round trip ns (disc. 2 threads)", r_round_trip);
  std::cout << "  " << std::left << std::setw(36) << "cores during it" << std::right;
  for (const auto& c : r_cores) std::cout << " " << std::setw(7) << c;
  std::cout << "\n";
  // Two-thread scaling by where the host had put the two CPUs: the median of the rounds of
  // each class, for the classes that occurred.
  std::map<std::string, std::vector<double>> scaling_by_cores;
  for (std::size_t r = 0; r < r_cores.size(); ++r) {
    scaling_by_cores[r_cores[r]].push_back(r_scaling[r]);
  }
  std::map<std::string, double> scaling_cores;  // "near" / "apart" → median scaling
  for (const char* c : {"near", "apart"}) {
    const auto it = scaling_by_cores.find(c);
    if (it == scaling_by_cores.end()) continue;
    scaling_cores[c] = perf::median(it->second);
    std::cout << "  two-thread scaling discretized, cores " << std::left << std::setw(6) << c
              << std::right << " median " << scaling_cores[c] << " over " << it->second.size()
              << " round(s)\n";
  }
  const double speedup_disc = perf::median(r_speedup_disc);
  const double speedup_disc_same = perf::median(r_speedup_disc_same);
  const double speedup_exact = perf::median(r_speedup_exact);
  const double scaling = perf::median(r_scaling);
  const double scaling_exact = perf::median(r_scaling_exact);
  const double points_per_s =
      kv2.empty() ? 0 : (pts / double(kv2.size())) / (disc1.median_ms * 1e-3);
  std::cout << "  speedup discretized " << speedup_disc << "x (auto backend " << disc1.backend
            << "; with one ray per endpoint voxel as OctoMap: " << speedup_disc_same << "x), exact "
            << speedup_exact << "x; two-thread scaling " << scaling << "x (exact " << scaling_exact
            << "x)\n";
  std::cout << "  memory: dangermap " << disc1.memory_bytes / 1024 << " KiB, OctoMap "
            << oct_disc.memory_bytes / 1024 << " KiB\n\n";

  const auto [bw1, bw2] =
      streamingBandwidth(tiny ? (std::size_t{8} << 20) : (std::size_t{64} << 20));
  std::cout << "  machine ceiling: streaming read from memory " << bw1 << " GB/s on one thread, "
            << bw2 << " GB/s on two (" << bw2 / bw1 << "x)\n";
  const HalvesCeiling halves = privateHalvesCeiling(kv2);
  const double halves_scaling = halves.both_ms > 0.0 ? halves.whole_ms / halves.both_ms : 0.0;
  std::cout << "  machine ceiling: each frame's rows split at row " << halves.split_row
            << " into two maps, one thread each, nothing shared: whole frame " << halves.whole_ms
            << " ms, the parts alone " << halves.top_ms << " / " << halves.bottom_ms
            << " ms, both at once " << halves.both_ms << " ms (" << halves_scaling << "x)\n\n";

  // ---- Agreement with OctoMap's computeUpdate ------------------------------------------
  double worst_disc = 1.0, worst_exact = 1.0;
  std::size_t checked = 0;
  for (std::size_t i = 0; i < kv2.size(); i += std::max<std::size_t>(1, kv2.size() / 8)) {
    for (RayMode mode : {RayMode::kDiscretized, RayMode::kExact}) {
      const double a = agreement(kv2[i].frame, kv2[i].cloud, kv2[i].origin, mode,
                                 comparisonConfig(mode, FreeSpaceBackend::kDda, 1));
      (mode == RayMode::kExact ? worst_exact : worst_disc) =
          std::min(mode == RayMode::kExact ? worst_exact : worst_disc, a);
    }
    ++checked;
  }
  double worst_scan = 1.0;
  std::size_t scan_frames = 0;
  if (scans) {
    for (const char* name : {"spherical_scan.graph", "scan.dat.bz2"}) {
      std::vector<Frame> frames;
      try {
        frames = io::readOctomapScans(io::defaultOctomapScanPath(name));
      } catch (const std::exception& e) {
        std::cerr << "skipping " << name << ": " << e.what() << "\n";
        continue;
      }
      for (std::size_t i = 0; i < frames.size(); i += std::max<std::size_t>(1, frames.size() / 4)) {
        const Frame& f = frames[i];
        kernels::PointsSoA base;
        kernels::CropParams none;
        none.radius_m = 0.0f;
        kernels::transformCrop(f.points, f.T_base_cam.cast<float>(), none, base);
        octomap::Pointcloud cloud;
        for (std::size_t j = 0; j < base.size(); ++j)
          cloud.push_back(base.x[j], base.y[j], base.z[j]);
        const Eigen::Vector3f o = f.T_base_cam.translation().cast<float>();
        for (RayMode mode : {RayMode::kDiscretized, RayMode::kExact}) {
          auto cfg = comparisonConfig(mode, FreeSpaceBackend::kDda, 1);
          cfg.preprocess.crop.radius_m = 0.0f;  // outdoor scans: no workspace crop
          cfg.max_range_m = 20.0;
          cfg.map.resolution_m = 0.2;
          const double a = agreement(f, cloud, octomap::point3d(o.x(), o.y(), o.z()), mode, cfg);
          worst_scan = std::min(worst_scan, a);
        }
        ++scan_frames;
      }
    }
  }
  std::cout << "Key agreement with OctoMap computeUpdate (worst frame): discretized " << worst_disc
            << ", exact " << worst_exact << " over " << checked << " rig frames; liboctomap scans "
            << worst_scan << " over " << scan_frames << " scans (0.2 m, max range 20 m)\n\n";

  // ---- The whole rig at raw rate with the default pipeline, one thread ------------------
  // Three passes over the same frames, each into a fresh map; the median pass is the figure
  // (one pass takes about a second, and other work on the machine moves single runs by
  // ±15 %).
  constexpr int kRigPasses = 3;
  std::size_t raw_points = 0;
  std::map<int, std::vector<double>> per_camera_ms, per_camera_pre, per_camera_free;
  std::vector<double> pass_cpu_ms, pass_wall_ms;
  for (int pass = 0; pass < kRigPasses; ++pass) {
    IntegratorConfig def;
    def.num_threads = 1;
    Integrator integ(def);
    raw_points = 0;
    const auto t_rig = Clock::now();
    const double cpu_rig0 = perf::processCpuMs();
    for (const auto& f : all) {
      const auto t0 = Clock::now();
      const auto st = integ.integrate(f);
      per_camera_ms[f.camera_id].push_back(perf::msSince(t0));
      per_camera_pre[f.camera_id].push_back(st.preprocess_ms);
      per_camera_free[f.camera_id].push_back(st.freespace_ms);
      raw_points += f.points.size();
    }
    pass_wall_ms.push_back(perf::msSince(t_rig));
    pass_cpu_ms.push_back(perf::processCpuMs() - cpu_rig0);
  }
  const double rig_ms = perf::median(pass_wall_ms);
  const double rig_cpu_ms = perf::median(pass_cpu_ms);
  const double span_s = seconds;
  // The share of one core is the CPU time the integration took per second of data; the wall
  // time beside it equals it on an otherwise idle machine and grows when other work runs.
  const double core_fraction = rig_cpu_ms * 1e-3 / span_s;
  const double wall_fraction = rig_ms * 1e-3 / span_s;
  std::cout << "Whole rig, default pipeline (crop, downsample, outlier removal, discretized rays, "
               "auto backend), one thread:\n  "
            << all.size() << " frames, " << raw_points / span_s / 1e6 << " M raw points/s, "
            << rig_cpu_ms << " ms of CPU for " << span_s << " s of data = " << 100.0 * core_fraction
            << " % of one core (wall " << rig_ms << " ms, " << 100.0 * wall_fraction
            << " %); median of " << kRigPasses << " passes, CPU ms per pass:";
  for (const double ms : pass_cpu_ms) std::cout << ' ' << ms;
  std::cout << '\n';
  for (const auto& [cam, ms] : per_camera_ms) {
    std::cout << "  camera " << cam << ": median " << perf::median(ms)
              << " ms per frame (pre-processing " << perf::median(per_camera_pre[cam])
              << ", free space " << perf::median(per_camera_free[cam]) << ")\n";
  }

  // ---- The whole rig in batches: each 1/30 s window's frames (one per camera at most,
  // the F200's period) integrated together, their pre-processing and free space in parallel;
  // one and two threads on the same batches.
  std::vector<std::vector<const Frame*>> batches;
  {
    std::vector<const Frame*> by_stamp;
    for (const auto& f : all) by_stamp.push_back(&f);
    std::stable_sort(by_stamp.begin(), by_stamp.end(),
                     [](const Frame* a, const Frame* b) { return a->stamp_s < b->stamp_s; });
    constexpr double kWindow = 1.0 / 30.0;
    for (const Frame* f : by_stamp) {
      if (batches.empty() || f->stamp_s >= batches.back().front()->stamp_s + kWindow) {
        batches.emplace_back();
      }
      batches.back().push_back(f);
    }
  }
  double batch_ms[3] = {0.0, 0.0, 0.0};
  for (int threads : {1, 2}) {
    IntegratorConfig cfg;
    cfg.num_threads = threads;
    Integrator batched(cfg);
    const auto t0 = Clock::now();
    for (const auto& b : batches) batched.integrateBatch(b);
    batch_ms[threads] = perf::msSince(t0);
  }
  const double rig_scaling = batch_ms[1] / batch_ms[2];
  std::cout << "Whole rig in " << batches.size()
            << " batches of the frames within 1/30 s: one thread " << batch_ms[1]
            << " ms, two threads " << batch_ms[2] << " ms for " << span_s
            << " s of data (two-thread scaling " << rig_scaling << "x)\n";

  out["frames"] = kv2.size();
  out["points_per_frame"] = kv2.empty() ? 0 : pts / kv2.size();
  out["octomap_ms"] = {{"exact", oct_exact.median_ms}, {"discretized", oct_disc.median_ms}};
  nlohmann::json backends;
  for (const auto& [name, t] : ours) backends[name] = t.median_ms;
  out["dangermap_ms"] = backends;
  out["speedup_discretized"] = speedup_disc;
  out["speedup_discretized_same_rays"] = speedup_disc_same;
  out["speedup_exact"] = speedup_exact;
  out["thread_scaling"] = scaling;
  out["thread_scaling_exact"] = scaling_exact;
  out["points_per_s"] = points_per_s;
  out["key_agreement"] = std::min(worst_disc, worst_exact);
  out["key_agreement_scans"] = worst_scan;
  out["rig_core_fraction"] = core_fraction;
  out["rig_wall_fraction"] = wall_fraction;
  out["thread_scaling_rig_batches"] = rig_scaling;
  out["rounds"] = rounds;
  out["machine_stream_scaling"] = bw2 / bw1;
  out["machine_private_halves_scaling"] = halves_scaling;
  out["core_round_trip_ns"] = perf::median(r_round_trip);
  for (const char* c : {"near", "apart"}) {
    const auto it = scaling_cores.find(c);
    out[std::string("thread_scaling_cores_") + c] =
        it == scaling_cores.end() ? nlohmann::json(nullptr) : nlohmann::json(it->second);
  }
  out["per_round"] = {{"speedup_discretized", r_speedup_disc},
                      {"speedup_discretized_same_rays", r_speedup_disc_same},
                      {"speedup_exact", r_speedup_exact},
                      {"thread_scaling", r_scaling},
                      {"thread_scaling_exact", r_scaling_exact},
                      {"core_round_trip_ns", r_round_trip},
                      {"cores", r_cores}};
  out["memory_ratio"] = double(disc1.memory_bytes) / double(oct_disc.memory_bytes);
  std::cout << out.dump() << std::endl;
  return 0;
}
