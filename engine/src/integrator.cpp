#include "dangermap/engine/integrator.hpp"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstring>
#include <unordered_set>

#include "dangermap/error.hpp"
#include "dangermap/kernels/capsule_scene.hpp"
#include "dangermap/kernels/embree_boxes.hpp"
#include "dangermap/kernels/flying_pixels.hpp"
#include "dangermap/kernels/outlier_removal.hpp"
#include "dangermap/kernels/ray_traversal.hpp"
#include "dangermap/kernels/simd.hpp"
#include "dangermap/kernels/tile_rays.hpp"
#include "dangermap/kernels/transform_crop.hpp"
#include "dangermap/kernels/voxel_downsample.hpp"
#include "dangermap/kernels/workspace_cells.hpp"

namespace dangermap::engine {

using kernels::PointsSoA;
using Clock = std::chrono::steady_clock;

namespace {

double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

constexpr std::uint32_t kNoPixel = 0xFFFFFFFFu;

using kernels::segmentCrossesBox;

// Fraction of the segment o → e at which it enters the box [lo, hi] (0 when o is inside),
// shortened by a hair so that an open-interval query does not touch the box.
inline float segmentEntry(const Eigen::Vector3f& o, const Eigen::Vector3f& e,
                          const Eigen::Vector3f& lo, const Eigen::Vector3f& hi) {
  float t0 = 0.0f;
  for (int a = 0; a < 3; ++a) {
    const float d = e[a] - o[a];
    if (d == 0.0f) continue;
    const float ta = (lo[a] - o[a]) / d, tb = (hi[a] - o[a]) / d;
    t0 = std::max(t0, std::min(ta, tb));
  }
  return std::max(0.0f, t0 * (1.0f - 1e-6f));
}

// |d| as OctoMap's point3d::norm computes it (float squares summed left to right, double
// root), so that the max-range test decides as OctoMap does.
inline double octomapNorm(const Eigen::Vector3f& d) {
  const float squared = d.x() * d.x() + d.y() * d.y() + d.z() * d.z();
  return std::sqrt(static_cast<double>(squared));
}

// OctoMap's cut of a ray longer than max_range: origin + normalized(e − origin) · range.
inline Eigen::Vector3f cutAtRange(const Eigen::Vector3f& origin, const Eigen::Vector3f& e,
                                  double range) {
  Eigen::Vector3f d = e - origin;
  d /= static_cast<float>(octomapNorm(d));
  return origin + d * static_cast<float>(range);
}

}  // namespace

const char* toString(FrameStatus s) {
  switch (s) {
    case FrameStatus::kIntegrated:
      return "integrated";
    case FrameStatus::kEmpty:
      return "empty";
    case FrameStatus::kOutOfOrder:
      return "out_of_order";
    case FrameStatus::kBadCamera:
      return "bad_camera";
    case FrameStatus::kBadStamp:
      return "bad_stamp";
    case FrameStatus::kNoRobotState:
      return "no_robot_state";
  }
  return "?";
}

/// Per-frame working memory, reused across frames of the same slot.
struct Integrator::Scratch {
  std::vector<PointsSoA> part;  // transformed ranges of the input, before joining into `all`
  std::vector<std::vector<std::uint32_t>> part_pixel;
  std::vector<kernels::CropStats> part_stats;
  std::vector<std::size_t> part_offset;
  PointsSoA all, inside, pass, tmp;
  std::vector<std::uint32_t> all_pixel, inside_pixel, pass_pixel;
  std::vector<std::uint8_t> mask;
  std::vector<std::int32_t> kx, ky, kz;
  PointsSoA ray_end;                     // ends of all rays this frame
  std::vector<std::uint32_t> ray_pixel;  // pixel of each ray (organised, exact mode)
  std::vector<std::uint32_t> occ_stamp;  // per workspace cell
  std::vector<std::uint32_t> hit_stamp;  // per workspace cell
  std::uint32_t generation = 0;
  tbb::enumerable_thread_specific<std::vector<std::uint32_t>> local_hits;
  tbb::enumerable_thread_specific<std::vector<VoxelKey>> local_keys;
  std::vector<float> px_depth;          // projective: camera depth of the ray end, -1 = none
  std::vector<std::uint32_t> px_index;  // projective: the pixel's ray end in `all`
  std::vector<float> tile_depth;        // projective: deepest ray end per 4×4 pixel tile
  std::vector<float> coarse_depth;      // projective: deepest ray end per 16×16 pixels
  // Fused voxelisation (downsample at the map resolution, centroid outlier test).
  std::vector<std::uint32_t> slot;          // per workspace cell: index into voxels
  std::vector<std::uint32_t> unique_cells;  // workspace cells of the frame, first-seen order
  std::vector<VoxelKey> voxels;             // unique workspace voxels of the frame
  std::vector<float> sum_x, sum_y, sum_z;
  std::vector<std::uint32_t> count;
  std::vector<float> mean_dist;
  std::vector<std::uint8_t> keep;
  std::vector<std::uint64_t> far_keys;  // open-addressing set of pass voxels off the cube
  std::vector<std::uint32_t> far_stamp;
  std::vector<VoxelKey> pass_voxels;
  std::vector<std::uint32_t> slot_of_point;
  std::vector<std::uint8_t> cell_mark;  // per workspace cell (+ chunk dummies); zero between frames
  std::vector<std::vector<std::uint32_t>> slab_cells;  // uniqueCellsAscending, per cell range
  std::vector<kernels::Capsule> body;  // the robot at this frame's stamp (self-filter)
  std::unique_ptr<kernels::CapsuleScene> body_scene;  // SelfFilterMode::kRayMask
  std::vector<std::uint8_t> body_mask;                // per input point: the robot's
  std::vector<std::uint8_t> flying_mask;              // per input point: a flying pixel
  kernels::VoxelBoxScene boxes;
  std::vector<VoxelKey> box_keys;
  std::vector<kernels::Segment> segments;
  std::vector<std::uint8_t> crossed;
  std::vector<const VoxelBlock*> costed_blocks;  // projective: blocks with costed voxels
  std::vector<std::vector<VoxelKey>> task_free;  // projective: seen-free voxels per task
};

struct Integrator::Impl {
  tbb::task_arena arena;
  std::vector<std::unique_ptr<Scratch>> scratch;       // one per frame slot of a batch
  std::vector<std::unique_ptr<tbb::task_arena>> solo;  // one-thread arena per frame slot
  // Projective backend, per camera and workspace cell: the pixel whose ray last crossed that
  // cell's voxel (kNoPixel when none has), tried before any other on the camera's next frame.
  // A hint only orders the search (any crossing pixel decides); the answer is the same
  // without it. Sized in the serial admission stage; read and written with relaxed atomic
  // accesses, as two frames of one camera in a batch may use it at once.
  std::array<std::vector<std::uint32_t>, 32> pixel_hint;
  explicit Impl(int threads) : arena(threads > 0 ? threads : tbb::task_arena::automatic) {}
  Scratch& slot(std::size_t i) {
    while (scratch.size() <= i) scratch.push_back(std::make_unique<Scratch>());
    return *scratch[i];
  }
};

Integrator::Integrator(const IntegratorConfig& config)
    : config_((config.validate(), config)),
      map_(config.map),
      impl_(std::make_unique<Impl>(config.num_threads)) {
  const auto& crop = config_.preprocess.crop;
  if (crop.radius_m > 0.0f || crop.use_box) {
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(-1e30), hi = Eigen::Vector3d::Constant(1e30);
    if (crop.radius_m > 0.0f) {
      lo = (crop.center_base.array() - crop.radius_m).cast<double>();
      hi = (crop.center_base.array() + crop.radius_m).cast<double>();
    }
    if (crop.use_box) {
      lo = lo.cwiseMax(crop.box_min.cast<double>());
      hi = hi.cwiseMin(crop.box_max.cast<double>());
    }
    const double margin = config_.map.resolution_m;
    map_.setWorkspace(lo.array() - margin, hi.array() + margin);
  }
}

Integrator::~Integrator() = default;

FrameStatus Integrator::check(const kernels::Frame& f, const std::array<double, 32>& last) const {
  if (f.camera_id < 0 || f.camera_id >= config_.max_cameras) return FrameStatus::kBadCamera;
  if (!std::isfinite(f.stamp_s) || !f.T_base_cam.matrix().allFinite()) {
    return FrameStatus::kBadStamp;
  }
  if (!(f.stamp_s > last[f.camera_id])) return FrameStatus::kOutOfOrder;
  if (f.points.empty()) return FrameStatus::kEmpty;
  return FrameStatus::kIntegrated;
}

namespace {

// floor(v) for |v| < 2^31 without a libm call (vectorisable); equals std::floor exactly.
inline std::int32_t fastFloor(double v) {
  const auto i = static_cast<std::int32_t>(v);
  return i - (v < static_cast<double>(i) ? 1 : 0);
}

inline std::uint64_t packKey(const VoxelKey& k) {
  return (static_cast<std::uint64_t>(static_cast<std::uint32_t>(k.x) & 0x1FFFFF) << 42) |
         (static_cast<std::uint64_t>(static_cast<std::uint32_t>(k.y) & 0x1FFFFF) << 21) |
         (static_cast<std::uint64_t>(static_cast<std::uint32_t>(k.z) & 0x1FFFFF));
}

}  // namespace

// The unique cells of lin[0, n) (kNoCell skipped), in ascending order, into s.unique_cells;
// their occ_stamp entries set to gen; returns the count. Two passes, each in many more tasks
// than threads (a thread the system holds back delays only its own small task): first chunks
// of points mark their cells (a relaxed byte store of 1: chunks may mark the same cell, and
// every store writes the same value), then ranges of cells collect their marks in order and
// clear them. The marks are the set of cells whatever the chunking, and ranges joined in order
// are ascending, so the result does not depend on the number of tasks or threads.
// Branch-free marking: a cropped point (kNoCell) marks a byte of its chunk's own (a dummy).
std::size_t uniqueCellsAscending(Integrator::Scratch& s, std::size_t cell_count, std::size_t n,
                                 std::uint32_t gen) {
  constexpr std::size_t kDummyStride = 64;    // one cache line per chunk's dummy byte
  constexpr std::size_t kChunkPoints = 4096;  // points marked per task
  constexpr std::size_t kRangeCells = 8192;   // cells collected per task (a multiple of 64)
  const std::size_t padded = (cell_count + 7) & ~std::size_t{7};
  const std::size_t chunks = std::max<std::size_t>(1, (n + kChunkPoints - 1) / kChunkPoints);
  const std::size_t ranges = std::max<std::size_t>(1, (padded + kRangeCells - 1) / kRangeCells);
  const std::size_t mark_size = padded + (chunks + 1) * kDummyStride;
  if (s.cell_mark.size() < mark_size) s.cell_mark.resize(mark_size, 0);  // zero between frames
  if (s.slab_cells.size() < ranges) s.slab_cells.resize(ranges);
  std::uint8_t* mark = s.cell_mark.data();
  const std::uint32_t* lin = s.slot_of_point.data();
  std::uint32_t* occ = s.occ_stamp.data();
  tbb::parallel_for(std::size_t{0}, chunks, [&](std::size_t q) {
    const std::size_t b = q * kChunkPoints, e = std::min(n, b + kChunkPoints);
    const auto dummy = static_cast<std::uint32_t>(padded + (q + 1) * kDummyStride);
    const auto cells = static_cast<std::uint32_t>(padded);
    for (std::size_t i = b; i < e; ++i) {
      const std::uint32_t c = lin[i];
      __atomic_store_n(mark + (c < cells ? c : dummy), std::uint8_t{1}, __ATOMIC_RELAXED);
    }
  });
  std::memset(mark + padded, 0, (chunks + 1) * kDummyStride);  // the dummies, for the next frame
  tbb::parallel_for(std::size_t{0}, ranges, [&](std::size_t p) {
    const std::size_t b = p * kRangeCells, e = std::min(padded, b + kRangeCells);
    std::vector<std::uint32_t>& out = s.slab_cells[p];
    out.clear();
    for (std::size_t w = b; w < e; w += 8) {
      std::uint64_t word;
      std::memcpy(&word, mark + w, 8);
      if (word == 0) continue;
      std::memset(mark + w, 0, 8);
      while (word) {  // each marked byte holds 1: one bit per cell
        const auto c = static_cast<std::uint32_t>(w + (__builtin_ctzll(word) >> 3));
        word &= word - 1;
        out.push_back(c);
        occ[c] = gen;
      }
    }
  });
  std::size_t nu = 0;
  for (std::size_t p = 0; p < ranges; ++p) {
    std::copy(s.slab_cells[p].begin(), s.slab_cells[p].end(), s.unique_cells.begin() + nu);
    nu += s.slab_cells[p].size();
  }
  return nu;
}

// The 26 neighbours of a voxel: the 6 faces, the 12 edges, the 8 corners.
constexpr std::array<std::array<int, 3>, 26> neighbourOffsets() {
  std::array<std::array<int, 3>, 26> out{};
  int n = 0;
  for (int shell = 1; shell <= 3; ++shell) {
    for (int dz = -1; dz <= 1; ++dz) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          if (dx * dx + dy * dy + dz * dz == shell) out[n++] = {dx, dy, dz};
        }
      }
    }
  }
  return out;
}
constexpr auto kNeighbourOffsets = neighbourOffsets();

