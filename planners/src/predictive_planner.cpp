#include "dangermap/planners/predictive_planner.hpp"

#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <deque>
#include <limits>
#include <mutex>
#include <random>
#include <sstream>

#include "dangermap/error.hpp"
#include "ompl_rrt.hpp"
#include "path_smoothing.hpp"

namespace dangermap::planners {

namespace {
using Clock = std::chrono::steady_clock;
double since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}
double threadCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

// Rotation angle between two orientations.
double rotationAngle(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle();
}
}  // namespace

void seedOmpl(std::uint32_t seed) {
  static std::once_flag once;
  std::call_once(once, [seed] {
    ompl::msg::setLogLevel(ompl::msg::LOG_WARN);
    ompl::RNG::setSeed(seed == 0 ? 1u : seed);
  });
}

const char* toString(PlanStatus status) noexcept {
  switch (status) {
    case PlanStatus::kSuccess:
      return "success";
    case PlanStatus::kStartInCollision:
      return "start_in_collision";
    case PlanStatus::kStartOutOfLimits:
      return "start_out_of_limits";
    case PlanStatus::kGoalUnreachable:
      return "goal_unreachable";
    case PlanStatus::kGoalOutOfLimits:
      return "goal_out_of_limits";
    case PlanStatus::kGoalInCollision:
      return "goal_in_collision";
    case PlanStatus::kNoSolution:
      return "no_solution";
  }
  return "?";
}

void PlannerConfig::validate() const {
  std::ostringstream s;
  if (!(planning_time_s > 0.0 && planning_time_s <= 600.0)) {
    s << "PlannerConfig: planning_time_s must be in (0, 600], got " << planning_time_s;
  } else if (planning_attempts < 1) {
    s << "PlannerConfig: planning_attempts must be >= 1, got " << planning_attempts;
  } else if (max_solutions < 1) {
    s << "PlannerConfig: max_solutions must be >= 1, got " << max_solutions;
  } else if (!(range_rad > 0.0)) {
    s << "PlannerConfig: range_rad must be > 0, got " << range_rad;
  } else if (!(avoid_run_time_s > 0.0)) {
    s << "PlannerConfig: avoid_run_time_s must be > 0, got " << avoid_run_time_s;
  } else if (shortcut_attempts < 0) {
    s << "PlannerConfig: shortcut_attempts must be >= 0, got " << shortcut_attempts;
  } else if (shortcut_patience < 0) {
    s << "PlannerConfig: shortcut_patience must be >= 0, got " << shortcut_patience;
  } else if (screening_shortcut_attempts < 0) {
    s << "PlannerConfig: screening_shortcut_attempts must be >= 0, got "
      << screening_shortcut_attempts;
  } else if (!(position_tolerance_m > 0.0) || !(orientation_tolerance_rad > 0.0)) {
    s << "PlannerConfig: tolerances must be > 0, got " << position_tolerance_m << " m, "
      << orientation_tolerance_rad << " rad";
  } else {
    for (float level : avoid_cost_levels) {
      if (!(level > 0.0f && level <= 1.0f)) {
        s << "PlannerConfig: avoid_cost_levels must be in (0, 1], got " << level;
        throw Error(s.str());
      }
    }
    collision.validate();
    cost.validate();
    search_cost.validate();
    return;
  }
  throw Error(s.str());
}

double jointPathLength(const JointPath& path) noexcept {
  double l = 0.0;
  for (std::size_t i = 1; i < path.size(); ++i) l += (path[i] - path[i - 1]).norm();
  return l;
}

