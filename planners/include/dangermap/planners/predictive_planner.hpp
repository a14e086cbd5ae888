#pragma once
/// @file
/// The predictive planner of the paper (III-G): OMPL RRT-Connect in joint space against the
/// obstacle voxels, several solutions within the budget, each shortcut with the Eq. 4 danger
/// cost as the objective, the least-cost one returned (optionally without the inner waypoints
/// that buy no lower exact cost: remove_waypoints). OMPL types stay out of this header.

#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <optional>
#include <vector>

#include "dangermap/engine/snapshot.hpp"
#include "dangermap/planners/collision_checker.hpp"
#include "dangermap/planners/robot_model.hpp"
#include "dangermap/planners/trajectory_cost.hpp"

namespace dangermap::planners {

/// A joint-space path: waypoints joined by straight joint motions.
using JointPath = std::vector<Eigen::VectorXd>;

/// Planner settings; defaults are the paper's Table I where it gives one.
struct PlannerConfig {
  double planning_time_s = 1.0;  ///< budget for collecting solutions (Table I: 1 s)
  int planning_attempts = 3;     ///< RRT-Connect runs that may fail before the query gives up
  int max_solutions = 5;         ///< K: solutions collected before the budget ends
  /// RRT-Connect range (longest tree edge), rad in the joint-space L2 metric. OMPL's default
  /// (20 % of the space's extent, ≈ 6 rad for a UR5) is far too coarse.
  double range_rad = 1.0;
  /// After the first solution, two runs in three are danger-avoiding runs, which also
  /// treat voxels with cost >= each level as obstacles (their paths are then judged by
  /// Eq. 4 like any other). Empty: plain runs only.
  std::vector<float> avoid_cost_levels = {0.3f};
  /// CPU-time limit of one danger-avoiding run (thread CPU time, so that a loaded machine
  /// does not cut the search short), doubled after each failed run at a level, up to 8×.
  double avoid_run_time_s = 0.05;
  int shortcut_attempts = 60;  ///< random shortcuts tried on the returned solution
  /// Random shortcuts tried on every solution first; the least-cost one then gets the rest
  /// of shortcut_attempts and the direct start → goal motion.
  int screening_shortcut_attempts = 4;
  /// Shortcutting stops after this many attempts in a row were not taken (0: never).
  int shortcut_patience = 10;
  /// After the choice, drop the inner waypoints that buy no lower cost (the arm stops at
  /// each): the direct motion when it is free and costs no more, then any inner waypoint whose
  /// neighbours connect by a free motion costing no more than the two through it; by the
  /// exact Eq. 4 with the danger objective (the shortcuts only estimate it, on search_cost),
  /// else by joint length. Off by default: in `sim intrusion` the arm, no longer stopping at
  /// its waypoints, is faster where the hand appears, and 2 of 20 trials ended in a contact.
  bool remove_waypoints = false;
  bool danger_objective = true;        ///< smooth and pick by Eq. 4 (false: by joint path length)
  double position_tolerance_m = 0.01;  ///< Cartesian goals (Table I)
  double orientation_tolerance_rad = 0.1;  ///< Cartesian goals (Table I)
  /// Shortcut sampling, and the sampler of every RRT-Connect run (from the seed, the query's
  /// index on this planner and the run's index), so results do not depend on other OMPL use
  /// in the process.
  std::uint32_t seed = 1;
  CollisionCheckerConfig collision;  ///< hard obstacles: occupied-now voxels
  TrajectoryCostConfig cost;         ///< Eq. 4 sampling
  /// The shortcut search's coarser sampling of Eq. 4 (axis points one voxel apart, steps of
  /// 0.9 voxel): it rates shortcuts; every smoothed path is then costed with `cost` and kept
  /// only if not above its raw path. Equal to `cost`: every shortcut judged exactly.
  TrajectoryCostConfig search_cost = {1.0, 0, true, 0.0, 0.9};
  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// A goal: joint values, or a tool pose (T_base_tool) solved by the UR analytic IK.
struct PlanningGoal {
  std::optional<Eigen::VectorXd> joints;                   ///< set for a joint goal
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();  ///< used when joints is empty
  static PlanningGoal atJoints(const Eigen::VectorXd& q) { return {q, {}}; }
  static PlanningGoal atPose(const Eigen::Isometry3d& T_base_tool) { return {{}, T_base_tool}; }
};

/// Outcome of a query. Failures are statuses, not exceptions.
enum class PlanStatus : std::uint8_t {
  kSuccess,
  kStartInCollision,  ///< the start configuration collides
  kStartOutOfLimits,  ///< the start is outside the joint limits
  kGoalUnreachable,   ///< no IK solution within limits and tolerance
  kGoalOutOfLimits,   ///< joint goal outside the limits
  kGoalInCollision,   ///< every goal configuration collides
  kNoSolution,        ///< no path found within the budget and attempts
};
/// Name of a status.
const char* toString(PlanStatus status) noexcept;

/// The result of a query (the paper's Table II splits planning and smoothing time).
struct PlanResult {
  PlanStatus status = PlanStatus::kNoSolution;
  JointPath path;                 ///< the chosen, smoothed path (start … goal); empty on failure
  CostSplit cost;                 ///< Eq. 4 of `path` (length and danger)
  double joint_length_rad = 0.0;  ///< Σ |Δq| (L2) of `path`
  int solutions = 0;              ///< solutions found
  /// Per solution, the Eq. 4 total of its smoothed path (or of its raw path where that is
  /// less). With the danger objective, a solution shown to cost more than `path` before its
  /// evaluation ended has a lower bound on that total instead (still above `cost.total()`).
  std::vector<double> solution_costs;
  /// Inner waypoints removed after the choice (PlannerConfig::remove_waypoints).
  int waypoints_removed = 0;
  CostSplit first_solution_cost;  ///< Eq. 4 of the first solution before smoothing
  double first_solution_s = 0.0;  ///< time to the first solution
  double planning_s = 0.0;        ///< time in RRT-Connect, all runs
  double smoothing_s = 0.0;       ///< time smoothing, all solutions
  /// CPU time of the calling thread smoothing, all solutions (what smoothing_s would be on
  /// an idle machine, near enough).
  double smoothing_cpu_s = 0.0;
  double tool_position_error_m = 0.0;  ///< Cartesian goal: reached pose error
  double tool_orientation_error_rad = 0.0;
  bool ok() const noexcept { return status == PlanStatus::kSuccess; }
};

/// Seeds OMPL's process-wide RNG (ompl::RNG::setSeed). OMPL allows this once per process,
/// before its first RNG exists; later calls do nothing. The planners call it with their
/// config seed on construction; their own RRT-Connect runs do not draw from it (they seed
/// their samplers from PlannerConfig::seed), other OMPL planners in the process do.
void seedOmpl(std::uint32_t seed);

/// Plans against one map state: occupied-now voxels (and the workcell and the robot itself)
/// are hard obstacles, costed voxels are danger (Eq. 4). Build one per snapshot; `plan` may
/// be called many times. Not thread-safe (one query at a time).
class PredictivePlanner {
 public:
  /// Throws dangermap::Error for a bad config. `model` must outlive the planner; the map is
  /// copied.
  PredictivePlanner(const RobotModel& model, const engine::MapReader& map,
                    const PlannerConfig& config = {});
  ~PredictivePlanner();
  PredictivePlanner(PredictivePlanner&&) noexcept;
  PredictivePlanner& operator=(PredictivePlanner&&) noexcept;

  /// Plans from `start` to `goal`. Throws dangermap::Error only for a start or joint goal of
  /// the wrong size; every planning failure is a status.
  PlanResult plan(const Eigen::VectorXd& start, const PlanningGoal& goal);

  /// The hard-obstacle checker.
  const CollisionChecker& checker() const noexcept;
  /// The Eq. 4 cost.
  const TrajectoryCost& cost() const noexcept;
  /// The configuration.
  const PlannerConfig& config() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Joint-space L2 length of a path.
double jointPathLength(const JointPath& path) noexcept;

}  // namespace dangermap::planners