// One pass over the frame's base-frame points (s.all): workspace points give unique voxels
// (with their centroids), the others pass-through voxels or rays; then the centroid outlier
// test, the occupied keys and the ray list. See PreprocessConfig for the semantics.
void fusedVoxelize(const IntegratorConfig& cfg, Integrator::Scratch& s, const WorkspaceIndex& ws,
                   const Eigen::Vector3f& origin, std::uint32_t gen, double inv_res, double res,
                   bool build_rays, FrameStats& st, FrameUpdate& u) {
  const auto& pre = cfg.preprocess;
  const bool exact = cfg.ray_mode == RayMode::kExact;
  const bool centroids = pre.downsample;
  const bool crop_sphere = pre.crop.radius_m > 0.0f;
  const float r2 = pre.crop.radius_m * pre.crop.radius_m;
  const Eigen::Vector3f c = pre.crop.center_base;
  const VoxelKey lo = ws.minKey();
  const auto nx = static_cast<std::uint32_t>(ws.nx()), ny = static_cast<std::uint32_t>(ws.ny()),
             nz = static_cast<std::uint32_t>(ws.nz());
  s.voxels.clear();
  s.pass.clear();
  s.inside.clear();
  s.pass_voxels.clear();
  if (s.far_keys.empty()) {
    s.far_keys.assign(1u << 16, 0);
    s.far_stamp.assign(1u << 16, 0);
  }
  std::size_t far_used = 0;
  const std::size_t n = s.all.size();
  const float* X = s.all.x.data();
  const float* Y = s.all.y.data();
  const float* Z = s.all.z.data();

  auto passVoxel = [&](const VoxelKey& k) {
    // Deduplicate pass-through voxels: through the cube's stamps, else an open-addressing set.
    if (ws.contains(k)) {
      auto& stamp = s.hit_stamp[ws.index(k)];
      if (stamp == gen) return;
      stamp = gen;
      s.pass_voxels.push_back(k);
      return;
    }
    if ((far_used + 1) * 2 > s.far_keys.size()) {  // grow: rehash what this frame holds
      std::vector<std::uint64_t> keys(s.far_keys.size() * 2, 0);
      std::vector<std::uint32_t> stamps(keys.size(), 0);
      const std::size_t mask = keys.size() - 1;
      for (std::size_t i = 0; i < s.far_keys.size(); ++i) {
        if (s.far_stamp[i] != gen) continue;
        std::size_t h = (s.far_keys[i] * 0x9E3779B97F4A7C15ull) >> 20 & mask;
        while (stamps[h] == gen) h = (h + 1) & mask;
        keys[h] = s.far_keys[i];
        stamps[h] = gen;
      }
      s.far_keys.swap(keys);
      s.far_stamp.swap(stamps);
    }
    const std::uint64_t key = packKey(k);
    const std::size_t mask = s.far_keys.size() - 1;
    std::size_t h = (key * 0x9E3779B97F4A7C15ull) >> 20 & mask;
    while (s.far_stamp[h] == gen) {
      if (s.far_keys[h] == key) return;
      h = (h + 1) & mask;
    }
    s.far_stamp[h] = gen;
    s.far_keys[h] = key;
    ++far_used;
    s.pass_voxels.push_back(k);
  };

  // Pass 1 (SIMD kernel): the workspace cell of every point, kNoCell when cropped.
  constexpr std::uint32_t kNotInside = kernels::kNoCell;
  s.slot_of_point.resize(n);
  std::uint32_t* lin = s.slot_of_point.data();
  kernels::WorkspaceCellParams wp;
  for (int a = 0; a < 3; ++a) {
    wp.center[a] = c[a];
    wp.box_min[a] = pre.crop.box_min[a];
    wp.box_max[a] = pre.crop.box_max[a];
  }
  wp.radius2 = crop_sphere ? r2 : 0.0f;
  wp.use_box = pre.crop.use_box;
  wp.inv_resolution = inv_res;
  wp.lo[0] = lo.x;
  wp.lo[1] = lo.y;
  wp.lo[2] = lo.z;
  wp.n[0] = nx;
  wp.n[1] = ny;
  wp.n[2] = nz;
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 16384),
                    [&](const tbb::blocked_range<std::size_t>& r) {
                      kernels::workspaceCells(X + r.begin(), Y + r.begin(), Z + r.begin(), r.size(),
                                              wp, lin + r.begin());
                    });

  // Pass 2: the unique voxels, in ascending cell order (uniqueCellsAscending), then with
  // centroids the sums: every point adds to its voxel's slot, in point order (so the sums are
  // those of a point-by-point pass), the points outside the workspace to spare slots, so the
  // per-point step has no branch. The cells are turned into keys in one pass afterwards.
  s.unique_cells.resize(n);
  std::uint32_t* cells = s.unique_cells.data();
  const std::size_t nu = uniqueCellsAscending(s, ws.cellCount(), n, gen);
  if (centroids) {
    // The cropped points rotate over kSpare spare slots: one slot would chain every one of
    // them (most of a raw frame) through a store and the next load of the same address.
    constexpr std::uint32_t kSpare = 16;
    if (s.sum_x.size() < nu + kSpare) {
      s.sum_x.resize(n + kSpare);
      s.sum_y.resize(n + kSpare);
      s.sum_z.resize(n + kSpare);
      s.count.resize(n + kSpare);
    }
    std::uint32_t* slot = s.slot.data();  // cellCount() + 1 entries
    const auto cell_count = static_cast<std::uint32_t>(ws.cellCount());
    for (std::size_t j = 0; j < nu; ++j) slot[cells[j]] = static_cast<std::uint32_t>(j);
    const auto spare0 = static_cast<std::uint32_t>(nu);
    float* sx = s.sum_x.data();
    float* sy = s.sum_y.data();
    float* sz = s.sum_z.data();
    std::uint32_t* sc = s.count.data();
    std::fill(sx, sx + nu + kSpare, 0.0f);
    std::fill(sy, sy + nu + kSpare, 0.0f);
    std::fill(sz, sz + nu + kSpare, 0.0f);
    std::fill(sc, sc + nu + kSpare, 0u);
    auto add = [&](std::size_t i) {
      const std::uint32_t cell = lin[i];
      const std::uint32_t spare = spare0 + (static_cast<std::uint32_t>(i) & (kSpare - 1));
      const std::uint32_t in_slot = slot[std::min(cell, cell_count)];  // loaded either way
      const std::uint32_t j = cell < cell_count ? in_slot : spare;
      sx[j] += X[i];
      sy[j] += Y[i];
      sz[j] += Z[i];
      sc[j] += 1;
    };
    // Runs of eight cropped points (kNoCell is all ones, a cell never is) are skipped whole:
    // the background of a raw frame comes in long runs, so the test is well predicted.
    std::size_t i = 0;
    for (; i + 8 <= n; i += 8) {
      const std::uint32_t* l = lin + i;
      if ((l[0] & l[1] & l[2] & l[3] & l[4] & l[5] & l[6] & l[7]) == kernels::kNoCell) continue;
      for (std::size_t q = 0; q < 8; ++q) add(i + q);
    }
    for (; i < n; ++i) add(i);
  }
  // Exact mode without downsampling casts a ray to every workspace point.
  const bool point_rays = exact && !centroids && build_rays;
  if (point_rays) {
    for (std::size_t i = 0; i < n; ++i) {
      if (lin[i] != kNotInside) s.inside.push_back(X[i], Y[i], Z[i]);
    }
  }
  // The points outside the workspace: counted, and turned into pass-through rays when they
  // clear space (one per point in exact mode, else one per voxel).
  const bool pass_rays = pre.cropped_points_clear_space && build_rays;
  VoxelKey last_pass{INT32_MIN, INT32_MIN, INT32_MIN};
  std::size_t cropped = 0;
  if (!pass_rays) {
    std::uint32_t count = 0;  // 32 bits: the reduction vectorises (n < 2^32 points)
    for (std::size_t i = 0; i < n; ++i) count += lin[i] == kNotInside ? 1u : 0u;
    cropped = count;
  }
  for (std::size_t i = 0; i < n && pass_rays; ++i) {
    if (lin[i] != kNotInside) continue;
    ++cropped;
    if (exact) {
      s.pass.push_back(X[i], Y[i], Z[i]);
      continue;
    }
    const VoxelKey k{fastFloor(inv_res * static_cast<double>(X[i])),
                     fastFloor(inv_res * static_cast<double>(Y[i])),
                     fastFloor(inv_res * static_cast<double>(Z[i]))};
    if (k == last_pass) continue;
    last_pass = k;
    passVoxel(k);
  }
  st.cropped += cropped;
  s.voxels.resize(nu);
  for (std::size_t j = 0; j < nu; ++j) s.voxels[j] = ws.key(cells[j]);

  // Outlier test on the leaf centroids (the fast mode of PreprocessConfig): PCL's statistic,
  // the mean distance to the k nearest centroids and the threshold mean + m·σ, with the
  // neighbours taken from the 26 surrounding voxels; when fewer than k are there, the missing
  // ones count at 2·res. One centroid per voxel makes this a fixed, small search.
  const std::size_t nv = s.voxels.size();
  s.keep.assign(nv, 1);
  if (centroids && pre.outlier_stage == OutlierStage::kAfterDownsample && nv > 0) {
    for (std::size_t j = 0; j < nv; ++j) {
      const float inv = 1.0f / static_cast<float>(s.count[j]);
      s.sum_x[j] *= inv;
      s.sum_y[j] *= inv;
      s.sum_z[j] *= inv;
    }
    const int k_nn = pre.outliers.mean_k;
    const float cap = static_cast<float>(2.0 * res);
    s.mean_dist.assign(nv, 0.0f);
    float d2[26];
    const std::ptrdiff_t sx = 1, sy = ws.nx(), sz = static_cast<std::ptrdiff_t>(ws.nx()) * ws.ny();
    for (std::size_t j = 0; j < nv; ++j) {
      const VoxelKey v = s.voxels[j];
      const float px = s.sum_x[j], py = s.sum_y[j], pz = s.sum_z[j];
      int found = 0;
      const bool interior = v.x > lo.x && v.y > lo.y && v.z > lo.z && v.x + 1 < lo.x + ws.nx() &&
                            v.y + 1 < lo.y + ws.ny() && v.z + 1 < lo.z + ws.nz();
      const auto centre = static_cast<std::ptrdiff_t>(ws.index(v));
      // Faces, then edges, then corners: roughly nearest first, so that the insertion sort
      // below mostly passes over the later ones (the k smallest do not depend on the order).
      for (const auto& d : kNeighbourOffsets) {
        std::size_t idx;
        if (interior) {
          idx = static_cast<std::size_t>(centre + d[0] * sx + d[1] * sy + d[2] * sz);
        } else {
          const VoxelKey q{v.x + d[0], v.y + d[1], v.z + d[2]};
          if (!ws.contains(q)) continue;
          idx = ws.index(q);
        }
        if (s.occ_stamp[idx] != gen) continue;
        const std::uint32_t m = s.slot[idx];
        const float ex = s.sum_x[m] - px, ey = s.sum_y[m] - py, ez = s.sum_z[m] - pz;
        d2[found++] = ex * ex + ey * ey + ez * ez;
      }
      const int take = std::min(found, k_nn);
      // Insertion sort: at most 26 values, and only the smallest `take` matter.
      for (int a = 1; a < found; ++a) {
        const float v2 = d2[a];
        int b = std::min(a, take);
        if (b == take && !(v2 < d2[take - 1])) continue;
        if (b == take) --b;
        while (b > 0 && d2[b - 1] > v2) {
          d2[b] = d2[b - 1];
          --b;
        }
        d2[b] = v2;
      }
      double sum = 0.0;
      for (int q = 0; q < take; ++q) sum += std::min(std::sqrt(d2[q]), cap);
      sum += static_cast<double>(k_nn - take) * cap;
      s.mean_dist[j] = static_cast<float>(sum / k_nn);
    }
    double sum = 0.0, sq = 0.0;
    for (const float d : s.mean_dist) {
      sum += d;
      sq += double(d) * d;
    }
    const double mean = sum / nv;
    const double var = nv > 1 ? (sq - sum * sum / nv) / (nv - 1) : 0.0;
    const double threshold = mean + pre.outliers.stddev_mul * std::sqrt(std::max(0.0, var));
    for (std::size_t j = 0; j < nv; ++j) {
      if (s.mean_dist[j] > threshold) {
        s.keep[j] = 0;
        ++st.outliers;
        s.occ_stamp[ws.index(s.voxels[j])] = 0;  // not occupied after all
      }
    }
  } else if (centroids) {
    for (std::size_t j = 0; j < nv; ++j) {
      const float inv = 1.0f / static_cast<float>(s.count[j]);
      s.sum_x[j] *= inv;
      s.sum_y[j] *= inv;
      s.sum_z[j] *= inv;
    }
  }

  // Occupied keys and rays.
  u.occupied.reserve(nv);
  for (std::size_t j = 0; j < nv; ++j) {
    if (!s.keep[j]) continue;
    u.occupied.push_back(s.voxels[j]);
    if (!build_rays) continue;
    if (exact && !centroids) continue;  // one ray per point below
    if (exact) {
      s.ray_end.push_back(s.sum_x[j], s.sum_y[j], s.sum_z[j]);
    } else {
      const Eigen::Vector3f e = kernels::keyToPoint(s.voxels[j], res).cast<float>();
      s.ray_end.push_back(e.x(), e.y(), e.z());
    }
  }
  if (!build_rays) return;
  if (exact && !centroids) {
    s.ray_end.x.insert(s.ray_end.x.end(), s.inside.x.begin(), s.inside.x.end());
    s.ray_end.y.insert(s.ray_end.y.end(), s.inside.y.begin(), s.inside.y.end());
    s.ray_end.z.insert(s.ray_end.z.end(), s.inside.z.begin(), s.inside.z.end());
  }
  // Pass-through rays only matter where costed voxels can be: they are cut where they leave
  // the crop sphere (grown by 2 voxels, beyond which no voxel is ever costed), and dropped
  // when they miss it.
  const float clip_r = crop_sphere ? pre.crop.radius_m + static_cast<float>(2.0 * res) : 0.0f;
  auto addPassRay = [&](const Eigen::Vector3f& e) {
    if (!crop_sphere) {
      s.ray_end.push_back(e.x(), e.y(), e.z());
      return;
    }
    const Eigen::Vector3f d = e - origin;
    const Eigen::Vector3f m = origin - c;
    const float a2 = d.squaredNorm();
    if (!(a2 > 0.0f)) return;
    const float b = m.dot(d);
    const float disc = b * b - a2 * (m.squaredNorm() - clip_r * clip_r);
    if (disc <= 0.0f) return;  // the ray misses the sphere
    const float t_out = (-b + std::sqrt(disc)) / a2;
    if (t_out <= 0.0f) return;  // the sphere lies behind the camera
    const Eigen::Vector3f end = t_out < 1.0f ? Eigen::Vector3f(origin + d * t_out) : e;
    s.ray_end.push_back(end.x(), end.y(), end.z());
  };
  if (exact) {
    for (std::size_t i = 0; i < s.pass.size(); ++i) addPassRay(s.pass.point(i));
  } else {
    for (const auto& k : s.pass_voxels) addPassRay(kernels::keyToPoint(k, res).cast<float>());
  }
}