namespace {
// The least exact Eq. 4 among the smoothed solutions, each kept only if not above its raw
// path (else the raw path replaces it): sets result.cost and result.solution_costs and returns
// its index. Solutions are taken least search value first; each is evaluated only while it
// can still be the least (TrajectoryCost::pathCostWithin), so a solution that cannot gets a
// lower bound above the least as its solution cost. solutions[0]'s raw cost is `first_raw`.
std::size_t pickLeastExactCost(const TrajectoryCost& cost, const std::vector<JointPath>& solutions,
                               const CostSplit& first_raw,
                               std::vector<detail::PathShortcutter>& smoothed, PlanResult& result) {
  std::vector<std::size_t> order(smoothed.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return smoothed[a].value() < smoothed[b].value();
  });
  const double inf = std::numeric_limits<double>::infinity();
  std::size_t best = order.front();
  CostSplit best_cost{inf, 0.0};
  result.solution_costs.assign(smoothed.size(), inf);
  for (std::size_t i : order) {
    double smoothed_at_least = inf;
    const std::optional<CostSplit> s =
        cost.pathCostWithin(smoothed[i].path(), best_cost.total(), &smoothed_at_least);
    // The raw path matters only where it is below the smoothed one (or, with the smoothed
    // one above the least so far, below the least).
    const double raw_bound = s ? s->total() : best_cost.total();
    double raw_at_least = inf;
    std::optional<CostSplit> raw;
    if (i == 0) {
      if (first_raw.total() <= raw_bound) raw = first_raw;
      raw_at_least = first_raw.total();
    } else {
      raw = cost.pathCostWithin(solutions[i], raw_bound, &raw_at_least);
    }
    std::optional<CostSplit> kept = s;
    if (raw && (!s || raw->total() < s->total())) {
      kept = raw;
      smoothed[i].path() = solutions[i];
    }
    if (!kept) {
      result.solution_costs[i] = std::min(smoothed_at_least, raw_at_least);
      continue;
    }
    result.solution_costs[i] = kept->total();
    if (kept->total() < best_cost.total()) {
      best = i;
      best_cost = *kept;
    }
  }
  result.cost = best_cost;
  return best;
}
}  // namespace

struct PredictivePlanner::Impl {
  const RobotModel* model;
  PlannerConfig config;
  CollisionChecker checker;
  std::vector<CollisionChecker> avoid_checkers;
  TrajectoryCost cost;
  TrajectoryCost search_cost;  // the shortcut search's estimate of Eq. 4
  std::mt19937 rng;
  std::uint32_t queries = 0;  // plan() calls so far (part of each run's sampler seed)
  engine::Snapshot map_copy;  // for the per-query danger-avoiding checkers

  Impl(const RobotModel& m, const engine::MapReader& map, const PlannerConfig& c)
      : model(&m),
        config(c),
        checker(m, map, c.collision),
        cost(m, map, c.cost),
        search_cost(m, map, c.search_cost),
        rng(c.seed),
        map_copy(map, 0) {
    if (c.danger_objective) {
      for (float level : c.avoid_cost_levels) {
        CollisionCheckerConfig cc = c.collision;
        cc.obstacle_min_cost = level;
        avoid_checkers.emplace_back(m, map, cc);
      }
    }
  }

  // The shortcut search's objective: the coarse estimate of Eq. 4, or joint path length
  // (sampled like Eq. 4).
  detail::EdgeObjective objective() const {
    detail::EdgeObjective o;
    const TrajectoryCost* c = config.danger_objective ? &search_cost : &cost;
    o.steps = [c](const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
      return c->motionSteps(a, b);
    };
    if (config.danger_objective) {
      o.within = [c](const Eigen::VectorXd& a, const Eigen::VectorXd& b, double bound,
                     std::vector<double>& cumulative) {
        return c->motionCostWithin(a, b, bound, &cumulative);
      };
      o.lower_bound = [c](const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
        return c->motionCostLowerBound(a, b);
      };
    } else {
      o.within = [c](const Eigen::VectorXd& a, const Eigen::VectorXd& b, double,
                     std::vector<double>& cumulative) {
        const int n = c->motionSteps(a, b);
        const double length = (b - a).norm();
        cumulative.resize(static_cast<std::size_t>(n) + 1);
        for (int k = 0; k < n; ++k) cumulative[static_cast<std::size_t>(k)] = length * k / n;
        cumulative.back() = length;
        return length;
      };
      o.lower_bound = [](const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
        return (b - a).norm();
      };
    }
    return o;
  }
};

PredictivePlanner::PredictivePlanner(const RobotModel& model, const engine::MapReader& map,
                                     const PlannerConfig& config) {
  config.validate();
  seedOmpl(config.seed);
  impl_ = std::make_unique<Impl>(model, map, config);
}
PredictivePlanner::~PredictivePlanner() = default;
PredictivePlanner::PredictivePlanner(PredictivePlanner&&) noexcept = default;
PredictivePlanner& PredictivePlanner::operator=(PredictivePlanner&&) noexcept = default;

const CollisionChecker& PredictivePlanner::checker() const noexcept { return impl_->checker; }
const TrajectoryCost& PredictivePlanner::cost() const noexcept { return impl_->cost; }
const PlannerConfig& PredictivePlanner::config() const noexcept { return impl_->config; }

