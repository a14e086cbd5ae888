// Planning in the paper's workcell: dangermap's PredictivePlanner (fast collision path, K
// RRT-Connect solutions, Eq. 4 smoothing, least-cost pick) against plain OMPL RRT-Connect
// with an fcl::OcTree check and OMPL's PathSimplifier (MoveIt's approach), and against OMPL
// BiTRRT on the same danger (its path judged by Eq. 4). A static box blocks the direct motion; a
// band of danger (none, low 0.1, medium 0.5, high 0.999) lies across the way over it; start/goal
// pairs are drawn with a fixed seed. Prints a table and, last, one JSON line (null where a method
// solved nothing).
//
//   compare_planning [--problems-per-level N] [--tiny]
//
// --tiny: 2 problems per level and a 0.2 s BiTRRT cap, for CI. OMPL's RNG is seeded once
// per process (dangermap::planners::seedOmpl), so a run is repeatable up to timing effects.

#include <ompl/base/MotionValidator.h>
#include <ompl/base/OptimizationObjective.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/goals/GoalState.h>
#include <ompl/base/objectives/MechanicalWorkOptimizationObjective.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/PathSimplifier.h>
#include <ompl/geometric/planners/rrt/BiTRRT.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <string>

#include "dangermap/engine/danger_map.hpp"
#include "dangermap/planners/collision_checker.hpp"
#include "dangermap/planners/predictive_planner.hpp"
#include "dangermap/planners/trajectory_cost.hpp"
#include "perf_common.hpp"

namespace ob = ompl::base;
namespace og = ompl::geometric;
using namespace dangermap;
using planners::CheckerBackend;
using planners::CollisionChecker;
using planners::JointPath;
using planners::TrajectoryCost;

namespace {

template <typename F>
void forVoxels(engine::DangerMap& map, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi,
               F&& f) {
  const auto a = map.keyOf(lo), b = map.keyOf(hi);
  for (int z = a.z; z <= b.z; ++z)
    for (int y = a.y; y <= b.y; ++y)
      for (int x = a.x; x <= b.x; ++x) f(kernels::VoxelKey{x, y, z});
}

struct Level {
  std::string name;
  float cost;
};

struct MethodStats {
  int attempted = 0, solved = 0;
  std::vector<double> first_ms, total_ms, smooth_ms, smooth_cpu_ms, cost;
  std::vector<double> cost_danger;  // Eq. 4 cost on the danger problems
};

Eigen::VectorXd toEigen(const ob::State* s) {
  return Eigen::Map<const Eigen::VectorXd>(s->as<ob::RealVectorStateSpace::StateType>()->values, 6);
}

// Motions checked as dangermap's planner checks them (CollisionChecker::motionFree).
class CheckerMotionValidator : public ob::MotionValidator {
 public:
  CheckerMotionValidator(const ob::SpaceInformationPtr& si, const CollisionChecker& checker)
      : ob::MotionValidator(si), checker_(checker) {}
  bool checkMotion(const ob::State* a, const ob::State* b) const override {
    return checker_.motionFree(toEigen(a), toEigen(b));
  }
  bool checkMotion(const ob::State* a, const ob::State* b,
                   std::pair<ob::State*, double>& last_valid) const override {
    const Eigen::VectorXd qa = toEigen(a), qb = toEigen(b);
    double f = 0.0;
    if (checker_.motionFree(qa, qb, f)) return true;
    if (last_valid.first != nullptr) {
      const Eigen::VectorXd q = qa + f * (qb - qa);
      auto* v = last_valid.first->as<ob::RealVectorStateSpace::StateType>()->values;
      for (unsigned j = 0; j < 6; ++j) v[j] = q(j);
    }
    last_valid.second = f;
    return false;
  }

