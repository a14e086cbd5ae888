#include "dangermap/planners/trajectory_cost.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "dangermap/error.hpp"
#include "dangermap/kernels/ray_traversal.hpp"
#include "dangermap/planners/sweep_bound.hpp"
#include "voxel_field.hpp"

namespace dangermap::planners {

namespace {
constexpr int kGapRadiusCells = 4;

// floor(inv · c), as kernels::coordToIndex computes it, without a libm call (the baseline
// x86-64 target has no rounding instruction); inv · c must be finite and below 2^31 in
// magnitude, which holds for body points of finite configurations (within the robot's reach).
inline std::int32_t floorIndex(double c, double inv) noexcept {
  const double v = inv * c;
  const auto i = static_cast<std::int32_t>(v);
  return i - static_cast<std::int32_t>(v < static_cast<double>(i));
}
inline kernels::VoxelKey keyOf(const Eigen::Vector3d& p, double inv) noexcept {
  return {floorIndex(p.x(), inv), floorIndex(p.y(), inv), floorIndex(p.z(), inv)};
}

struct CostScratch {
  std::vector<Eigen::Isometry3d> poses;
  std::vector<kernels::CapsuleD> capsules;
  std::vector<Eigen::Vector3d> prev, cur, prev_stations, cur_stations;
  std::vector<Eigen::Vector3d> ring;  // ring offsets of one capsule
  Eigen::VectorXd q;
};
CostScratch& costScratch() {
  thread_local CostScratch s;
  return s;
}
}  // namespace

void TrajectoryCostConfig::validate() const {
  std::ostringstream s;
  if (!(axial_spacing_fraction > 0.0 && axial_spacing_fraction <= 4.0)) {
    s << "TrajectoryCostConfig: axial_spacing_fraction must be in (0, 4], got "
      << axial_spacing_fraction;
  } else if (ring_points < 0 || ring_points > 64) {
    s << "TrajectoryCostConfig: ring_points must be in [0, 64], got " << ring_points;
  } else if (!(padding_m >= 0.0 && padding_m < 1.0)) {
    s << "TrajectoryCostConfig: padding_m must be in [0, 1), got " << padding_m;
  } else if (!(step_fraction > 0.0 && step_fraction <= 2.0)) {
    s << "TrajectoryCostConfig: step_fraction must be in (0, 2], got " << step_fraction;
  } else {
    return;
  }
  throw Error(s.str());
}

struct TrajectoryCost::Impl {
  const RobotModel* model;
  TrajectoryCostConfig config;
  SweepBound sweep;
  detail::VoxelRegion region;
  kernels::Grid grid;
  std::vector<float> cost;  // per region cell
  std::vector<float> gap;   // lower bound to the nearest costed voxel
  // The cost shared by a cell and its 26 neighbours, or −1 where they differ: a segment
  // shorter than a voxel edge that starts in such a cell has danger cost × length, no walk.
  std::vector<float> uniform;
  std::size_t costed = 0;
  // The box holding every costed voxel (metres; empty when none is costed).
  Eigen::Vector3d costed_lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d costed_hi = Eigen::Vector3d::Constant(-std::numeric_limits<double>::infinity());
  std::vector<int> stations;                   // per capsule
  std::vector<std::vector<double>> station_t;  // per capsule, i / (stations − 1)
  std::size_t points_per_station = 1;
  std::size_t point_count = 0;
  std::size_t station_count = 0;
  double max_step_m = 0.025;
  std::vector<double> ring_cos, ring_sin;  // cos θ_m, sin θ_m

  Impl(const RobotModel& m, const TrajectoryCostConfig& c)
      : model(&m), config(c), sweep(m, c.padding_m) {
    for (int k = 0; k < c.ring_points; ++k) {
      const double th = 2.0 * M_PI * k / c.ring_points;
      ring_cos.push_back(std::cos(th));
      ring_sin.push_back(std::sin(th));
    }
  }