PlanResult PredictivePlanner::plan(const Eigen::VectorXd& start, const PlanningGoal& goal) {
  Impl& m = *impl_;
  const RobotModel& model = *m.model;
  const PlannerConfig& cfg = m.config;
  const int n = model.numJoints();
  if (start.size() != n || (goal.joints && goal.joints->size() != n)) {
    std::ostringstream s;
    s << "PredictivePlanner::plan: joint vectors must have " << n << " entries, got start "
      << start.size() << (goal.joints ? ", goal " + std::to_string(goal.joints->size()) : "");
    throw Error(s.str());
  }
  PlanResult result;
  const auto t0 = Clock::now();
  if (!start.allFinite() || !model.withinLimits(start, 1e-9)) {
    result.status = PlanStatus::kStartOutOfLimits;
    return result;
  }
  if (!m.checker.isFree(start)) {
    result.status = PlanStatus::kStartInCollision;
    return result;
  }
  // Goal configurations.
  std::vector<Eigen::VectorXd> goals;
  if (goal.joints) {
    if (!goal.joints->allFinite() || !model.withinLimits(*goal.joints, 1e-9)) {
      result.status = PlanStatus::kGoalOutOfLimits;
      return result;
    }
    goals.push_back(*goal.joints);
  } else {
    if (!model.hasAnalyticIk()) throw Error("PredictivePlanner::plan: pose goal needs a UR arm");
    for (const auto& sol : model.inverseKinematics(goal.pose, start)) {
      const auto q = model.nearestSolution({sol}, start).value_or(sol);
      const Eigen::Isometry3d T = model.toolPose(q);
      if ((T.translation() - goal.pose.translation()).norm() > cfg.position_tolerance_m ||
          rotationAngle(T.linear(), goal.pose.linear()) > cfg.orientation_tolerance_rad) {
        continue;
      }
      bool dup = false;
      for (const auto& g : goals) dup = dup || (g - q).norm() < 1e-6;
      if (!dup) goals.push_back(q);
    }
    if (goals.empty()) {
      result.status = PlanStatus::kGoalUnreachable;
      return result;
    }
  }
  std::vector<Eigen::VectorXd> free_goals;
  for (const auto& g : goals) {
    if (m.checker.isFree(g)) free_goals.push_back(g);
  }
  if (free_goals.empty()) {
    result.status = PlanStatus::kGoalInCollision;
    return result;
  }

  // Collect up to K solutions within the budget.
  std::vector<JointPath> solutions;
  CostSplit first_raw_cost;
  int failures = 0;
  std::size_t avoid_next = 0;
  std::deque<CollisionChecker> query_avoid;
  std::vector<const CollisionChecker*> query_level(m.avoid_checkers.size(), nullptr);
  std::vector<int> level_failures(m.avoid_checkers.size(), 0);
  const std::uint32_t query = m.queries++;
  for (int run = 0;
       static_cast<int>(solutions.size()) < cfg.max_solutions && failures < cfg.planning_attempts;
       ++run) {
    const double left = cfg.planning_time_s - since(t0);
    if (left <= 0.0) break;
    const CollisionChecker* checker = &m.checker;
    detail::RrtRunSettings run_settings;
    run_settings.range_rad = cfg.range_rad;
    run_settings.time_s = left;
    std::seed_seq seq{cfg.seed, query, static_cast<std::uint32_t>(run)};
    seq.generate(&run_settings.seed, &run_settings.seed + 1);
    std::vector<Eigen::VectorXd> run_goals = free_goals;
    std::size_t level = 0;
    if (!solutions.empty() && !m.avoid_checkers.empty() && run % 3 != 0) {
      level = avoid_next++ % m.avoid_checkers.size();
      const CollisionChecker* avoid = &m.avoid_checkers[level];
      bool inside = !avoid->isFree(start);
      for (const auto& g : free_goals) inside = inside || !avoid->isFree(g);
      if (inside && query_level[level] != nullptr) {
        avoid = query_level[level];
      } else if (inside) {
        // Start or goal in danger: that danger cannot be avoided, the rest can.
        CollisionCheckerConfig cc = cfg.collision;
        cc.obstacle_min_cost = cfg.avoid_cost_levels[level];
        cc.keep_free_configurations = free_goals;
        cc.keep_free_configurations.push_back(start);
        query_avoid.emplace_back(model, m.map_copy, cc);
        avoid = query_level[level] = &query_avoid.back();
      }
      std::vector<Eigen::VectorXd> g2;
      for (const auto& g : free_goals) {
        if (avoid->isFree(g)) g2.push_back(g);
      }
      if (!avoid->isFree(start) || g2.empty()) continue;
      checker = avoid;
      run_goals = std::move(g2);
      // CPU time, not wall time: on a loaded machine a danger-avoiding run still searches as
      // long. Each failure at a level doubles the next run's limit (up to 8×), for ways round
      // that are narrow, e.g. out of a start or goal inside the danger.
      run_settings.cpu_time_s =
          cfg.avoid_run_time_s * static_cast<double>(1 << std::min(level_failures[level], 3));
    }
    const auto tr = Clock::now();
    auto path = detail::solveRrtConnect(*checker, start, run_goals, run_settings);
    result.planning_s += since(tr);
    if (!path) {
      // A danger-avoiding run may fail where the danger blocks every way round.
      if (checker == &m.checker) {
        ++failures;
      } else {
        ++level_failures[level];
      }
      continue;
    }
    if (solutions.empty()) {
      result.first_solution_s = since(t0);
      result.first_solution_cost = first_raw_cost = m.cost.pathCost(*path);
    }
    solutions.push_back(std::move(*path));
  }
  result.solutions = static_cast<int>(solutions.size());
  if (solutions.empty()) {
    result.status = PlanStatus::kNoSolution;
    return result;
  }

  // Smooth: a few shortcuts on every solution, the rest of the attempts and the direct
  // motion on the one the search rates least. With the danger objective the search runs on
  // the coarse estimate of Eq. 4 (search_cost); each smoothed path is then kept only if its
  // exact cost is not above its raw path's (else the raw path is), and the least exact one is
  // returned (pickLeastExactCost).
  const auto ts = Clock::now();
  const double ts_cpu = threadCpuSeconds();
  const detail::EdgeObjective objective = m.objective();
  std::vector<detail::PathShortcutter> smoothed;
  smoothed.reserve(solutions.size());
  const int screening = std::min(cfg.screening_shortcut_attempts, cfg.shortcut_attempts);
  std::size_t best = 0;
  for (std::size_t i = 0; i < solutions.size(); ++i) {
    smoothed.emplace_back(solutions[i], m.checker, objective);
    smoothed.back().shortcutRandomly(screening, m.rng, cfg.shortcut_patience);
    if (smoothed[i].value() < smoothed[best].value()) best = i;
  }
  smoothed[best].shortcutRandomly(cfg.shortcut_attempts - screening, m.rng, cfg.shortcut_patience);
  smoothed[best].shortcutDirectly();
  if (cfg.danger_objective) {
    best = pickLeastExactCost(m.cost, solutions, first_raw_cost, smoothed, result);
  } else {
    for (std::size_t i = 0; i < smoothed.size(); ++i) {
      const CostSplit c = m.cost.pathCost(smoothed[i].path());
      result.solution_costs.push_back(c.total());
      if (i == best) result.cost = c;
    }
  }
  result.path = std::move(smoothed[best].path());
  // Then, if asked, the waypoints that buy no lower cost go (the arm stops at each inner
  // one): with the danger objective by the exact Eq. 4, which the shortcuts above only
  // estimated (they run on search_cost, and their partial shortcuts add waypoints), else by
  // joint length.
  if (cfg.remove_waypoints) {
    const auto motion_free = [&m](const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
      return m.checker.motionFree(a, b);
    };
    const auto eq4 = [&m](const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
      return m.cost.motionCost(a, b).total();
    };
    const auto joint_length = [](const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
      return (b - a).norm();
    };
    result.waypoints_removed =
        cfg.danger_objective
            ? detail::removeWaypointsNotRaisingValue(result.path, motion_free, eq4)
            : detail::removeWaypointsNotRaisingValue(result.path, motion_free, joint_length);
    if (result.waypoints_removed > 0) result.cost = m.cost.pathCost(result.path);
  }
  result.smoothing_s = since(ts);
  result.smoothing_cpu_s = threadCpuSeconds() - ts_cpu;
  result.joint_length_rad = jointPathLength(result.path);
  if (!goal.joints) {
    const Eigen::Isometry3d T = model.toolPose(result.path.back());
    result.tool_position_error_m = (T.translation() - goal.pose.translation()).norm();
    result.tool_orientation_error_rad = rotationAngle(T.linear(), goal.pose.linear());
  }
  result.status = PlanStatus::kSuccess;
  return result;
}

}  // namespace dangermap::planners