FrameStats Integrator::prepare(const kernels::Frame& f, Scratch& s, FrameUpdate& u) const {
  FrameStats st;
  st.camera_id = f.camera_id;
  st.stamp_s = f.stamp_s;
  st.points_in = f.points.size();
  u.camera_id = f.camera_id;
  u.stamp_s = f.stamp_s;
  u.occupied.clear();
  u.observed_free.clear();
  const auto t0 = Clock::now();
  const auto& pre = config_.preprocess;
  const WorkspaceIndex& ws = map_.workspace();
  const Eigen::Isometry3f T = f.T_base_cam.cast<float>();
  const Eigen::Vector3f origin = T.translation();

  // Choose the backend now. Projective needs an organised frame with intrinsics; it casts
  // one ray per valid pixel whatever the ray mode (see FreeSpaceBackend::kProjective).
  const bool per_pixel =
      f.organised && f.camera.fx > 0.0 && f.camera.width > 0 &&
      static_cast<std::size_t>(f.camera.width) * f.camera.height == f.points.size() && ws.valid();
  FreeSpaceBackend backend = config_.backend;
  if (backend == FreeSpaceBackend::kAuto) {
    backend = per_pixel ? FreeSpaceBackend::kProjective
                        : (ws.valid() ? FreeSpaceBackend::kEmbree : FreeSpaceBackend::kDda);
  }
  if (backend == FreeSpaceBackend::kProjective && !per_pixel) backend = FreeSpaceBackend::kDda;
  if (backend == FreeSpaceBackend::kEmbree && !ws.valid()) backend = FreeSpaceBackend::kDda;
  st.backend = backend;
  const bool track_pixels = backend == FreeSpaceBackend::kProjective;

  // 1. Transform and range-check every point (no crop yet).
  kernels::CropParams range_only = pre.crop;
  range_only.radius_m = 0.0f;
  range_only.use_box = false;
  // The exact self-filter marks the input points whose ray meets the body; the transform
  // then keeps each point's input index so the marks can be applied.
  const bool ray_mask = !s.body.empty() && config_.self_filter == SelfFilterMode::kRayMask;
  if (ray_mask) {
    if (!s.body_scene) s.body_scene = std::make_unique<kernels::CapsuleScene>();
    s.body_scene->build(s.body);
    s.body_scene->maskHitPoints(f.points, f.T_base_cam, config_.self_filter_tolerance_m,
                                s.body_mask);
  }
  // Flying pixels of organised time-of-flight (or unknown) frames: marked per input point,
  // then dropped by the transform below.
  const bool mixes_depths = f.camera.sensor == kernels::DepthSensor::kTimeOfFlight ||
                            f.camera.sensor == kernels::DepthSensor::kUnknown;
  const bool flying = pre.flying_pixel_filter &&
                      (mixes_depths || pre.flying_pixel_filter_all_sensors) && f.organised &&
                      f.camera.width > 0 &&
                      static_cast<std::size_t>(f.camera.width) * f.camera.height == f.points.size();
  std::size_t flying_marked = 0;
  if (flying) {
    // Over bands of rows on the threads; every entry of the mask is written by one band.
    s.flying_mask.assign(f.points.size(), 0);
    std::atomic<std::size_t> marked{0};
    constexpr int kBandRows = 32;
    const int H = f.camera.height;
    tbb::parallel_for(0, (H + kBandRows - 1) / kBandRows, [&](int band) {
      marked += kernels::markFlyingPixelRows(
          f.points, f.camera.width, H, band * kBandRows, std::min(H, (band + 1) * kBandRows),
          pre.flying_pixel_min_jump_m, pre.flying_pixel_relative_jump, s.flying_mask.data());
    });
    flying_marked = marked.load();
  }
  // The transform drops the marked pixels as it goes (its drop mask).
  const std::uint8_t* drop = flying_marked > 0 ? s.flying_mask.data() : nullptr;
  const bool keep_index = track_pixels || ray_mask;
  constexpr std::size_t kRange = 32768;
  if (tbb::this_task_arena::max_concurrency() == 1 || f.points.size() <= kRange) {
    s.all.clear();
    s.all_pixel.clear();
    const kernels::CropStats cs = kernels::transformCrop(f.points, T, range_only, s.all,
                                                         keep_index ? &s.all_pixel : nullptr, drop);
    st.non_finite = cs.non_finite;
    st.out_of_range = cs.out_of_range;
    st.flying_pixels = cs.masked;
  } else {
    // In ranges over the threads, each into its own buffer, then joined in input order
    // (`all` is resized, not cleared, so that only its growth is zero-filled).
    const std::size_t n_in = f.points.size();
    const std::size_t parts = (n_in + kRange - 1) / kRange;
    if (s.part.size() < parts) {
      s.part.resize(parts);
      s.part_pixel.resize(parts);
    }
    s.part_stats.assign(parts, {});
    tbb::parallel_for(std::size_t{0}, parts, [&](std::size_t q) {
      s.part[q].clear();
      s.part_pixel[q].clear();
      s.part_stats[q] =
          kernels::transformCropRange(f.points, q * kRange, (q + 1) * kRange, T, range_only,
                                      s.part[q], keep_index ? &s.part_pixel[q] : nullptr, drop);
    });
    std::vector<std::size_t>& offset = s.part_offset;
    offset.assign(parts + 1, 0);
    for (std::size_t q = 0; q < parts; ++q) {
      offset[q + 1] = offset[q] + s.part[q].size();
      st.non_finite += s.part_stats[q].non_finite;
      st.out_of_range += s.part_stats[q].out_of_range;
      st.flying_pixels += s.part_stats[q].masked;
    }
    s.all.resize(offset[parts]);
    if (keep_index) s.all_pixel.resize(offset[parts]);
    tbb::parallel_for(std::size_t{0}, parts, [&](std::size_t q) {
      const PointsSoA& from = s.part[q];
      std::copy(from.x.begin(), from.x.end(), s.all.x.begin() + offset[q]);
      std::copy(from.y.begin(), from.y.end(), s.all.y.begin() + offset[q]);
      std::copy(from.z.begin(), from.z.end(), s.all.z.begin() + offset[q]);
      if (keep_index) {
        std::copy(s.part_pixel[q].begin(), s.part_pixel[q].end(), s.all_pixel.begin() + offset[q]);
      }
    });
  }

  // Robot self-filter (paper III-E): the body's own points go before anything else.
  if (ray_mask) {
    std::size_t kept = 0;
    for (std::size_t i = 0; i < s.all.size(); ++i) {
      const std::uint32_t in = s.all_pixel[i];
      if (s.body_mask[in]) continue;
      s.all.x[kept] = s.all.x[i];
      s.all.y[kept] = s.all.y[i];
      s.all.z[kept] = s.all.z[i];
      s.all_pixel[kept] = s.all_pixel[i];
      ++kept;
    }
    st.self_filtered = s.all.size() - kept;
    s.all.resize(kept);
    s.all_pixel.resize(track_pixels ? kept : 0);
  }
  if (!ray_mask && !s.body.empty()) {
    st.self_filtered = kernels::removePointsInCapsules(s.all, s.body.data(), s.body.size(),
                                                       track_pixels ? &s.all_pixel : nullptr);
  }

  const double res = config_.map.resolution_m;
  const double inv_res = 1.0 / res;
  const double max_range = config_.max_range_m;
  if (ws.valid() && s.occ_stamp.size() != ws.cellCount()) {
    s.occ_stamp.assign(ws.cellCount(), 0);
    s.hit_stamp.assign(ws.cellCount(), 0);
    s.slot.assign(ws.cellCount() + 1, 0);
    s.generation = 0;
  }
  s.generation += 2;       // gen for endpoints, gen + 1 for ray hits
  if (s.generation < 2) {  // wrapped: clear the stamps once every 2^31 frames
    std::fill(s.occ_stamp.begin(), s.occ_stamp.end(), 0);
    std::fill(s.hit_stamp.begin(), s.hit_stamp.end(), 0);
    s.generation = 2;
  }
  const std::uint32_t gen = s.generation;
  s.ray_end.clear();
  s.ray_pixel.clear();

  // The fused path: one pass classifies, keys and deduplicates (and, when downsampling at the
  // map resolution, accumulates leaf centroids) through the workspace's direct-mapped cells.
  const bool fused =
      ws.valid() && max_range < 0.0 && pre.outlier_stage != OutlierStage::kBeforeDownsample &&
      (!pre.downsample || std::abs(pre.downsample_leaf_m - config_.map.resolution_m) < 1e-9);
  if (fused) {
    fusedVoxelize(config_, s, ws, origin, gen, inv_res, res, !track_pixels, st, u);
  } else {
    // 2. Split into workspace points (endpoints) and pass-through points (free space only).
    s.inside.clear();
    s.pass.clear();
    s.inside_pixel.clear();
    s.pass_pixel.clear();
    const bool crop_sphere = pre.crop.radius_m > 0.0f;
    const float r2 = pre.crop.radius_m * pre.crop.radius_m;
    const Eigen::Vector3f c = pre.crop.center_base;
    for (std::size_t i = 0; i < s.all.size(); ++i) {
      const float x = s.all.x[i], y = s.all.y[i], z = s.all.z[i];
      bool in = true;
      if (crop_sphere) {
        const float dx = x - c.x(), dy = y - c.y(), dz = z - c.z();
        in = dx * dx + dy * dy + dz * dz <= r2;
      }
      if (in && pre.crop.use_box) {
        in = x >= pre.crop.box_min.x() && x <= pre.crop.box_max.x() && y >= pre.crop.box_min.y() &&
             y <= pre.crop.box_max.y() && z >= pre.crop.box_min.z() && z <= pre.crop.box_max.z();
      }
      if (in) {
        s.inside.push_back(x, y, z);
        if (track_pixels) s.inside_pixel.push_back(s.all_pixel[i]);
      } else {
        ++st.cropped;
        if (pre.cropped_points_clear_space) {
          s.pass.push_back(x, y, z);
          if (track_pixels) s.pass_pixel.push_back(s.all_pixel[i]);
        }
      }
    }

    // 3. Outlier removal and downsampling of the workspace points (paper III-D).
    if (pre.outlier_stage == OutlierStage::kBeforeDownsample) {
      st.outliers = kernels::statisticalOutlierMask(s.inside, pre.outliers, s.mask);
      kernels::applyMask(s.inside, s.mask, s.tmp);
      if (track_pixels) {
        std::size_t k = 0;
        for (std::size_t i = 0; i < s.mask.size(); ++i) {
          if (s.mask[i]) s.inside_pixel[k++] = s.inside_pixel[i];
        }
        s.inside_pixel.resize(k);
      }
      std::swap(s.inside, s.tmp);
    }
    if (pre.downsample) {
      kernels::voxelDownsample(s.inside, {pre.downsample_leaf_m, 0}, s.tmp);
      std::swap(s.inside, s.tmp);
    }
    if (pre.outlier_stage == OutlierStage::kAfterDownsample) {
      st.outliers = kernels::statisticalOutlierMask(s.inside, pre.outliers, s.mask);
      kernels::applyMask(s.inside, s.mask, s.tmp);
      std::swap(s.inside, s.tmp);
    }

    // 4. Ray ends and occupied keys. Discretized mode casts to unique voxel centres.

    auto addRay = [&](const Eigen::Vector3f& e, bool endpoint, std::uint32_t pixel) {
      Eigen::Vector3f end = e;
      if (max_range >= 0.0 && octomapNorm(e - origin) > max_range) {
        // OctoMap maxrange: cut the ray, no endpoint.
        end = cutAtRange(origin, e, max_range);
        endpoint = false;
      }
      s.ray_end.push_back(end.x(), end.y(), end.z());
      if (track_pixels) s.ray_pixel.push_back(pixel);
      if (!endpoint) return;
      const VoxelKey k = kernels::pointToKey(end.cast<double>(), inv_res);
      if (ws.valid()) {
        if (!ws.contains(k)) return;  // numerically on the crop boundary
        auto& stamp = s.occ_stamp[ws.index(k)];
        if (stamp == gen) return;
        stamp = gen;
      }
      u.occupied.push_back(k);
    };

    auto uniqueKeys = [&](const PointsSoA& pts, std::vector<VoxelKey>& keys) {
      kernels::computeKeys(pts, inv_res, s.kx, s.ky, s.kz);
      keys.clear();
      keys.reserve(pts.size());
      for (std::size_t i = 0; i < pts.size(); ++i) keys.push_back({s.kx[i], s.ky[i], s.kz[i]});
      std::sort(keys.begin(), keys.end());
      keys.erase(std::unique(keys.begin(), keys.end()), keys.end());
    };

    if (config_.ray_mode == RayMode::kExact) {
      for (std::size_t i = 0; i < s.inside.size(); ++i) {
        addRay(s.inside.point(i), true, track_pixels ? s.inside_pixel[i] : kNoPixel);
      }
      for (std::size_t i = 0; i < s.pass.size(); ++i) {
        addRay(s.pass.point(i), false, track_pixels ? s.pass_pixel[i] : kNoPixel);
      }
    } else {
      std::vector<VoxelKey>& keys = s.local_keys.local();
      // Endpoint voxels: deduplicated through the workspace stamps when there is one.
      if (ws.valid()) {
        kernels::computeKeys(s.inside, inv_res, s.kx, s.ky, s.kz);
        keys.clear();
        for (std::size_t i = 0; i < s.inside.size(); ++i) {
          const VoxelKey k{s.kx[i], s.ky[i], s.kz[i]};
          if (!ws.contains(k)) continue;
          auto& stamp = s.hit_stamp[ws.index(k)];
          if (stamp == gen) continue;
          stamp = gen;
          keys.push_back(k);
        }
      } else {
        uniqueKeys(s.inside, keys);
      }
      for (const auto& k : keys) {
        addRay(kernels::keyToPoint(k, res).cast<float>(), true, kNoPixel);
      }
      uniqueKeys(s.pass, keys);
      for (const auto& k : keys) addRay(kernels::keyToPoint(k, res).cast<float>(), false, kNoPixel);
      // hit_stamp was used for endpoint dedup above; ray hits use gen + 1.
    }
  }
  const std::uint32_t hit_gen = gen + 1;
  st.endpoints = u.occupied.size();
  st.occupied_voxels = u.occupied.size();
  st.rays = track_pixels ? s.all.size() : s.ray_end.size();
  st.preprocess_ms = msSince(t0);

  // 5. Free space: which costed voxels did a ray cross?
  const auto t1 = Clock::now();
  const kernels::Grid grid(res);
  auto isOccupiedThisFrame = [&](const VoxelKey& k) {
    if (ws.valid()) return ws.contains(k) && s.occ_stamp[ws.index(k)] == gen;
    return std::binary_search(u.occupied.begin(), u.occupied.end(), k);
  };
  if (!ws.valid()) {
    std::sort(u.occupied.begin(), u.occupied.end());
    u.occupied.erase(std::unique(u.occupied.begin(), u.occupied.end()), u.occupied.end());
    st.occupied_voxels = u.occupied.size();
  }

  if (map_.costedCount() > 0 && st.rays > 0) {
    if (backend == FreeSpaceBackend::kDda) {
      if (ws.valid()) {
        for (auto& v : s.local_hits) v.clear();
        const std::uint8_t* costed = ws.costedFlags();
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, st.rays, 512),
                          [&](const tbb::blocked_range<std::size_t>& r) {
                            auto& hits = s.local_hits.local();
                            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                              kernels::forEachRayKeyFast(
                                  origin, s.ray_end.point(i), grid, [&](const VoxelKey& k) {
                                    if (!ws.contains(k)) return;
                                    const std::size_t idx = ws.index(k);
                                    if (costed[idx])
                                      hits.push_back(static_cast<std::uint32_t>(idx));
                                  });
                            }
                          });
        for (auto& hits : s.local_hits) {
          for (const std::uint32_t idx : hits) {
            if (s.hit_stamp[idx] == hit_gen || s.occ_stamp[idx] == gen) continue;
            s.hit_stamp[idx] = hit_gen;
            u.observed_free.push_back(ws.key(idx));
          }
        }
      } else {
        for (auto& v : s.local_keys) v.clear();
        tbb::parallel_for(tbb::blocked_range<std::size_t>(0, st.rays, 512),
                          [&](const tbb::blocked_range<std::size_t>& r) {
                            auto& hits = s.local_keys.local();
                            for (std::size_t i = r.begin(); i != r.end(); ++i) {
                              kernels::forEachRayKeyFast(origin, s.ray_end.point(i), grid,
                                                         [&](const VoxelKey& k) {
                                                           if (map_.cost(k) > 0.0f)
                                                             hits.push_back(k);
                                                         });
                            }
                          });
        for (auto& hits : s.local_keys) {
          u.observed_free.insert(u.observed_free.end(), hits.begin(), hits.end());
        }
        std::sort(u.observed_free.begin(), u.observed_free.end());
        u.observed_free.erase(std::unique(u.observed_free.begin(), u.observed_free.end()),
                              u.observed_free.end());
        u.observed_free.erase(
            std::remove_if(u.observed_free.begin(), u.observed_free.end(), isOccupiedThisFrame),
            u.observed_free.end());
      }
    } else if (backend == FreeSpaceBackend::kEmbree) {
      s.box_keys.clear();
      map_.forEachCosted([&](const VoxelKey& k, float) {
        if (!isOccupiedThisFrame(k)) s.box_keys.push_back(k);
      });
      s.boxes.build(s.box_keys, res);
      // The DDA never reports a ray's own end voxel: stop each segment where it enters it.
      s.segments.resize(st.rays);
      const float fres = static_cast<float>(res);
      for (std::size_t i = 0; i < st.rays; ++i) {
        const Eigen::Vector3f e = s.ray_end.point(i);
        const VoxelKey ek = kernels::pointToKey(e.cast<double>(), inv_res);
        const Eigen::Vector3f lo(static_cast<float>(ek.x * res), static_cast<float>(ek.y * res),
                                 static_cast<float>(ek.z * res));
        s.segments[i] = {origin,
                         origin + (e - origin) * segmentEntry(origin, e, lo, lo.array() + fres)};
      }
      s.crossed.assign(s.box_keys.size(), 0);
      s.boxes.markCrossed(s.segments, s.crossed);
      for (std::size_t i = 0; i < s.box_keys.size(); ++i) {
        if (s.crossed[i]) u.observed_free.push_back(s.box_keys[i]);
      }
    } else {  // projective
      const std::size_t npx = static_cast<std::size_t>(f.camera.width) * f.camera.height;
      // One ray per valid pixel: to its point; cut at max_range; a pixel outside the crop
      // only when cropped points clear space. Pixels index into s.all; depth -1 = no ray.
      // Then the deepest ray end per 4×4 tile of pixels, and per 16×16 pixels (4×4 tiles, a
      // coarse tile), so that a box whose rays all end before it is rejected with a few tests
      // however large its footprint. All in bands of 16 pixel rows over the threads: a band
      // fills its pixels with -1, writes its points' depths (s.all is in pixel order, so the
      // band's points are one stretch of it) and takes its tiles' and its coarse row's
      // maxima while its pixels are still in the core's cache.
      constexpr int kTileShift = 2;
      constexpr int kCoarseShift = 2;  // log2 of tiles per coarse tile edge
      static_assert(kTileShift == 2 && kCoarseShift == 2,
                    "tileMaxima, tileRaysCrossingBox and blockAtLeast work on 4x4 pixels and "
                    "4x4 tiles");
      constexpr int kBandRows = 1 << (kTileShift + kCoarseShift);
      const int W = f.camera.width, H = f.camera.height;
      const int tiles_w = (W + (1 << kTileShift) - 1) >> kTileShift;
      const int tiles_h = (H + (1 << kTileShift) - 1) >> kTileShift;
      const int coarse_w = (tiles_w + (1 << kCoarseShift) - 1) >> kCoarseShift;
      const int coarse_h = (tiles_h + (1 << kCoarseShift) - 1) >> kCoarseShift;
      s.px_depth.resize(npx);
      s.px_index.resize(npx);
      s.tile_depth.resize(static_cast<std::size_t>(tiles_w) * tiles_h);
      s.coarse_depth.resize(static_cast<std::size_t>(coarse_w) * coarse_h);
      // The fused pass already knows which points the crop dropped (kNoCell).
      const bool have_cells = fused && s.slot_of_point.size() == s.all.size();
      const bool crop_sphere = pre.crop.radius_m > 0.0f;
      const float r2 = pre.crop.radius_m * pre.crop.radius_m;
      const float* cam_z = f.points.z.data();
      // Points map to distinct pixels, so bands write disjoint entries.
      std::atomic<std::size_t> pixel_rays{0};
      auto fillPixels = [&](std::size_t begin, std::size_t end) {
        std::size_t rays_here = 0;
        if (max_range < 0.0 && (pre.cropped_points_clear_space || have_cells)) {
          // The common case without per-point geometry: the same entries as the general
          // loop below, in a loop with no invariant tests.
          const std::uint32_t* pixel = s.all_pixel.data();
          const std::uint32_t* cell = s.slot_of_point.data();
          std::uint32_t* index = s.px_index.data();
          float* px_depth = s.px_depth.data();
          const bool all_pixels = pre.cropped_points_clear_space;
          for (std::size_t i = begin; i != end; ++i) {
            if (!all_pixels && cell[i] == kernels::kNoCell) continue;
            const std::uint32_t p = pixel[i];
            index[p] = static_cast<std::uint32_t>(i);
            px_depth[p] = cam_z[p];
            ++rays_here;
          }
          return rays_here;
        }
        for (std::size_t i = begin; i != end; ++i) {
          const std::uint32_t p = s.all_pixel[i];
          if (!pre.cropped_points_clear_space) {
            bool in;
            if (have_cells) {
              in = s.slot_of_point[i] != kernels::kNoCell;
            } else {
              const Eigen::Vector3f e = s.all.point(i);
              in = !crop_sphere || (e - pre.crop.center_base).squaredNorm() <= r2;
              if (in && pre.crop.use_box) {
                in = (e.array() >= pre.crop.box_min.array()).all() &&
                     (e.array() <= pre.crop.box_max.array()).all();
              }
            }
            if (!in) continue;
          }
          // The camera-frame z of the point is the depth of the ray's end.
          float depth = cam_z[p];
          if (max_range >= 0.0) {
            const Eigen::Vector3f e = s.all.point(i);
            const double len = octomapNorm(e - origin);
            if (len > max_range) {
              const Eigen::Vector3f cut = cutAtRange(origin, e, max_range);
              s.all.x[i] = cut.x();
              s.all.y[i] = cut.y();
              s.all.z[i] = cut.z();
              depth = static_cast<float>(depth * (max_range / len));
            }
          }
          s.px_index[p] = static_cast<std::uint32_t>(i);
          s.px_depth[p] = depth;
          ++rays_here;
        }
        return rays_here;
      };
      tbb::parallel_for(0, coarse_h, [&](int band) {
        const int v0 = band * kBandRows, v1 = std::min(H, v0 + kBandRows);
        const std::size_t p0 = static_cast<std::size_t>(v0) * W;
        const std::size_t p1 = static_cast<std::size_t>(v1) * W;
        kernels::fillFloats(s.px_depth.data() + p0, p1 - p0, -1.0f);
        const auto first = std::lower_bound(s.all_pixel.begin(), s.all_pixel.end(), p0);
        const auto last = std::lower_bound(first, s.all_pixel.end(), p1);
        pixel_rays += fillPixels(static_cast<std::size_t>(first - s.all_pixel.begin()),
                                 static_cast<std::size_t>(last - s.all_pixel.begin()));
        // The band's tile maxima and its coarse row (kernels/tile_rays.hpp).
        kernels::tileMaxima(s.px_depth.data(), W, H, band << kCoarseShift,
                            std::min(tiles_h, (band + 1) << kCoarseShift), s.tile_depth.data(),
                            s.coarse_depth.data() + static_cast<std::size_t>(band) * coarse_w);
      });
      st.rays = pixel_rays.load();
      const Eigen::Isometry3f T_cam_base = T.inverse();
      const float fx = static_cast<float>(f.camera.fx), fy = static_cast<float>(f.camera.fy);
      const float cx = static_cast<float>(f.camera.cx), cy = static_cast<float>(f.camera.cy);
      const float fres = static_cast<float>(res);
      const Eigen::Vector3f edge_x = T_cam_base.linear().col(0) * fres;
      const Eigen::Vector3f edge_y = T_cam_base.linear().col(1) * fres;
      const Eigen::Vector3f edge_z = T_cam_base.linear().col(2) * fres;
      // The footprint scan tests whole 4×4 tiles at once with AVX-512 (kernels/tile_rays.hpp);
      // elsewhere pixel by pixel, stopping at the first crossing.
      const bool tile_simd = kernels::simdLevel() >= kernels::SimdLevel::kAvx512;
      const kernels::ImageRays image_rays{s.px_depth.data(), s.px_index.data(), s.all.x.data(),
                                          s.all.y.data(),    s.all.z.data(),    W};
      // The camera's pixel hints.
      std::vector<std::uint32_t>& hints = impl_->pixel_hint[f.camera_id];
      std::uint32_t* hint = ws.valid() && hints.size() == ws.cellCount() ? hints.data() : nullptr;
      // Whether a ray crosses the box of costed voxel k (not occupied this frame; its lower
      // corner lo), given that the ray of pixel h (its hint, below) does not, or h >= npx;
      // hint_slot is k's hint.
      auto boxSeenFreeBesidesHint = [&](const VoxelKey& k, const Eigen::Vector3f& lo,
                                        std::uint32_t* hint_slot, std::uint32_t h) {
        const Eigen::Vector3f hi = lo + Eigen::Vector3f::Constant(fres);
        // The corners in the camera frame: the lower corner transformed, plus the box's edges
        // (rotated once per frame). Rounding moves them by far less than the footprint's
        // two-pixel margin and the millimetre depth slack below.
        const Eigen::Vector3f q0 = T_cam_base * lo;
        float qx[8], qy[8], qz[8];
        for (int corner = 0; corner < 8; ++corner) {
          const Eigen::Vector3f q = q0 + ((corner & 1) ? edge_x : Eigen::Vector3f::Zero()) +
                                    ((corner & 2) ? edge_y : Eigen::Vector3f::Zero()) +
                                    ((corner & 4) ? edge_z : Eigen::Vector3f::Zero());
          qx[corner] = q.x();
          qy[corner] = q.y();
          qz[corner] = q.z();
        }
        float zmin = qz[0];
        bool behind = false, all_behind = true;
        for (int corner = 0; corner < 8; ++corner) {
          zmin = std::min(zmin, qz[corner]);
          const bool b = qz[corner] <= 1e-4f;
          behind = behind || b;
          all_behind = all_behind && b;
        }
        if (all_behind) return false;
        // The depths come from the camera frame and the box from the base frame: a
        // millimetre of slack keeps rounding from dropping a ray that grazes the box.
        const float zcut = zmin - 1e-3f;
        // A ray that ends before the box's nearest depth cannot cross it: whole tiles
        // are skipped on their deepest ray, then pixels on their own depth.
        // Whether the ray of pixel p crosses the box (and does not end in it).
        // Whether the ray of pixel p ends outside the box (for a ray known to cross it).
        auto endsOutside = [&](std::size_t p) {
          const std::uint32_t ray = s.px_index[p];
          const Eigen::Vector3d e(s.all.x[ray], s.all.y[ray], s.all.z[ray]);
          return !kernels::pointInVoxel(e, k, inv_res);
        };
        auto crosses = [&](std::size_t p) {
          if (!(s.px_depth[p] >= zcut)) return false;
          const std::uint32_t ray = s.px_index[p];
          const Eigen::Vector3f e(s.all.x[ray], s.all.y[ray], s.all.z[ray]);
          return segmentCrossesBox(origin, e, lo, hi) && endsOutside(p);
        };
        // After the hint (the pixel that crossed this voxel on the camera's last frame), its
        // neighbours, then the pixel of the box's centre, before projecting the corners and
        // scanning the footprint: any crossing pixel decides, and all are pixels of the image.
        auto remember = [&](std::size_t p) {
          if (hint_slot != nullptr) {
            __atomic_store_n(hint_slot, static_cast<std::uint32_t>(p), __ATOMIC_RELAXED);
          }
        };
        // The first lane of `hit` (the crossing rays of the 4×4 tile at (tu0, tv0), from
        // tileRaysCrossingBox) whose ray ends outside the box, in row-major order, remembered:
        // the pixel the scalar scans would take.
        auto firstEndingOutside = [&](std::uint32_t hit, int tu0, int tv0) {
          while (hit != 0) {
            const int lane = __builtin_ctz(hit);
            hit &= hit - 1;
            const std::size_t p = static_cast<std::size_t>(tv0 + (lane >> 2)) * W +
                                  static_cast<std::size_t>(tu0 + (lane & 3));
            if (endsOutside(p)) {
              remember(p);
              return true;
            }
          }
          return false;
        };
        if (hint_slot != nullptr) {
          if (h < npx) {
            // Depth noise moves a ray's end from frame to frame: a neighbour of the pixel
            // often crosses when it no longer does.
            const int hu = static_cast<int>(h % static_cast<std::uint32_t>(W));
            const int hv = static_cast<int>(h / static_cast<std::uint32_t>(W));
            if (tile_simd && hu >= 1 && hv >= 1 && hu + 3 <= W && hv + 3 <= H) {
              // The 8 neighbours as lanes of the 4×4 tile from (hu − 1, hv − 1): rows and
              // columns 0–2 without the centre (lane 5), in the loop's order below.
              constexpr std::uint32_t kNeighbourLanes = 0x0757u;
              const std::uint32_t hit = kernels::tileRaysCrossingBox(
                  image_rays, hu - 1, hv - 1, kNeighbourLanes, zcut, origin, lo, hi);
              if (firstEndingOutside(hit, hu - 1, hv - 1)) return true;
            } else {
              for (int dv = -1; dv <= 1; ++dv) {
                for (int du = -1; du <= 1; ++du) {
                  const int nu = hu + du, nv = hv + dv;
                  if ((du == 0 && dv == 0) || nu < 0 || nv < 0 || nu >= W || nv >= H) continue;
                  const std::size_t p = static_cast<std::size_t>(nv) * W + nu;
                  if (crosses(p)) {
                    remember(p);
                    return true;
                  }
                }
              }
            }
          }
        }
        const Eigen::Vector3f qc = q0 + 0.5f * (edge_x + edge_y + edge_z);
        if (qc.z() > 1e-4f) {
          const float iz = 1.0f / qc.z();
          const float uc = fx * qc.x() * iz + cx, vc = fy * qc.y() * iz + cy;
          // Rounding by truncation, and only inside the image, where the conversion cannot
          // overflow.
          if (uc >= 0.0f && vc >= 0.0f && uc < static_cast<float>(W) &&
              vc < static_cast<float>(H)) {
            const int ui = static_cast<int>(uc + 0.5f), vi = static_cast<int>(vc + 0.5f);
            const std::size_t pc = static_cast<std::size_t>(vi) * W + ui;
            if (ui < W && vi < H && crosses(pc)) {
              remember(pc);
              return true;
            }
          }
        }
        int u0 = 0, u1 = W - 1, v0 = 0, v1 = H - 1;
        if (!behind) {  // a box straddling the image plane searches the whole image
          float umin = 1e30f, umax = -1e30f, vmin = 1e30f, vmax = -1e30f;
          for (int corner = 0; corner < 8; ++corner) {
            const float iz = 1.0f / qz[corner];
            const float uu = fx * qx[corner] * iz + cx, vv = fy * qy[corner] * iz + cy;
            umin = std::min(umin, uu);
            umax = std::max(umax, uu);
            vmin = std::min(vmin, vv);
            vmax = std::max(vmax, vv);
          }
          u0 = std::max(0, static_cast<int>(std::floor(umin)) - 2);
          u1 = std::min(W - 1, static_cast<int>(std::ceil(umax)) + 2);
          v0 = std::max(0, static_cast<int>(std::floor(vmin)) - 2);
          v1 = std::min(H - 1, static_cast<int>(std::ceil(vmax)) + 2);
        }
        // One tile of the footprint (its deepest ray already past the cut): whether a pixel's
        // ray crosses the box and ends outside it; that pixel is remembered.
        auto scanTile = [&](int tv, int tu) {
          const int va = std::max(v0, tv << kTileShift);
          const int vb = std::min(v1, ((tv + 1) << kTileShift) - 1);
          const int ua = std::max(u0, tu << kTileShift);
          const int ub = std::min(u1, ((tu + 1) << kTileShift) - 1);
          const int ut = tu << kTileShift, vt = tv << kTileShift;
          if (tile_simd && ut + 4 <= W && vt + 4 <= H) {
            // The tile's pixels within the footprint, 16 lanes at once; then, in the
            // order of the scalar scan, the first whose ray does not end in the box.
            const std::uint32_t row_bits = ((2u << (ub - ua)) - 1u) << (ua - ut);
            std::uint32_t lanes = 0;
            for (int v = va; v <= vb; ++v) lanes |= row_bits << (4 * (v - vt));
            return firstEndingOutside(
                kernels::tileRaysCrossingBox(image_rays, ut, vt, lanes, zcut, origin, lo, hi), ut,
                vt);
          }
          for (int v = va; v <= vb; ++v) {
            for (int uu = ua; uu <= ub; ++uu) {
              if (crosses(static_cast<std::size_t>(v) * W + uu)) {
                remember(static_cast<std::size_t>(v) * W + uu);
                return true;
              }
            }
          }
          return false;
        };
        if (u0 > u1 || v0 > v1) return false;  // the box projects outside the image
        // The footprint by tiles (by coarse tiles first when it is large), then pixels: any
        // crossing pixel decides, so the order of the scan does not change the answer.
        bool found = false;
        const int tv0 = v0 >> kTileShift, tv1 = v1 >> kTileShift;
        const int tu0 = u0 >> kTileShift, tu1 = u1 >> kTileShift;
        if (tile_simd && tu1 - tu0 < 16 && tv1 - tv0 < 16) {
          // A footprint of up to 16 × 16 tiles: all its tiles' deepest rays tested at once,
          // row by row, then the passing tiles scanned row by row.
          std::uint16_t row_pass[16];
          const int rows = tv1 - tv0 + 1;
          if (kernels::rectAtLeast(s.tile_depth.data(), tiles_w, tu0, tv0, tu1 - tu0 + 1, rows,
                                   zcut, row_pass)) {
            for (int r = 0; r < rows && !found; ++r) {
              std::uint32_t pass = row_pass[r];
              while (pass != 0 && !found) {
                const int c = __builtin_ctz(pass);
                pass &= pass - 1;
                found = scanTile(tv0 + r, tu0 + c);
              }
            }
          }
          return found;
        }
        for (int cv = tv0 >> kCoarseShift; cv <= (tv1 >> kCoarseShift) && !found; ++cv) {
          for (int cu = tu0 >> kCoarseShift; cu <= (tu1 >> kCoarseShift) && !found; ++cu) {
            if (!(s.coarse_depth[static_cast<std::size_t>(cv) * coarse_w + cu] >= zcut)) {
              continue;
            }
            const int tva = std::max(tv0, cv << kCoarseShift);
            const int tvb = std::min(tv1, ((cv + 1) << kCoarseShift) - 1);
            const int tua = std::max(tu0, cu << kCoarseShift);
            const int tub = std::min(tu1, ((cu + 1) << kCoarseShift) - 1);
            if (tile_simd && ((cu + 1) << kCoarseShift) <= tiles_w &&
                ((cv + 1) << kCoarseShift) <= tiles_h) {
              // The coarse tile's 16 tiles tested at once, then scanned in the loops' order.
              const int cu0 = cu << kCoarseShift, cv0 = cv << kCoarseShift;
              const std::uint32_t cols = ((2u << (tub - tua)) - 1u) << (tua - cu0);
              std::uint32_t want = 0;
              for (int tv = tva; tv <= tvb; ++tv) want |= cols << (4 * (tv - cv0));
              std::uint32_t pass =
                  want & kernels::blockAtLeast(s.tile_depth.data(), tiles_w, cu0, cv0, zcut);
              while (pass != 0 && !found) {
                const int lane = __builtin_ctz(pass);
                pass &= pass - 1;
                found = scanTile(cv0 + (lane >> 2), cu0 + (lane & 3));
              }
              continue;
            }
            for (int tv = tva; tv <= tvb && !found; ++tv) {
              for (int tu = tua; tu <= tub && !found; ++tu) {
                if (!(s.tile_depth[static_cast<std::size_t>(tv) * tiles_w + tu] >= zcut)) {
                  continue;
                }
                found = scanTile(tv, tu);
              }
            }
          }
        }
        return found;
      };
      // Over the costed blocks in tasks of a fixed size, each collecting the voxels seen free
      // in block order; joined in task order, that is forEachCosted's order.
      s.costed_blocks.clear();
      map_.grid().forEachBlock([&](const VoxelBlock& b) {
        if (b.costed_count > 0) s.costed_blocks.push_back(&b);
      });
      constexpr std::size_t kBlocksPerTask = 8;
      const std::size_t tasks = (s.costed_blocks.size() + kBlocksPerTask - 1) / kBlocksPerTask;
      if (s.task_free.size() < tasks) s.task_free.resize(tasks);
      // A still camera sees a free voxel through the same pixels frame after frame: the
      // voxels' hints are tested first, 16 voxels at once (kernels/tile_rays.hpp), each
      // against its box from its own hint pixel's depth on (the box's nearest corner depth,
      // from the lower corner's depth and the edges' negative depth steps, less the
      // millimetre of slack), and only the voxels whose hint fails go on to
      // boxSeenFreeBesidesHint. A voxel's hint slot is its own, so reading the 16 before
      // any of them is tested changes nothing.
      const Eigen::Vector3f depth_row = T_cam_base.linear().row(2).transpose();
      const float depth_t = T_cam_base.translation().z();
      const float near_step =
          std::min(0.0f, edge_x.z()) + std::min(0.0f, edge_y.z()) + std::min(0.0f, edge_z.z());
      const float far_step =
          std::max(0.0f, edge_x.z()) + std::max(0.0f, edge_y.z()) + std::max(0.0f, edge_z.z());
      tbb::parallel_for(std::size_t{0}, tasks, [&](std::size_t t) {
        std::vector<VoxelKey>& out = s.task_free[t];
        out.clear();
        constexpr int kBatch = 16;
        VoxelKey keys[kBatch];
        std::uint32_t* slots[kBatch];
        float lo_x[kBatch], lo_y[kBatch], lo_z[kBatch], zcut[kBatch], far[kBatch];
        std::uint32_t pixel[kBatch];
        const kernels::BoxRays batch{lo_x, lo_y, lo_z, zcut, pixel};
        int n = 0;
        auto flush = [&] {
          const std::uint32_t hit = kernels::pixelRaysCrossingBoxes(
              image_rays, static_cast<std::uint32_t>(npx), batch, n, fres, origin);
          for (int i = 0; i < n; ++i) {
            const VoxelKey& k = keys[i];
            // A box wholly behind the camera is never crossed (as boxSeenFreeBesidesHint).
            if (((hit >> i) & 1u) != 0 && far[i] > 1e-4f) {
              const std::uint32_t ray = s.px_index[pixel[i]];
              const Eigen::Vector3d e(s.all.x[ray], s.all.y[ray], s.all.z[ray]);
              if (!kernels::pointInVoxel(e, k, inv_res)) {  // the ray ends outside the box
                out.push_back(k);
                continue;
              }
            }
            if (boxSeenFreeBesidesHint(k, Eigen::Vector3f(lo_x[i], lo_y[i], lo_z[i]), slots[i],
                                       pixel[i])) {
              out.push_back(k);
            }
          }
          n = 0;
        };
        const std::size_t end = std::min(s.costed_blocks.size(), (t + 1) * kBlocksPerTask);
        for (std::size_t j = t * kBlocksPerTask; j < end; ++j) {
          const VoxelBlock& b = *s.costed_blocks[j];
          for (int w = 0; w < kBlockVoxels / 64; ++w) {
            std::uint64_t bits = b.costed_bits[w];
            while (bits) {
              const int i = w * 64 + __builtin_ctzll(bits);
              bits &= bits - 1;
              const VoxelKey k = voxelKeyOf(b.key, i);
              // Written into the batch whether or not the voxel is occupied this frame, and
              // kept only when it is not: no branch on the stamp, whose loads then overlap.
              const bool skip = isOccupiedThisFrame(k);
              std::uint32_t* slot =
                  hint != nullptr && ws.contains(k) ? hint + ws.index(k) : nullptr;
              // The box exactly as the DDA sees it, [i·res, (i+1)·res) per axis.
              const Eigen::Vector3f lo(static_cast<float>(k.x * res), static_cast<float>(k.y * res),
                                       static_cast<float>(k.z * res));
              const float depth = depth_row.dot(lo) + depth_t;
              keys[n] = k;
              slots[n] = slot;
              lo_x[n] = lo.x();
              lo_y[n] = lo.y();
              lo_z[n] = lo.z();
              zcut[n] = depth + near_step - 1e-3f;
              far[n] = depth + far_step;
              pixel[n] = slot != nullptr ? __atomic_load_n(slot, __ATOMIC_RELAXED)
                                         : static_cast<std::uint32_t>(npx);
              n += skip ? 0 : 1;
              if (n == kBatch) flush();
            }
          }
        }
        flush();
      });
      for (std::size_t t = 0; t < tasks; ++t) {
        u.observed_free.insert(u.observed_free.end(), s.task_free[t].begin(), s.task_free[t].end());
      }
    }
  }
  st.observed_free = u.observed_free.size();
  st.freespace_ms = msSince(t1);
  st.status = FrameStatus::kIntegrated;
  return st;
}

