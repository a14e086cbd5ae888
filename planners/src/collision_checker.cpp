#include "dangermap/planners/collision_checker.hpp"

#include <fcl/fcl.h>
#include <octomap/OcTree.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <mutex>
#include <random>
#include <sstream>

#include "dangermap/error.hpp"
#include "voxel_field.hpp"

namespace dangermap::planners {

namespace {

constexpr int kGapRadiusCells = 4;

// Squared distance between the segment a–b and the box [lo, hi]: the minimum over t ∈ [0, 1]
// of Σ_axis (distance of x(t) outside the slab)², a piecewise quadratic minimised exactly on
// each piece between the parameters where the segment crosses a slab face.
double segmentBoxDistanceSq(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                            const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) noexcept {
  const Eigen::Vector3d d = b - a;
  double ts[8];
  int nt = 0;
  ts[nt++] = 0.0;
  ts[nt++] = 1.0;
  for (int i = 0; i < 3; ++i) {
    if (d(i) != 0.0) {
      const double t0 = (lo(i) - a(i)) / d(i);
      const double t1 = (hi(i) - a(i)) / d(i);
      if (t0 > 0.0 && t0 < 1.0) ts[nt++] = t0;
      if (t1 > 0.0 && t1 < 1.0) ts[nt++] = t1;
    }
  }
  for (int i = 1; i < nt; ++i) {  // insertion sort of at most 8 parameters
    const double v = ts[i];
    int j = i - 1;
    for (; j >= 0 && ts[j] > v; --j) ts[j + 1] = ts[j];
    ts[j + 1] = v;
  }
  double best = std::numeric_limits<double>::infinity();
  for (int k = 0; k + 1 < nt; ++k) {
    const double t0 = ts[k], t1 = ts[k + 1];
    const double tm = 0.5 * (t0 + t1);
    // On this piece each axis is below, inside or above its slab: (c + e·t)² or 0.
    double sce = 0.0, see = 0.0;
    double c[3], e[3];
    bool active[3];
    for (int i = 0; i < 3; ++i) {
      const double x = a(i) + tm * d(i);
      active[i] = true;
      if (x < lo(i)) {
        c[i] = lo(i) - a(i);
        e[i] = -d(i);
      } else if (x > hi(i)) {
        c[i] = a(i) - hi(i);
        e[i] = d(i);
      } else {
        active[i] = false;
        c[i] = e[i] = 0.0;
      }
      sce += c[i] * e[i];
      see += e[i] * e[i];
    }
    double t = see > 0.0 ? std::clamp(-sce / see, t0, t1) : t0;
    double f = 0.0;
    for (int i = 0; i < 3; ++i) {
      if (active[i]) {
        const double g = std::max(c[i] + e[i] * t, 0.0);
        f += g * g;
      }
    }
    best = std::min(best, f);
  }
  return best;
}

fcl::Transform3d capsuleTransform(const kernels::CapsuleD& c) {
  fcl::Transform3d T = fcl::Transform3d::Identity();
  T.translation() = 0.5 * (c.a + c.b);
  const Eigen::Vector3d d = c.b - c.a;
  if (d.squaredNorm() > 0.0) {
    T.linear() = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), d).toRotationMatrix();
  }
  return T;
}

// Per movable joint (metres per radian), how fast parts of the robot can move when the joint
// turns: bounds that let the fast motion check skip states another state's margins prove free.
struct MotionRadii {
  /// [capsule][joint]: any point of the capsule; SweepBound's R_j (the chain's link offsets
  /// after the joint plus the capsule's extent and radius) taken per capsule; 0 for joints
  /// that do not move it.
  std::vector<std::vector<double>> capsule;
  /// [capsule][joint]: the capsule's height. As `capsule`, but 0 for the first joint when its
  /// axis (fixed in the base frame) is vertical: it turns nothing up or down.
  std::vector<std::vector<double>> height;
  /// [self pair][joint]: the distance between the pair's two capsules. Joints that move both
  /// do not change it; the others move only the capsule on the later body (its `capsule`
  /// radius), except the first of them when the earlier capsule lies on its axis (turning
  /// about its own axis leaves that capsule in place).
  std::vector<std::vector<double>> pair;
};