  // Points (and station centres) at configuration q.
  void sample(const Eigen::VectorXd& q, CostScratch& s, std::vector<Eigen::Vector3d>& pts,
              std::vector<Eigen::Vector3d>& centres) const {
    model->forwardKinematics(q, s.poses);
    model->collisionCapsules(s.poses, config.padding_m, s.capsules);
    pts.resize(point_count);
    centres.resize(station_count);
    std::size_t p = 0, st = 0;
    for (std::size_t c = 0; c < s.capsules.size(); ++c) {
      const auto& cap = s.capsules[c];
      const Eigen::Vector3d d = cap.b - cap.a;
      const double len = d.norm();
      const Eigen::Vector3d u = len > 0.0 ? Eigen::Vector3d(d / len) : Eigen::Vector3d::UnitZ();
      Eigen::Vector3d e = Eigen::Vector3d::UnitX();
      if (std::abs(u.y()) < std::abs(u(0)) && std::abs(u.y()) <= std::abs(u.z())) {
        e = Eigen::Vector3d::UnitY();
      } else if (std::abs(u.z()) < std::abs(u(0)) && std::abs(u.z()) < std::abs(u.y())) {
        e = Eigen::Vector3d::UnitZ();
      }
      const Eigen::Vector3d v = u.cross(e).normalized();
      const Eigen::Vector3d w = u.cross(v);
      // The ring's offsets from its centre, the same at every station of the capsule.
      s.ring.resize(ring_cos.size());
      for (std::size_t m = 0; m < ring_cos.size(); ++m) {
        s.ring[m] = cap.radius * (ring_cos[m] * v + ring_sin[m] * w);
      }
      for (const double t : station_t[c]) {
        const Eigen::Vector3d ci = cap.a + t * d;
        centres[st++] = ci;
        pts[p++] = ci;
        for (const Eigen::Vector3d& o : s.ring) pts[p++] = ci + o;
      }
      if (config.end_caps) {
        pts[p++] = cap.a - cap.radius * u;
        pts[p++] = cap.b + cap.radius * u;
      }
    }
  }

  // Σ over the voxels the segment a → b passes (ka, kb: the voxels holding a and b) of the
  // length inside each times its cost: the walk of kernels::segmentVoxelSpans, with the same
  // arithmetic and so the same spans, summed as it goes (no span list, no argument checks:
  // body points are finite and within the region).
  double walkDanger(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const kernels::VoxelKey& ka,
                    const kernels::VoxelKey& kb, double length) const noexcept {
    const auto costOf = [&](const kernels::VoxelKey& k) {
      const std::int64_t i = region.index(k);
      return i < 0 ? 0.0 : static_cast<double>(cost[static_cast<std::size_t>(i)]);
    };
    double sum = 0.0;
    kernels::forEachSegmentSpan(
        a, b, grid.resolution, ka, kb, length,
        [&](const kernels::VoxelKey& k, double piece) { sum += piece * costOf(k); });
    return sum;
  }

  // Danger of one point's segment a → b (`length` = |b − a|) that may touch costed voxels,
  // as walkDanger gives it: within one voxel, its cost × length; a step shorter than a voxel
  // edge from a voxel whose 26 neighbours share its cost, that cost × length; else the walk.
  double pointDanger(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double length,
                     bool short_step) const noexcept {
    const double inv = region.invResolution();
    const kernels::VoxelKey ka = keyOf(a, inv);
    const kernels::VoxelKey kb = keyOf(b, inv);
    const std::int64_t i = region.index(ka);
    if (i >= 0) {
      if (ka == kb) return length * static_cast<double>(cost[static_cast<std::size_t>(i)]);
      const float u = uniform[static_cast<std::size_t>(i)];
      if (short_step && u >= 0.0f) return length * static_cast<double>(u);
    }
    return walkDanger(a, b, ka, kb, length);
  }

