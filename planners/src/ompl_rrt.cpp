#include "ompl_rrt.hpp"

#include <ompl/base/MotionValidator.h>
#include <ompl/base/PlannerTerminationCondition.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/goals/GoalStates.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <time.h>

#include <algorithm>
#include <cmath>

namespace dangermap::planners::detail {

namespace ob = ompl::base;
namespace og = ompl::geometric;

namespace {

Eigen::VectorXd toEigen(const ob::State* s, int n) {
  const auto* v = s->as<ob::RealVectorStateSpace::StateType>()->values;
  return Eigen::Map<const Eigen::VectorXd>(v, n);
}

class CheckerMotionValidator : public ob::MotionValidator {
 public:
  CheckerMotionValidator(const ob::SpaceInformationPtr& si, const CollisionChecker& c, int n)
      : ob::MotionValidator(si), checker_(c), n_(n) {}
  bool checkMotion(const ob::State* s1, const ob::State* s2) const override {
    const bool ok = checker_.motionFree(toEigen(s1, n_), toEigen(s2, n_));
    return ok;
  }
  bool checkMotion(const ob::State* s1, const ob::State* s2,
                   std::pair<ob::State*, double>& last_valid) const override {
    const Eigen::VectorXd a = toEigen(s1, n_), b = toEigen(s2, n_);
    double f = 0.0;
    const bool ok = checker_.motionFree(a, b, f);
    if (!ok) {
      if (last_valid.first != nullptr) {
        auto* v = last_valid.first->as<ob::RealVectorStateSpace::StateType>()->values;
        const Eigen::VectorXd q = a + f * (b - a);
        for (int j = 0; j < n_; ++j) v[j] = q(j);
      }
      last_valid.second = f;
    }
    return ok;
  }

 private:
  const CollisionChecker& checker_;
  int n_;
};

// Uniform sampling from the run's own seed instead of OMPL's process-wide seed sequence.
class SeededSampler : public ob::RealVectorStateSampler {
 public:
  SeededSampler(const ob::StateSpace* space, std::uint32_t seed) : RealVectorStateSampler(space) {
    rng_.setLocalSeed(seed == 0 ? 1u : seed);
  }
};

double threadCpuSeconds() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

}  // namespace

std::optional<std::vector<Eigen::VectorXd>> solveRrtConnect(
    const CollisionChecker& checker, const Eigen::VectorXd& start,
    const std::vector<Eigen::VectorXd>& goals, const RrtRunSettings& settings) {
  const RobotModel& model = checker.model();
  const int n = model.numJoints();
  auto space = std::make_shared<ob::RealVectorStateSpace>(static_cast<unsigned>(n));
  ob::RealVectorBounds bounds(static_cast<unsigned>(n));
  for (int j = 0; j < n; ++j) {
    const auto& lim = model.limits()[static_cast<std::size_t>(j)];
    bounds.setLow(static_cast<unsigned>(j),
                  std::isfinite(lim.position_min) ? lim.position_min : -M_PI);
    bounds.setHigh(static_cast<unsigned>(j),
                   std::isfinite(lim.position_max) ? lim.position_max : M_PI);
  }
  space->setBounds(bounds);
  space->setStateSamplerAllocator([seed = settings.seed](const ob::StateSpace* sp) {
    return std::make_shared<SeededSampler>(sp, seed);
  });
  auto si = std::make_shared<ob::SpaceInformation>(space);
  si->setStateValidityChecker(
      [&checker, n](const ob::State* s) { return checker.isFree(toEigen(s, n)); });
  si->setMotionValidator(std::make_shared<CheckerMotionValidator>(si, checker, n));
  // OMPL's own discretisation (used only where OMPL interpolates by itself): the same
  // half-voxel step for the largest joint lever arm.
  double max_radius = 0.0;
  for (double r : checker.sweepBound().jointRadii()) max_radius = std::max(max_radius, r);
  const double step_rad = checker.config().motion_step_fraction * checker.resolution() /
                          std::max(max_radius * std::sqrt(static_cast<double>(n)), 1e-9);
  si->setStateValidityCheckingResolution(std::min(1.0, step_rad / space->getMaximumExtent()));
  si->setup();

  auto pdef = std::make_shared<ob::ProblemDefinition>(si);
  ob::ScopedState<> s(space);
  for (int j = 0; j < n; ++j) s[static_cast<unsigned>(j)] = start(j);
  pdef->addStartState(s);
  auto goal_states = std::make_shared<ob::GoalStates>(si);
  for (const auto& g : goals) {
    ob::ScopedState<> gs(space);
    for (int j = 0; j < n; ++j) gs[static_cast<unsigned>(j)] = g(j);
    goal_states->addState(gs);
  }
  pdef->setGoal(goal_states);

  auto planner = std::make_shared<og::RRTConnect>(si);
  planner->setRange(settings.range_rad);
  planner->setProblemDefinition(pdef);
  planner->setup();
  ob::PlannerTerminationCondition ptc = ob::timedPlannerTerminationCondition(settings.time_s);
  if (std::isfinite(settings.cpu_time_s)) {
    const double cpu_end = threadCpuSeconds() + settings.cpu_time_s;
    ptc = ob::plannerOrTerminationCondition(
        ptc, ob::PlannerTerminationCondition([cpu_end] { return threadCpuSeconds() > cpu_end; }));
  }
  const ob::PlannerStatus status = planner->solve(ptc);
  if (status != ob::PlannerStatus::EXACT_SOLUTION) return std::nullopt;
  const auto* path = pdef->getSolutionPath()->as<og::PathGeometric>();
  std::vector<Eigen::VectorXd> out;
  out.reserve(path->getStateCount());
  for (std::size_t i = 0; i < path->getStateCount(); ++i)
    out.push_back(toEigen(path->getState(i), n));
  return out;
}

}  // namespace dangermap::planners::detail