MotionRadii motionRadii(const RobotModel& model, double padding_m, const std::vector<int>& bodies,
                        const std::vector<std::pair<int, int>>& pairs) {
  const int nj = model.numJoints();
  const auto nju = static_cast<std::size_t>(nj);
  const Eigen::VectorXd q0 = Eigen::VectorXd::Zero(nj);
  const auto poses0 = model.forwardKinematics(q0);
  const int nl = static_cast<int>(poses0.size());
  // Each joint's first moved link and its axis line (point, direction) at q = 0.
  std::vector<int> child(nju, nl);
  std::vector<Eigen::Vector3d> axis_point(nju, Eigen::Vector3d::Zero());
  std::vector<Eigen::Vector3d> axis_dir(nju, Eigen::Vector3d::UnitZ());
  for (int j = 0; j < nj; ++j) {
    const auto ju = static_cast<std::size_t>(j);
    Eigen::VectorXd q = q0;
    q(j) = 0.5;
    const auto poses = model.forwardKinematics(q);
    for (int l = 0; l < nl; ++l) {
      const auto lu = static_cast<std::size_t>(l);
      if (!poses[lu].isApprox(poses0[lu], 1e-12)) {
        child[ju] = l;
        axis_point[ju] = poses0[lu].translation();
        axis_dir[ju] =
            Eigen::AngleAxisd(poses[lu].linear() * poses0[lu].linear().transpose()).axis();
        break;
      }
    }
  }
  std::vector<double> offset(static_cast<std::size_t>(nl), 0.0);  // |p_l − p_{l−1}|
  for (std::size_t l = 1; l < poses0.size(); ++l) {
    offset[l] = (poses0[l].translation() - poses0[l - 1].translation()).norm();
  }
  MotionRadii r;
  const auto& collision = model.collisionModel();
  for (const LinkCapsule& lc : collision) {
    const double extent =
        std::max(lc.capsule.a.norm(), lc.capsule.b.norm()) + lc.capsule.radius + padding_m;
    std::vector<double> rc(nju, 0.0);
    for (std::size_t j = 0; j < nju; ++j) {
      if (lc.link < child[j]) continue;
      double rj = extent;
      for (int l = child[j] + 1; l <= lc.link; ++l) rj += offset[static_cast<std::size_t>(l)];
      rc[j] = rj;
    }
    r.capsule.push_back(rc);
    if (nj > 0 && axis_dir[0].cross(Eigen::Vector3d::UnitZ()).norm() < 1e-12) rc[0] = 0.0;
    r.height.push_back(std::move(rc));
  }
  const auto onAxis = [&](std::size_t c, std::size_t j) {
    const Eigen::Isometry3d& T = poses0[static_cast<std::size_t>(collision[c].link)];
    for (const Eigen::Vector3d& p : {T * collision[c].capsule.a, T * collision[c].capsule.b}) {
      if ((p - axis_point[j]).cross(axis_dir[j]).norm() > 1e-9) return false;
    }
    return true;
  };
  for (const auto& [i, j] : pairs) {
    auto f = static_cast<std::size_t>(i), m = static_cast<std::size_t>(j);
    if (bodies[f] > bodies[m]) std::swap(f, m);
    std::vector<double> rp(nju, 0.0);
    for (std::size_t k = 0; k < nju; ++k) {
      const int body = static_cast<int>(k);  // joint k moves the bodies after body k
      if (body < bodies[f] || body >= bodies[m]) continue;
      if (body == bodies[f] && onAxis(f, k)) continue;
      rp[k] = r.capsule[m][k];
    }
    r.pair.push_back(std::move(rp));
  }
  return r;
}