  // Σ over points of (length, danger) between two sampled states (local sums, so that they
  // stay in registers). A station's centre is its first point.
  void step(const CostScratch& s, double step_bound, CostSplit& acc) const {
    const bool short_step = step_bound < 0.999 * region.resolution();
    const auto gapAt = [&](const Eigen::Vector3d& x) {
      const std::int64_t i = region.index(keyOf(x, region.invResolution()));
      return i < 0 ? -1.0 : static_cast<double>(gap[static_cast<std::size_t>(i)]);
    };
    double length_sum = 0.0, danger_sum = 0.0;
    const Eigen::Vector3d* prev = s.prev.data();
    const Eigen::Vector3d* cur = s.cur.data();
    std::size_t p = 0, st = 0;
    for (std::size_t c = 0; c < stations.size(); ++c) {
      const double reach = s.capsules[c].radius + step_bound;
      // Every point's step lies in the hull of the capsule at both states: none can touch a
      // costed voxel when that hull's box misses the costed voxels' box.
      const std::size_t last = st + static_cast<std::size_t>(stations[c]) - 1;
      const Eigen::Vector3d lo = s.prev_stations[st]
                                     .cwiseMin(s.prev_stations[last])
                                     .cwiseMin(s.cur_stations[st].cwiseMin(s.cur_stations[last]))
                                     .array() -
                                 s.capsules[c].radius;
      const Eigen::Vector3d hi = s.prev_stations[st]
                                     .cwiseMax(s.prev_stations[last])
                                     .cwiseMax(s.cur_stations[st].cwiseMax(s.cur_stations[last]))
                                     .array() +
                                 s.capsules[c].radius;
      const bool capsule_near =
          (lo.array() <= costed_hi.array()).all() && (hi.array() >= costed_lo.array()).all();
      st = last + 1;
      for (int i = 0; i < stations[c]; ++i) {
        const bool near = capsule_near && gapAt(prev[p]) <= reach;
        for (std::size_t k = 0; k < points_per_station; ++k, ++p) {
          const double length = (cur[p] - prev[p]).norm();
          length_sum += length;
          if (near) {
            danger_sum += pointDanger(prev[p], cur[p], length, short_step);
          }
        }
      }
      if (config.end_caps) {
        for (int k = 0; k < 2; ++k, ++p) {
          const double length = (cur[p] - prev[p]).norm();
          length_sum += length;
          if (capsule_near && gapAt(prev[p]) <= step_bound) {
            danger_sum += pointDanger(prev[p], cur[p], length, short_step);
          }
        }
      }
    }
    acc.length_m += length_sum;
    acc.danger += danger_sum;
  }