FrameStats Integrator::integrate(const kernels::Frame& frame) {
  return integrateBatch(std::vector<const kernels::Frame*>{&frame}).front();
}

std::vector<FrameStats> Integrator::integrateBatch(const std::vector<kernels::Frame>& frames) {
  std::vector<const kernels::Frame*> ptrs;
  ptrs.reserve(frames.size());
  for (const auto& f : frames) ptrs.push_back(&f);
  return integrateBatch(ptrs);
}

std::vector<FrameStats> Integrator::integrateBatch(
    const std::vector<const kernels::Frame*>& frames) {
  const auto t0 = Clock::now();
  std::vector<FrameStats> stats(frames.size());
  std::vector<FrameUpdate> updates(frames.size());
  std::vector<std::size_t> order;

  // Admission: per camera, stamps must increase (also within the batch).
  std::array<double, 32> last;
  for (int c = 0; c < 32; ++c) last[c] = map_.cameraStamp(c);
  std::vector<std::size_t> by_stamp(frames.size());
  for (std::size_t i = 0; i < frames.size(); ++i) by_stamp[i] = i;
  std::stable_sort(by_stamp.begin(), by_stamp.end(), [&](std::size_t a, std::size_t b) {
    return frames[a]->stamp_s < frames[b]->stamp_s;
  });
  for (const std::size_t i : by_stamp) {
    const auto& f = *frames[i];
    FrameStatus status = check(f, last);
    if (status == FrameStatus::kIntegrated && robot_body_) {
      // The robot at the frame's stamp, into the scratch slot the frame will use.
      auto& body = impl_->slot(order.size()).body;
      body.clear();
      if (!robot_body_(f.stamp_s, body)) status = FrameStatus::kNoRobotState;
    } else if (status == FrameStatus::kIntegrated) {
      impl_->slot(order.size()).body.clear();
    }
    stats[i].status = status;
    stats[i].camera_id = f.camera_id;
    stats[i].stamp_s = f.stamp_s;
    stats[i].points_in = f.points.size();
    if (status == FrameStatus::kIntegrated) {
      last[f.camera_id] = f.stamp_s;
      order.push_back(i);
      // Pixel hints only serve the projective backend (auto picks it for organised frames).
      const bool projective = config_.backend == FreeSpaceBackend::kAuto ||
                              config_.backend == FreeSpaceBackend::kProjective;
      auto& hints = impl_->pixel_hint[f.camera_id];
      if (projective && f.organised && map_.workspace().valid() &&
          hints.size() != map_.workspace().cellCount()) {
        hints.assign(map_.workspace().cellCount(), kNoPixel);
      }
    }
  }

  // A frame on its own is split over the threads, or runs on one of them with its map update
  // (IntegratorConfig::split_single_frames).
  const bool one_thread = order.size() == 1 && !config_.split_single_frames;
  // One-thread arenas, one per frame slot (also for a batch of several frames, below).
  while (impl_->solo.size() < std::max<std::size_t>(1, order.size())) {
    impl_->solo.push_back(std::make_unique<tbb::task_arena>(1));
  }
  tbb::task_arena& arena = one_thread ? *impl_->solo[0] : impl_->arena;

  // Parallel stage: every admitted frame against the map as it was before the batch.
  arena.execute([&] {
    for (std::size_t j = 0; j < order.size(); ++j) impl_->slot(j);
    const bool solo = order.size() > 1 && tbb::this_task_arena::max_concurrency() > 1;
    auto prepareSlot = [&](std::size_t j) {
      const std::size_t i = order[j];
      stats[i] = prepare(*frames[i], *impl_->scratch[j], updates[i]);
      if (updates[i].occupied.empty() && stats[i].rays == 0) stats[i].status = FrameStatus::kEmpty;
    };
    if (!solo) {
      tbb::parallel_for(std::size_t{0}, order.size(), prepareSlot);
      return;
    }
    // Two or more frames: each runs on one thread, in that slot's one-thread arena, so that
    // a frame's stages hand their data on within one core's caches; the threads take the
    // frames as they come.
    tbb::parallel_for(
        std::size_t{0}, order.size(),
        [&](std::size_t j) { impl_->solo[j]->execute([&] { prepareSlot(j); }); },
        tbb::simple_partitioner{});
  });

  // Apply in stamp order, a frame at a time (each split over the arena's threads by block).
  bool changed = false;
  arena.execute([&] {
    for (const std::size_t i : order) {
      if (stats[i].status != FrameStatus::kIntegrated) continue;
      const auto ta = Clock::now();
      stats[i].apply = map_.apply(updates[i]);
      stats[i].apply_ms = msSince(ta);
      changed = true;
    }
    if (changed) map_.publish();
  });

  for (std::size_t i = 0; i < frames.size(); ++i) {
    auto& s = stats[i];
    counters_.points_in += s.points_in;
    counters_.points_non_finite += s.non_finite;
    counters_.points_out_of_range += s.out_of_range;
    counters_.points_self_filtered += s.self_filtered;
    switch (s.status) {
      case FrameStatus::kIntegrated:
        ++counters_.frames_integrated;
        break;
      case FrameStatus::kEmpty:
        ++counters_.frames_empty;
        break;
      case FrameStatus::kOutOfOrder:
        ++counters_.frames_out_of_order;
        break;
      case FrameStatus::kBadCamera:
        ++counters_.frames_bad_camera;
        break;
      case FrameStatus::kBadStamp:
        ++counters_.frames_bad_stamp;
        break;
      case FrameStatus::kNoRobotState:
        ++counters_.frames_no_robot_state;
        break;
    }
    s.total_ms = msSince(t0);
  }
  return stats;
}

void Integrator::computeUpdateKeys(const kernels::Frame& frame, std::vector<VoxelKey>& occupied,
                                   std::vector<VoxelKey>& free) const {
  Scratch s;
  FrameUpdate u;
  // Reuse prepare() for pre-processing and the ray list, then trace every ray fully.
  prepare(frame, s, u);
  const kernels::Grid grid(config_.map.resolution_m);
  const Eigen::Vector3f origin = frame.T_base_cam.translation().cast<float>();
  std::unordered_set<VoxelKey, kernels::VoxelKeyHash> free_set;
  for (std::size_t i = 0; i < s.ray_end.size(); ++i) {
    kernels::forEachRayKeyFast(origin, s.ray_end.point(i), grid,
                               [&](const VoxelKey& k) { free_set.insert(k); });
  }
  occupied = u.occupied;
  std::sort(occupied.begin(), occupied.end());
  for (const auto& k : occupied) free_set.erase(k);
  free.assign(free_set.begin(), free_set.end());
  std::sort(free.begin(), free.end());
}

}  // namespace dangermap::engine