// How far a free configuration is from a contact by the fast path's tests, in metres the
// robot may move: per capsule, the margin to the obstacle voxels and that of its height to
// the table and floor; per self pair, the margin between the two. Moving by less than these
// (measured with MotionRadii) keeps the configuration free.
struct Clearance {
  std::vector<double> map;
  std::vector<double> height;
  std::vector<double> pair;
};

struct Scratch {
  std::vector<Eigen::Isometry3d> poses;
  std::vector<kernels::CapsuleD> capsules;
  Eigen::VectorXd q;
  Clearance clearance;
  Clearance step;                              // the MotionRadii bounds of one motion step
  std::vector<std::pair<int, int>> intervals;  // states still to check
};

Scratch& scratch() {
  thread_local Scratch s;
  return s;
}

}  // namespace

void CollisionCheckerConfig::validate() const {
  std::ostringstream s;
  if (!(padding_m >= 0.0 && padding_m < 1.0)) {
    s << "CollisionCheckerConfig: padding_m must be in [0, 1), got " << padding_m;
  } else if (!(map_clearance_m >= 0.0 && map_clearance_m < 1.0)) {
    s << "CollisionCheckerConfig: map_clearance_m must be in [0, 1), got " << map_clearance_m;
  } else if (!(fast_margin_m >= 0.0 && fast_margin_m < 0.1)) {
    s << "CollisionCheckerConfig: fast_margin_m must be in [0, 0.1), got " << fast_margin_m;
  } else if (!(motion_step_fraction > 0.0 && motion_step_fraction <= 1.0)) {
    s << "CollisionCheckerConfig: motion_step_fraction must be in (0, 1], got "
      << motion_step_fraction;
  } else if (!(self_always_fraction > 0.0 && self_always_fraction <= 1.0)) {
    s << "CollisionCheckerConfig: self_always_fraction must be in (0, 1], got "
      << self_always_fraction;
  } else if (self_samples < 0) {
    s << "CollisionCheckerConfig: self_samples must be >= 0, got " << self_samples;
  } else if (!std::isfinite(table_z_m) || !std::isfinite(floor_z_m)) {
    s << "CollisionCheckerConfig: table_z_m and floor_z_m must be finite, got " << table_z_m << ", "
      << floor_z_m;
  } else if (std::isnan(obstacle_min_cost)) {
    s << "CollisionCheckerConfig: obstacle_min_cost is NaN";
  } else {
    return;
  }
  throw Error(s.str());
}

const char* toString(Contact contact) noexcept {
  switch (contact) {
    case Contact::kNone:
      return "none";
    case Contact::kWorkcell:
      return "workcell";
    case Contact::kSelf:
      return "self";
    case Contact::kMap:
      return "map";
  }
  return "?";
}

struct CollisionChecker::Impl {
  const RobotModel* model = nullptr;
  CollisionCheckerConfig config;
  SweepBound sweep;
  detail::VoxelRegion region;
  std::vector<std::uint8_t> obstacle;  // per region cell
  std::vector<float> gap;              // lower bound to the nearest obstacle voxel
  std::vector<kernels::VoxelKey> obstacle_keys;
  std::vector<std::pair<int, int>> self_pairs;
  std::vector<int> bodies;
  MotionRadii motion_radii;  // set with self_pairs
  double max_step_m = 0.025;

  // FCL, built on first use.
  mutable std::once_flag fcl_once;
  mutable std::shared_ptr<fcl::OcTreed> fcl_tree;
  std::vector<std::shared_ptr<fcl::Capsuled>> fcl_capsules;
  std::vector<std::shared_ptr<fcl::Capsuled>> fcl_map_capsules;  // + map_clearance_m

  Impl(const RobotModel& m, const CollisionCheckerConfig& c)
      : model(&m), config(c), sweep(m, c.padding_m), bodies(sweep.capsuleBodies()) {}