 private:
  const CollisionChecker& checker_;
};

// Joint space with the checker for states. Motions: OMPL's DiscreteMotionValidator at the
// half-voxel step for the largest lever arm, or (own_motions) the checker's own motion check,
// as dangermap's planner uses it, with OMPL's default resolution. For BiTRRT the resolution
// matters beyond motions: it only tries to connect its trees within 10 longest valid
// segments, 0.25 rad at the half-voxel step, and then hardly ever connected them.
ob::SpaceInformationPtr makeSpace(const planners::RobotModel& model,
                                  const CollisionChecker& checker, CheckerBackend backend,
                                  bool own_motions = false) {
  auto space = std::make_shared<ob::RealVectorStateSpace>(6);
  ob::RealVectorBounds b(6);
  for (unsigned j = 0; j < 6; ++j) {
    b.setLow(j, model.limits()[j].position_min);
    b.setHigh(j, model.limits()[j].position_max);
  }
  space->setBounds(b);
  auto si = std::make_shared<ob::SpaceInformation>(space);
  si->setStateValidityChecker([&checker, backend](const ob::State* s) {
    return checker.check(toEigen(s), backend) == planners::Contact::kNone;
  });
  if (own_motions) {
    si->setMotionValidator(std::make_shared<CheckerMotionValidator>(si, checker));
  } else {
    double rmax = 0.0;
    for (double r : checker.sweepBound().jointRadii()) rmax = std::max(rmax, r);
    const double step_rad = 0.5 * checker.resolution() / rmax;
    si->setStateValidityCheckingResolution(step_rad / space->getMaximumExtent());
  }
  si->setup();
  return si;
}

ob::ProblemDefinitionPtr makeProblem(const ob::SpaceInformationPtr& si, const Eigen::VectorXd& a,
                                     const Eigen::VectorXd& b) {
  auto pdef = std::make_shared<ob::ProblemDefinition>(si);
  ob::ScopedState<> s(si->getStateSpace()), g(si->getStateSpace());
  for (unsigned j = 0; j < 6; ++j) {
    s[j] = a(j);
    g[j] = b(j);
  }
  pdef->setStartAndGoalStates(s, g);
  return pdef;
}

JointPath toPath(const og::PathGeometric& p) {
  JointPath out;
  for (std::size_t i = 0; i < p.getStateCount(); ++i) out.push_back(toEigen(p.getState(i)));
  return out;
}

// BiTRRT is T-RRT grown from both ends: it plans on a cost map of states, and its transition
// test refuses a motion by the cost it climbs (the mechanical work, OMPL's
// MechanicalWorkOptimizationObjective). The map here is the body's danger (TrajectoryCost::
// stateDanger, the mean voxel cost at the Eq. 4 body points); its path is then judged by
// Eq. 4 like the others. (Eq. 4 itself as the motion cost, path length included, is not what
// the test is built for: every motion then costs more than the states' cost range, each
// accepted one cools the temperature by orders of magnitude, and the search stalls.)
class DangerWorkObjective : public ob::MechanicalWorkOptimizationObjective {
 public:
  DangerWorkObjective(const ob::SpaceInformationPtr& si, const TrajectoryCost& cost)
      : ob::MechanicalWorkOptimizationObjective(si), cost_(cost) {}
  ob::Cost stateCost(const ob::State* s) const override {
    return ob::Cost(cost_.stateDanger(toEigen(s)));
  }

 private:
  const TrajectoryCost& cost_;
};

// JSON number, null when not finite (a median over no solved problem).
std::string num(double v, int decimals = 4) {
  if (!std::isfinite(v)) return "null";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  return buf;
}

void print(const char* name, const MethodStats& m) {
  std::printf(
      "%-26s solved %3d/%3d  first %7.2f ms  best-of-K %7.2f ms  smoothing %7.2f ms  "
      "Eq.4 cost %.3f\n",
      name, m.solved, m.attempted, perf::median(m.first_ms), perf::median(m.total_ms),
      perf::median(m.smooth_ms), perf::median(m.cost));
}

std::string json(const MethodStats& m) {
  return "{\"success_rate\":" + num(m.attempted ? double(m.solved) / m.attempted : 0.0) +
         ",\"median_first_solution_ms\":" + num(perf::median(m.first_ms)) +
         ",\"median_best_of_k_ms\":" + num(perf::median(m.total_ms)) +
         ",\"median_smoothing_ms\":" + num(perf::median(m.smooth_ms)) +
         ",\"median_cost\":" + num(perf::median(m.cost)) + "}";
}

}  // namespace