  // Eq. 4 of q0 → q1 (see the class comment), stopping once the running total exceeds bound.
  CostSplit motion(const Eigen::VectorXd& q0, const Eigen::VectorXd& q1, double bound,
                   std::vector<double>* cumulative) const {
    if (!q0.allFinite() || !q1.allFinite()) {
      throw Error("TrajectoryCost: a motion between configurations that are not finite");
    }
    CostScratch& s = costScratch();
    const int n = sweep.steps(q0, q1, max_step_m);
    const double step_bound = sweep.displacementBound(q0, q1) / n;
    const double inv = 1.0 / static_cast<double>(point_count);
    if (cumulative != nullptr) cumulative->assign(static_cast<std::size_t>(n) + 1, 0.0);
    CostSplit acc;
    sample(q0, s, s.prev, s.prev_stations);
    for (int k = 1; k <= n; ++k) {
      s.q = q0 + (static_cast<double>(k) / n) * (q1 - q0);
      sample(s.q, s, s.cur, s.cur_stations);
      step(s, step_bound, acc);
      std::swap(s.prev, s.cur);
      std::swap(s.prev_stations, s.cur_stations);
      const double running = (acc.length_m + acc.danger) * inv;
      if (cumulative != nullptr) (*cumulative)[static_cast<std::size_t>(k)] = running;
      if (running > bound && k < n) return {running, 0.0};
    }
    acc.length_m *= inv;
    acc.danger *= inv;
    if (cumulative != nullptr) cumulative->back() = acc.total();
    return acc;
  }
};

TrajectoryCost::TrajectoryCost(const RobotModel& model, const engine::MapReader& map,
                               const TrajectoryCostConfig& config) {
  config.validate();
  impl_ = std::make_unique<Impl>(model, config);
  Impl& m = *impl_;
  const double res = map.resolution();
  m.grid = kernels::Grid(res);
  m.max_step_m = config.step_fraction * res;
  const double spacing = config.axial_spacing_fraction * res;
  m.points_per_station = 1 + static_cast<std::size_t>(config.ring_points);
  for (const LinkCapsule& lc : model.collisionModel()) {
    const double len = (lc.capsule.b - lc.capsule.a).norm();
    const int n = std::max(2, static_cast<int>(std::ceil(len / spacing)) + 1);
    m.stations.push_back(n);
    std::vector<double> t(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) t[static_cast<std::size_t>(i)] = static_cast<double>(i) / (n - 1);
    m.station_t.push_back(std::move(t));
    m.station_count += static_cast<std::size_t>(n);
    m.point_count += static_cast<std::size_t>(n) * m.points_per_station + (config.end_caps ? 2 : 0);
  }
  // The region: every body point in any configuration (as in the collision checker).
  const auto poses0 = model.forwardKinematics(Eigen::VectorXd::Zero(model.numJoints()));
  std::vector<double> chain(poses0.size(), 0.0);
  for (std::size_t l = 1; l < poses0.size(); ++l) {
    chain[l] = chain[l - 1] + (poses0[l].translation() - poses0[l - 1].translation()).norm();
  }
  double reach = 0.0;
  for (const LinkCapsule& lc : model.collisionModel()) {
    reach =
        std::max(reach, chain[static_cast<std::size_t>(lc.link)] +
                            std::max(lc.capsule.a.norm(), lc.capsule.b.norm()) + lc.capsule.radius);
  }
  reach += config.padding_m + 2.0 * m.max_step_m + 2.0 * res;
  m.region = detail::VoxelRegion(reach, res);
  m.cost.assign(m.region.cellCount(), 0.0f);
  std::vector<std::uint8_t> marked(m.region.cellCount(), 0);
  map.forEachCosted([&](const kernels::VoxelKey& k, float c) {
    const std::int64_t i = m.region.index(k);
    if (i < 0 || !(c > 0.0f)) return;
    m.cost[static_cast<std::size_t>(i)] = c;
    marked[static_cast<std::size_t>(i)] = 1;
    ++m.costed;
    const Eigen::Vector3d corner(k.x * res, k.y * res, k.z * res);
    m.costed_lo = m.costed_lo.cwiseMin(corner);
    m.costed_hi = m.costed_hi.cwiseMax(corner + Eigen::Vector3d::Constant(res));
  });
  m.gap = detail::gapField(m.region, marked, kGapRadiusCells);
  // Cells with a positive gap have no costed neighbour (uniformly 0); the others are
  // compared with their neighbours (cells outside the region cost 0).
  m.uniform.assign(m.region.cellCount(), 0.0f);
  const int n = m.region.n();
  auto costOf = [&](int x, int y, int z) {
    if (x < 0 || y < 0 || z < 0 || x >= n || y >= n || z >= n) return 0.0f;
    return m.cost[static_cast<std::size_t>(m.region.indexOfCell(x, y, z))];
  };
  for (int z = 0; z < n; ++z) {
    for (int y = 0; y < n; ++y) {
      for (int x = 0; x < n; ++x) {
        const auto i = static_cast<std::size_t>(m.region.indexOfCell(x, y, z));
        if (m.gap[i] > 0.0f) continue;
        const float c = m.cost[i];
        bool same = true;
        for (int dz = -1; dz <= 1 && same; ++dz) {
          for (int dy = -1; dy <= 1 && same; ++dy) {
            for (int dx = -1; dx <= 1 && same; ++dx) same = costOf(x + dx, y + dy, z + dz) == c;
          }
        }
        m.uniform[i] = same ? c : -1.0f;
      }
    }
  }
}

TrajectoryCost::~TrajectoryCost() = default;
TrajectoryCost::TrajectoryCost(TrajectoryCost&&) noexcept = default;
TrajectoryCost& TrajectoryCost::operator=(TrajectoryCost&&) noexcept = default;

std::size_t TrajectoryCost::bodyPointCount() const noexcept { return impl_->point_count; }
std::size_t TrajectoryCost::costedVoxelCount() const noexcept { return impl_->costed; }
const TrajectoryCostConfig& TrajectoryCost::config() const noexcept { return impl_->config; }

void TrajectoryCost::bodyPoints(const Eigen::VectorXd& q, std::vector<Eigen::Vector3d>& out) const {
  CostScratch& s = costScratch();
  impl_->sample(q, s, out, s.cur_stations);
}

int TrajectoryCost::motionSteps(const Eigen::VectorXd& q0,
                                const Eigen::VectorXd& q1) const noexcept {
  return impl_->sweep.steps(q0, q1, impl_->max_step_m);
}

CostSplit TrajectoryCost::motionCost(const Eigen::VectorXd& q0, const Eigen::VectorXd& q1) const {
  return impl_->motion(q0, q1, std::numeric_limits<double>::infinity(), nullptr);
}

double TrajectoryCost::motionCostWithin(const Eigen::VectorXd& q0, const Eigen::VectorXd& q1,
                                        double bound, std::vector<double>* cumulative) const {
  return impl_->motion(q0, q1, bound, cumulative).total();
}

double TrajectoryCost::motionCostLowerBound(const Eigen::VectorXd& q0,
                                            const Eigen::VectorXd& q1) const {
  CostScratch& s = costScratch();
  const Impl& m = *impl_;
  m.sample(q0, s, s.prev, s.prev_stations);
  m.sample(q1, s, s.cur, s.cur_stations);
  double sum = 0.0;
  for (std::size_t p = 0; p < s.cur.size(); ++p) sum += (s.cur[p] - s.prev[p]).norm();
  return sum / static_cast<double>(m.point_count);
}

CostSplit TrajectoryCost::pathCost(const std::vector<Eigen::VectorXd>& path) const {
  CostSplit total;
  for (std::size_t i = 1; i < path.size(); ++i) total += motionCost(path[i - 1], path[i]);
  return total;
}

std::optional<CostSplit> TrajectoryCost::pathCostWithin(const std::vector<Eigen::VectorXd>& path,
                                                        double bound, double* at_least) const {
  const auto stop = [&](double value) {
    if (at_least != nullptr) *at_least = value;
    return std::nullopt;
  };
  if (!(bound >= 0.0)) return stop(0.0);
  if (bound == std::numeric_limits<double>::infinity()) return pathCost(path);
  if (path.size() < 2) return CostSplit{};
  // The motions' lower bounds (motionCostLowerBound's, each waypoint's body points taken
  // once), shrunk by a relative 1e-12 so that rounding cannot lift them above the costs
  // they bound; stopping as soon as their sum exceeds the bound.
  const Impl& m = *impl_;
  CostScratch& s = costScratch();
  constexpr double kShrink = 1.0 - 1e-12;
  std::vector<double> rest(path.size(), 0.0);  // rest[e]: the bounds of motions e.. summed
  double sum = 0.0;
  m.sample(path[0], s, s.prev, s.prev_stations);
  for (std::size_t e = 0; e + 1 < path.size(); ++e) {
    m.sample(path[e + 1], s, s.cur, s.cur_stations);
    double d = 0.0;
    for (std::size_t p = 0; p < s.cur.size(); ++p) d += (s.cur[p] - s.prev[p]).norm();
    rest[e] = d / static_cast<double>(m.point_count);
    sum += rest[e];
    if (sum * kShrink > bound) return stop(sum * kShrink);
    std::swap(s.prev, s.cur);
  }
  for (std::size_t e = path.size() - 1; e-- > 0;) rest[e] = rest[e] + rest[e + 1];
  for (double& r : rest) r *= kShrink;
  // The sum of the motions' totals may round differently from the total of their sums:
  // a motion stops only when above its room by more than that.
  const double slack = 1e-12 * bound + 1e-15;
  CostSplit total;
  for (std::size_t e = 0; e + 1 < path.size(); ++e) {
    // Room for this motion: what the bound leaves after the motions before and the bounds
    // of those after.
    const double room = bound - total.total() - rest[e + 1] + slack;
    const CostSplit c = m.motion(path[e], path[e + 1], room, nullptr);
    if (c.total() > room) return stop(total.total() + c.total() + rest[e + 1]);
    total += c;
  }
  if (total.total() > bound) return stop(total.total());
  return total;
}

double TrajectoryCost::stateDanger(const Eigen::VectorXd& q) const {
  CostScratch& s = costScratch();
  const Impl& m = *impl_;
  m.sample(q, s, s.cur, s.cur_stations);
  double sum = 0.0;
  for (const auto& p : s.cur) {
    const std::int64_t i = m.region.indexOf(p);
    if (i >= 0) sum += static_cast<double>(m.cost[static_cast<std::size_t>(i)]);
  }
  return sum / static_cast<double>(m.point_count);
}

}  // namespace dangermap::planners