  void posed(const Eigen::VectorXd& q, Scratch& s) const {
    model->forwardKinematics(q, s.poses);
    model->collisionCapsules(s.poses, config.padding_m, s.capsules);
  }

  bool capsuleNearObstacleBox(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                              double r) const noexcept {
    const double res = region.resolution();
    const Eigen::Vector3d lo = a.cwiseMin(b).array() - r;
    const Eigen::Vector3d hi = a.cwiseMax(b).array() + r;
    const kernels::VoxelKey klo = kernels::pointToKey(lo, region.invResolution());
    const kernels::VoxelKey khi = kernels::pointToKey(hi, region.invResolution());
    const double half_diag = 0.5 * std::sqrt(3.0) * res;
    for (int z = klo.z; z <= khi.z; ++z) {
      for (int y = klo.y; y <= khi.y; ++y) {
        for (int x = klo.x; x <= khi.x; ++x) {
          const std::int64_t i = region.index({x, y, z});
          if (i < 0 || !obstacle[static_cast<std::size_t>(i)]) continue;
          const Eigen::Vector3d blo(x * res, y * res, z * res);
          const Eigen::Vector3d centre = blo.array() + 0.5 * res;
          const double dc = kernels::pointSegmentDistance(centre, a, b);
          if (dc <= r) return true;
          if (dc - half_diag > r) continue;
          const Eigen::Vector3d bhi = blo.array() + res;
          if (segmentBoxDistanceSq(a, b, blo, bhi) <= r * r) return true;
        }
      }
    }
    return false;
  }

  // With `clearance`, on no hit: a lower bound on how much farther than r every point of the
  // axis is from every obstacle voxel (0 where the exact test decided).
  bool capsuleHitsMapFast(const kernels::CapsuleD& c, double* clearance) const noexcept {
    const double r = c.radius + config.fast_margin_m;
    double margin = std::numeric_limits<double>::infinity();
    const Eigen::Vector3d d = c.b - c.a;
    const double len = d.norm();
    const int n = std::max(1, static_cast<int>(std::ceil(len / region.resolution())));
    const double spacing = len / n;
    for (int k = 0; k <= n; ++k) {
      const double t = static_cast<double>(k) / n;
      const Eigen::Vector3d x = c.a + t * d;
      const std::int64_t i = region.indexOf(x);
      if (i < 0) return true;  // cannot happen inside the reach bound; stay conservative
      if (obstacle[static_cast<std::size_t>(i)]) return true;
      // The axis within half a spacing of x is at least gap − spacing/2 from every voxel.
      const double far = static_cast<double>(gap[static_cast<std::size_t>(i)]) - 0.5 * spacing;
      if (far > r) {
        margin = std::min(margin, far - r);
        continue;
      }
      const double t0 = std::max(0.0, t - 0.5 / n), t1 = std::min(1.0, t + 0.5 / n);
      if (capsuleNearObstacleBox(c.a + t0 * d, c.a + t1 * d, r)) return true;
      margin = 0.0;
    }
    if (clearance != nullptr) *clearance = margin;
    return false;
  }

  // With `clearance`, when free: its margins (see Clearance).
  Contact checkFast(const std::vector<kernels::CapsuleD>& caps,
                    Clearance* clearance) const noexcept {
    const double m = config.fast_margin_m;
    const double inf = std::numeric_limits<double>::infinity();
    if (clearance != nullptr) {
      clearance->map.assign(caps.size(), inf);
      clearance->height.assign(caps.size(), inf);
      clearance->pair.assign(self_pairs.size(), inf);
    }
    if (config.check_workcell) {
      for (std::size_t i = 0; i < caps.size(); ++i) {
        const double zmin = std::min(caps[i].a.z(), caps[i].b.z()) - caps[i].radius;
        const double solid_z =
            bodies[i] > 0 ? std::max(config.floor_z_m, config.table_z_m) : config.floor_z_m;
        if (zmin <= solid_z + m) return Contact::kWorkcell;
        if (clearance != nullptr) clearance->height[i] = zmin - (solid_z + m);
      }
    }
    if (config.check_self) {
      for (std::size_t p = 0; p < self_pairs.size(); ++p) {
        const auto [i, j] = self_pairs[p];
        const double dist = kernels::capsuleCapsuleDistance(caps[static_cast<std::size_t>(i)],
                                                            caps[static_cast<std::size_t>(j)]);
        if (dist <= m) return Contact::kSelf;
        if (clearance != nullptr) clearance->pair[p] = dist - m;
      }
    }
    if (!obstacle_keys.empty()) {
      for (std::size_t i = 0; i < caps.size(); ++i) {
        kernels::CapsuleD c = caps[i];
        c.radius += config.map_clearance_m;
        if (capsuleHitsMapFast(c, clearance != nullptr ? &clearance->map[i] : nullptr)) {
          return Contact::kMap;
        }
      }
    }
    return Contact::kNone;
  }