int main(int argc, char** argv) {
  int per_level = 15;
  double bitrrt_cap_s = 1.0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--tiny") {
      per_level = 2;
      bitrrt_cap_s = 0.2;
    } else if (a == "--problems-per-level" && i + 1 < argc) {
      per_level = std::atoi(argv[++i]);
    } else {
      std::fprintf(stderr, "usage: %s [--problems-per-level N] [--tiny]\n", argv[0]);
      return 2;
    }
  }
  planners::seedOmpl(42);
  const auto model =
      planners::RobotModel::fromFile(std::string(DANGERMAP_SOURCE_DIR) + "/config/robots/ur5.urdf");
  const std::vector<Level> levels = {
      {"none", 0.0f}, {"low", 0.1f}, {"medium", 0.5f}, {"high", 0.999f}};
  std::mt19937 rng(2024);
  std::uniform_real_distribution<double> u(-1.0, 1.0);

  MethodStats ours, rrt_fcl, bitrrt;
  std::vector<double> ratio_vs_single;
  std::vector<double> fast_rate, fcl_rate;
  int problems = 0;
  for (const Level& level : levels) {
    engine::DangerMap map({});
    engine::FrameUpdate box;
    box.stamp_s = 1.0;
    forVoxels(map, {0.375, -0.075, 0.025}, {0.675, 0.075, 0.425},
              [&](const kernels::VoxelKey& k) { box.occupied.push_back(k); });
    map.apply(box);
    if (level.cost > 0.0f) {
      forVoxels(map, {0.225, -0.275, 0.525}, {0.925, 0.275, 0.725},
                [&](const kernels::VoxelKey& k) { map.setCost(k, level.cost, 1.0); });
    }
    planners::PredictivePlanner planner(model, map);
    const CollisionChecker& checker = planner.checker();
    const TrajectoryCost& cost = planner.cost();

    // Collision checks per second of both paths on the same configurations.
    {
      std::vector<Eigen::VectorXd> qs;
      for (int i = 0; i < 2000; ++i) {
        Eigen::VectorXd q(6);
        q << M_PI + 1.2 * u(rng), -1.3 + 0.6 * u(rng), 1.2 + 0.6 * u(rng), -1.6 + 0.6 * u(rng),
            -1.57 + 0.5 * u(rng), u(rng);
        qs.push_back(q);
      }
      std::vector<char> fast_hit(qs.size()), fcl_hit(qs.size());
      auto t0 = perf::Clock::now();
      for (std::size_t i = 0; i < qs.size(); ++i)
        fast_hit[i] = checker.check(qs[i]) != planners::Contact::kNone;
      fast_rate.push_back(qs.size() / (perf::msSince(t0) * 1e-3));
      t0 = perf::Clock::now();
      for (std::size_t i = 0; i < qs.size(); ++i)
        fcl_hit[i] = checker.check(qs[i], CheckerBackend::kFcl) != planners::Contact::kNone;
      fcl_rate.push_back(qs.size() / (perf::msSince(t0) * 1e-3));
      int missed = 0;  // fast free where FCL collides (must not happen)
      for (std::size_t i = 0; i < qs.size(); ++i) missed += fcl_hit[i] && !fast_hit[i];
      if (missed > 0) {
        std::fprintf(stderr, "fast path said free where FCL collides: %d configurations\n", missed);
      }
    }

    const auto si_fcl = makeSpace(model, checker, CheckerBackend::kFcl);
    const auto si_fast = makeSpace(model, checker, CheckerBackend::kFast, true);
    for (int p = 0; p < per_level; ++p) {
      Eigen::VectorXd a(6), b(6);
      do {
        a << M_PI - 0.8 + 0.25 * u(rng), -1.2 + 0.15 * u(rng), 1.2 + 0.15 * u(rng),
            -1.6 + 0.2 * u(rng), -1.57 + 0.2 * u(rng), 0.5 * u(rng);
        b << M_PI + 0.8 + 0.25 * u(rng), -1.2 + 0.15 * u(rng), 1.2 + 0.15 * u(rng),
            -1.6 + 0.2 * u(rng), -1.57 + 0.2 * u(rng), 0.5 * u(rng);
      } while (!checker.isFree(a) || !checker.isFree(b) || checker.motionFree(a, b));
      ++problems;
      const bool danger = level.cost > 0.0f;

      // dangermap.
      const planners::PlanResult r = planner.plan(a, planners::PlanningGoal::atJoints(b));
      ++ours.attempted;
      double single = NAN;
      if (r.ok()) {
        ++ours.solved;
        ours.first_ms.push_back(1e3 * r.first_solution_s);
        ours.total_ms.push_back(1e3 * r.planning_s);
        ours.smooth_ms.push_back(1e3 * r.smoothing_s / r.solutions);
        ours.smooth_cpu_ms.push_back(1e3 * r.smoothing_cpu_s / r.solutions);
        ours.cost.push_back(r.cost.total());
      }

      // OMPL RRT-Connect + fcl::OcTree + PathSimplifier.
      {
        auto pdef = makeProblem(si_fcl, a, b);
        auto rrt = std::make_shared<og::RRTConnect>(si_fcl);
        rrt->setProblemDefinition(pdef);
        rrt->setup();
        ++rrt_fcl.attempted;
        const auto t0 = perf::Clock::now();
        const bool ok = rrt->ob::Planner::solve(1.0) == ob::PlannerStatus::EXACT_SOLUTION;
        const double plan_ms = perf::msSince(t0);
        if (ok) {
          ++rrt_fcl.solved;
          auto& path = *pdef->getSolutionPath()->as<og::PathGeometric>();
          const auto ts = perf::Clock::now();
          og::PathSimplifier(si_fcl).simplifyMax(path);
          rrt_fcl.smooth_ms.push_back(perf::msSince(ts));
          rrt_fcl.first_ms.push_back(plan_ms);
          rrt_fcl.total_ms.push_back(plan_ms);
          single = cost.pathCost(toPath(path)).total();
          rrt_fcl.cost.push_back(single);
        }
      }

      // BiTRRT on the danger (states and motions checked like ours, our range).
      {
        auto pdef = makeProblem(si_fast, a, b);
        pdef->setOptimizationObjective(std::make_shared<DangerWorkObjective>(si_fast, cost));
        auto bt = std::make_shared<og::BiTRRT>(si_fast);
        bt->setRange(planner.config().range_rad);
        bt->setProblemDefinition(pdef);
        bt->setup();
        ++bitrrt.attempted;
        const auto t0 = perf::Clock::now();
        const bool ok = bt->ob::Planner::solve(bitrrt_cap_s) == ob::PlannerStatus::EXACT_SOLUTION;
        const double plan_ms = perf::msSince(t0);
        if (ok) {
          ++bitrrt.solved;
          bitrrt.first_ms.push_back(plan_ms);
          bitrrt.total_ms.push_back(plan_ms);
          bitrrt.smooth_ms.push_back(0.0);
          bitrrt.cost.push_back(
              cost.pathCost(toPath(*pdef->getSolutionPath()->as<og::PathGeometric>())).total());
        }
      }
      if (danger && r.ok() && std::isfinite(single))
        ratio_vs_single.push_back(r.cost.total() / single);
    }
    std::printf("level %-6s (danger cost %.3f): %zu obstacle voxels, %zu costed\n",
                level.name.c_str(), level.cost, checker.obstacleVoxelCount(),
                cost.costedVoxelCount());
  }
  std::printf("\n%d problems (box blocks every direct motion; start/goal seeded)\n", problems);
  print("dangermap (K=5, Eq.4)", ours);
  std::printf("%-26s smoothing CPU time %.2f ms per solution\n", "",
              perf::median(ours.smooth_cpu_ms));
  print("OMPL RRTConnect+FCL", rrt_fcl);
  print("OMPL BiTRRT (danger)", bitrrt);
  const double fast = perf::median(fast_rate), fcl = perf::median(fcl_rate);
  std::printf("collision checks/s: fast %.0f, FCL %.0f (%.1fx)\n", fast, fcl, fast / fcl);
  std::printf("cost ratio vs a single RRT-Connect solution on danger problems: median %.3f\n",
              perf::median(ratio_vs_single));
  std::printf(
      "{\"problems\":%d,\"success_rate\":%s,\"median_first_solution_ms\":%s,"
      "\"median_smoothing_ms\":%s,\"median_smoothing_cpu_ms\":%s,"
      "\"median_best_of_k_ms\":%s,\"cost_ratio_vs_single\":%s,"
      "\"collision_speedup_vs_fcl\":%s,\"fast_checks_per_s\":%s,\"fcl_checks_per_s\":%s,"
      "\"peers\":{\"ompl_rrtconnect_fcl\":%s,\"ompl_bitrrt\":%s}}\n",
      problems, num(ours.attempted ? double(ours.solved) / ours.attempted : 0.0).c_str(),
      num(perf::median(ours.first_ms)).c_str(), num(perf::median(ours.smooth_ms)).c_str(),
      num(perf::median(ours.smooth_cpu_ms)).c_str(), num(perf::median(ours.total_ms)).c_str(),
      num(perf::median(ratio_vs_single)).c_str(), num(fast / fcl, 2).c_str(), num(fast, 0).c_str(),
      num(fcl, 0).c_str(), json(rrt_fcl).c_str(), json(bitrrt).c_str());
  return 0;
}