  // The number of further (or earlier) motion steps that a free state with these margins is
  // certain to stay free for, each step moving by at most `step`.
  static int freeSteps(const Clearance& clr, const Clearance& step) noexcept {
    // Slack for rounding in the margins and the bounds, metres.
    constexpr double kSlack = 1e-9;
    double j = std::numeric_limits<double>::infinity();
    const auto limit = [&](const std::vector<double>& margin, const std::vector<double>& per_step) {
      for (std::size_t i = 0; i < margin.size(); ++i) {
        if (per_step[i] > 0.0) j = std::min(j, (margin[i] - kSlack) / per_step[i]);
      }
    };
    limit(clr.map, step.map);
    limit(clr.height, step.height);
    limit(clr.pair, step.pair);
    if (!(j > 0.0)) return 0;
    return j >= 1e7 ? 10000000 : static_cast<int>(std::floor(j));
  }

  // The fast path's motion check of the states q0 + (k/n)(q1 − q0), k = 1..n, with the same
  // answer as checking each (see motionFree), but a state that the margins of a checked state
  // prove free (freeSteps) is not checked itself. The end state first, then q0 for its
  // margins, then the rest by bisection, so that a blocked motion is found early. With
  // `last_free`, on a collision also (k − 1)/n for the first colliding k.
  bool motionFreeFast(const Eigen::VectorXd& q0, const Eigen::VectorXd& q1, int n,
                      double* last_free) const {
    Scratch& s = scratch();
    const Eigen::VectorXd dq = q1 - q0;
    const auto perStep = [&](const std::vector<std::vector<double>>& radii,
                             std::vector<double>& out) {
      out.assign(radii.size(), 0.0);
      for (std::size_t i = 0; i < radii.size(); ++i) {
        double d = 0.0;
        for (std::size_t j = 0; j < radii[i].size(); ++j) {
          d += radii[i][j] * std::abs(dq(static_cast<Eigen::Index>(j)));
        }
        out[i] = d / n;
      }
    };
    perStep(motion_radii.capsule, s.step.map);
    perStep(motion_radii.height, s.step.height);
    perStep(motion_radii.pair, s.step.pair);
    // State k checked: the number of states after (and before) it proven free, −1 if it
    // collides. k = 0 and k = n are q0 and q1 themselves, as in the plain check.
    const auto probe = [&](int k) {
      if (k == 0) {
        posed(q0, s);
      } else if (k == n) {
        posed(q1, s);
      } else {
        s.q = q0 + (static_cast<double>(k) / n) * dq;
        posed(s.q, s);
      }
      if (checkFast(s.capsules, &s.clearance) != Contact::kNone) return -1;
      return freeSteps(s.clearance, s.step);
    };
    // The first colliding state up to `known`, which collides: in order, from q0's margins.
    const auto firstCollision = [&](int known) {
      int k = 1 + std::max(probe(0), 0);
      while (k < known) {
        const int j = probe(k);
        if (j < 0) return k;
        k += j + 1;
      }
      return known;
    };
    const auto blocked = [&](int k) {
      if (last_free != nullptr) *last_free = static_cast<double>(firstCollision(k) - 1) / n;
      return false;
    };
    const int j1 = probe(n);
    if (j1 < 0) return blocked(n);
    int lo = 1;
    const int hi = n - 1 - j1;
    if (hi > lo) lo += std::max(probe(0), 0);  // q0 is not required to be free
    s.intervals.clear();
    if (lo <= hi) s.intervals.emplace_back(lo, hi);
    for (std::size_t next = 0; next < s.intervals.size(); ++next) {
      const auto [a, b] = s.intervals[next];
      const int mid = a + (b - a) / 2;
      const int j = probe(mid);
      if (j < 0) return blocked(mid);
      if (a <= mid - j - 1) s.intervals.emplace_back(a, mid - j - 1);
      if (mid + j + 1 <= b) s.intervals.emplace_back(mid + j + 1, b);
    }
    return true;
  }

  void buildFcl() const {
    auto tree = std::make_shared<octomap::OcTree>(region.resolution());
    for (const auto& k : obstacle_keys) {
      const octomap::OcTreeKey ok(static_cast<octomap::key_type>(k.x + kernels::kOctomapKeyOffset),
                                  static_cast<octomap::key_type>(k.y + kernels::kOctomapKeyOffset),
                                  static_cast<octomap::key_type>(k.z + kernels::kOctomapKeyOffset));
      tree->updateNode(ok, true, true);
    }
    tree->updateInnerOccupancy();
    fcl_tree = std::make_shared<fcl::OcTreed>(std::shared_ptr<const octomap::OcTree>(tree));
  }

  Contact checkFcl(const std::vector<kernels::CapsuleD>& caps) const {
    std::call_once(fcl_once, [this] { buildFcl(); });
    std::vector<fcl::CollisionObjectd> objects;
    objects.reserve(caps.size());
    for (std::size_t i = 0; i < caps.size(); ++i) {
      objects.emplace_back(fcl_capsules[i], capsuleTransform(caps[i]));
    }
    fcl::CollisionRequestd request;
    auto collides = [&](const fcl::CollisionObjectd& x, const fcl::CollisionObjectd& y) {
      fcl::CollisionResultd result;
      return fcl::collide(&x, &y, request, result) > 0;
    };
    if (config.check_workcell) {
      const fcl::CollisionObjectd floor(
          std::make_shared<fcl::Halfspaced>(Eigen::Vector3d::UnitZ(), config.floor_z_m));
      const fcl::CollisionObjectd table(
          std::make_shared<fcl::Halfspaced>(Eigen::Vector3d::UnitZ(), config.table_z_m));
      for (std::size_t i = 0; i < objects.size(); ++i) {
        if (collides(objects[i], floor)) return Contact::kWorkcell;
        if (bodies[i] > 0 && collides(objects[i], table)) return Contact::kWorkcell;
      }
    }
    if (config.check_self) {
      for (const auto& [i, j] : self_pairs) {
        if (collides(objects[static_cast<std::size_t>(i)], objects[static_cast<std::size_t>(j)])) {
          return Contact::kSelf;
        }
      }
    }
    if (!obstacle_keys.empty()) {
      const fcl::CollisionObjectd octree(fcl_tree, fcl::Transform3d::Identity());
      for (std::size_t i = 0; i < caps.size(); ++i) {
        const fcl::CollisionObjectd o(fcl_map_capsules[i], capsuleTransform(caps[i]));
        if (collides(o, octree)) return Contact::kMap;
      }
    }
    return Contact::kNone;
  }
};

CollisionChecker::CollisionChecker(const RobotModel& model, const engine::MapReader& map,
                                   const CollisionCheckerConfig& config) {
  config.validate();
  impl_ = std::make_unique<Impl>(model, config);
  Impl& m = *impl_;
  const double res = map.resolution();
  m.max_step_m = config.motion_step_fraction * res;

  // A cube around the base holding every capsule point in any configuration.
  const auto poses0 = model.forwardKinematics(Eigen::VectorXd::Zero(model.numJoints()));
  std::vector<double> chain(poses0.size(), 0.0);  // Σ link offsets from the root
  for (std::size_t l = 1; l < poses0.size(); ++l) {
    chain[l] = chain[l - 1] + (poses0[l].translation() - poses0[l - 1].translation()).norm();
  }
  double reach = 0.0;
  for (const LinkCapsule& lc : model.collisionModel()) {
    reach =
        std::max(reach, chain[static_cast<std::size_t>(lc.link)] +
                            std::max(lc.capsule.a.norm(), lc.capsule.b.norm()) + lc.capsule.radius);
  }
  reach += config.padding_m + config.map_clearance_m + config.fast_margin_m + 2.0 * res;
  m.region = detail::VoxelRegion(reach, res);

  // Obstacle voxels.
  m.obstacle.assign(m.region.cellCount(), 0);
  auto mark = [&](const kernels::VoxelKey& k) {
    const std::int64_t i = m.region.index(k);
    if (i < 0 || m.obstacle[static_cast<std::size_t>(i)]) return;
    m.obstacle[static_cast<std::size_t>(i)] = 1;
    m.obstacle_keys.push_back(k);
  };
  if (config.occupied_now_obstacles) {
    for (const auto& k : map.occupiedNowKeys()) mark(k);
  }
  if (config.obstacle_min_cost <= 1.0f) {
    std::vector<kernels::CapsuleD> keep;
    for (const auto& q : config.keep_free_configurations) {
      for (const auto& c : model.collisionCapsules(q, config.padding_m)) keep.push_back(c);
    }
    map.forEachCosted([&](const kernels::VoxelKey& k, float c) {
      if (!(c >= config.obstacle_min_cost)) return;
      const Eigen::Vector3d centre = kernels::keyToPoint(k, res);
      for (const auto& cap : keep) {
        if (kernels::capsulePointDistance(cap, centre) <= res * 1.8) return;
      }
      mark(k);
    });
  }
  m.gap = detail::gapField(m.region, m.obstacle, kGapRadiusCells);

  // FCL geometry of every capsule (constant in its link frame).
  for (const LinkCapsule& lc : model.collisionModel()) {
    m.fcl_map_capsules.push_back(std::make_shared<fcl::Capsuled>(
        lc.capsule.radius + config.padding_m + config.map_clearance_m,
        (lc.capsule.b - lc.capsule.a).norm()));
    m.fcl_capsules.push_back(std::make_shared<fcl::Capsuled>(lc.capsule.radius + config.padding_m,
                                                             (lc.capsule.b - lc.capsule.a).norm()));
  }

  // Self-collision pairs: non-adjacent bodies, minus the pairs in contact almost always.
  const int nc = static_cast<int>(model.collisionModel().size());
  std::vector<std::pair<int, int>> candidates;
  for (int i = 0; i < nc; ++i) {
    for (int j = i + 1; j < nc; ++j) {
      if (std::abs(m.bodies[static_cast<std::size_t>(i)] - m.bodies[static_cast<std::size_t>(j)]) >
          1) {
        candidates.emplace_back(i, j);
      }
    }
  }
  std::vector<int> hits(candidates.size(), 0);
  std::mt19937 rng(12345);
  Scratch& s = scratch();
  Eigen::VectorXd q(model.numJoints());
  for (int n = 0; n < config.self_samples; ++n) {
    for (int j = 0; j < model.numJoints(); ++j) {
      const auto& lim = model.limits()[static_cast<std::size_t>(j)];
      const double lo = std::isfinite(lim.position_min) ? lim.position_min : -M_PI;
      const double hi = std::isfinite(lim.position_max) ? lim.position_max : M_PI;
      q(j) = std::uniform_real_distribution<double>(lo, hi)(rng);
    }
    m.posed(q, s);
    for (std::size_t p = 0; p < candidates.size(); ++p) {
      const auto [i, j] = candidates[p];
      if (kernels::capsuleCapsuleDistance(s.capsules[static_cast<std::size_t>(i)],
                                          s.capsules[static_cast<std::size_t>(j)]) <=
          config.fast_margin_m) {
        ++hits[p];
      }
    }
  }
  for (std::size_t p = 0; p < candidates.size(); ++p) {
    if (config.self_samples == 0 ||
        hits[p] < config.self_always_fraction * static_cast<double>(config.self_samples)) {
      m.self_pairs.push_back(candidates[p]);
    }
  }
  m.motion_radii = motionRadii(model, config.padding_m, m.bodies, m.self_pairs);
}

CollisionChecker::~CollisionChecker() = default;
CollisionChecker::CollisionChecker(CollisionChecker&&) noexcept = default;
CollisionChecker& CollisionChecker::operator=(CollisionChecker&&) noexcept = default;

Contact CollisionChecker::check(const Eigen::VectorXd& q, CheckerBackend backend) const {
  Scratch& s = scratch();
  impl_->posed(q, s);
  return backend == CheckerBackend::kFast ? impl_->checkFast(s.capsules, nullptr)
                                          : impl_->checkFcl(s.capsules);
}

int CollisionChecker::motionSteps(const Eigen::VectorXd& q0,
                                  const Eigen::VectorXd& q1) const noexcept {
  return impl_->sweep.steps(q0, q1, impl_->max_step_m);
}

bool CollisionChecker::motionFree(const Eigen::VectorXd& q0, const Eigen::VectorXd& q1,
                                  CheckerBackend backend) const {
  if (backend == CheckerBackend::kFast)
    return impl_->motionFreeFast(q0, q1, motionSteps(q0, q1), nullptr);
  double unused = 0.0;
  return motionFree(q0, q1, unused, backend);
}

bool CollisionChecker::motionFree(const Eigen::VectorXd& q0, const Eigen::VectorXd& q1,
                                  double& last_free_fraction, CheckerBackend backend) const {
  const int n = motionSteps(q0, q1);
  if (backend == CheckerBackend::kFast) {
    if (!impl_->motionFreeFast(q0, q1, n, &last_free_fraction)) return false;
    last_free_fraction = 1.0;
    return true;
  }
  // FCL, the reference: every state, the endpoint first (a blocked goal fails fast), then in
  // order, so last_free_fraction is exact.
  Eigen::VectorXd q(q0.size());
  if (check(q1, backend) != Contact::kNone) {
    for (int k = 1; k < n; ++k) {
      q = q0 + (static_cast<double>(k) / n) * (q1 - q0);
      if (check(q, backend) != Contact::kNone) {
        last_free_fraction = static_cast<double>(k - 1) / n;
        return false;
      }
    }
    last_free_fraction = static_cast<double>(n - 1) / n;
    return false;
  }
  for (int k = 1; k < n; ++k) {
    q = q0 + (static_cast<double>(k) / n) * (q1 - q0);
    if (check(q, backend) != Contact::kNone) {
      last_free_fraction = static_cast<double>(k - 1) / n;
      return false;
    }
  }
  last_free_fraction = 1.0;
  return true;
}

std::size_t CollisionChecker::obstacleVoxelCount() const noexcept {
  return impl_->obstacle_keys.size();
}
const std::vector<std::pair<int, int>>& CollisionChecker::selfPairs() const noexcept {
  return impl_->self_pairs;
}
const SweepBound& CollisionChecker::sweepBound() const noexcept { return impl_->sweep; }
double CollisionChecker::resolution() const noexcept { return impl_->region.resolution(); }
const CollisionCheckerConfig& CollisionChecker::config() const noexcept { return impl_->config; }
const RobotModel& CollisionChecker::model() const noexcept { return *impl_->model; }

}  // namespace dangermap::planners
