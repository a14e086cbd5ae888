#pragma once
/// @file
/// The supervisor: the paper's two behaviour layers (III-G) driving one arm. Predictive (or,
/// for the baseline, reactive) planning to the goal, execution of the timed path through
/// joint-velocity commands, a check of the remaining path against every new map, and the
/// reflex monitor at control rate, which overrides the rest.
///
/// State machine (`SupervisorState`):
///
///     idle ──goal──▶ planning ──path──▶ executing ──reached──▶ idle
///                      │  ▲                 │ remaining path blocked
///              failure │  └── replanning ◀──┘ (stop, then plan from rest)
///                      ▼          ▲  ▲
///                   holding ──────┘  │ done
///        (retry every hold_retry_s)  │
///     executing/planning/replanning/holding ──D_risk ≥ T──▶ back-tracking (stretch free)
///                                                       ├─▶ escaping     (a direction free)
///                                                       └─▶ holding      (reflex blocked)
///     back-tracking ──stretch blocked──▶ escaping, or holding (reflex blocked)
///     escaping ──every direction blocked──▶ holding (reflex blocked)
///     holding (reflex blocked): stopped at the reflex's deceleration; every cycle the
///                        back-track and the escape are evaluated again, and the first one
///                        that comes free starts (one move); no longer reflexive → planning
///     any ──no fresh robot state──▶ stopped ──state back──▶ holding
///     any moving state ──map older than map_slowdown_after_s──▶ slows down; older than
///                        map_stop_after_s──▶ holding (stale map) until a fresh map
///     executing ──an obstacle within the ISO/TS 15066 protective separation (optional,
///                        `speed_separation`)──▶ the path runs slower, down to standstill
///
/// Fail-safe by construction: every cycle returns a command, and every path that lacks what
/// it needs (robot state, a fresh map, a plan) returns a stop.
///
/// Time is injected (`tick(now_s, …)`): in simulated time the planner runs inside `tick`
/// (deterministic, the robot holds while it plans); with `threaded_planning` it runs on its
/// own thread and `tick` never blocks (real time).

#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "dangermap/engine/snapshot.hpp"
#include "dangermap/planners/obstacle_tracker.hpp"
#include "dangermap/planners/predictive_planner.hpp"
#include "dangermap/planners/reflex_monitor.hpp"
#include "dangermap/planners/robot_model.hpp"
#include "dangermap/planners/time_parameterization.hpp"

namespace dangermap::planners {

/// The supervisor's states.
enum class SupervisorState : std::uint8_t {
  kIdle,          ///< no goal, or the goal reached: holds still
  kPlanning,      ///< at rest, waiting for a path to the goal
  kExecuting,     ///< following the timed path
  kBackTracking,  ///< reflex: back along the executed path
  kEscaping,      ///< reflex: away from the obstacle
  kReplanning,    ///< stopping, then planning again from rest
  kHolding,       ///< stopped for a reason (`HoldReason`), waiting to retry
  kStopped,       ///< no fresh robot state: stopped until it returns
};
/// Name of a state ("idle", "planning", …).
const char* toString(SupervisorState state) noexcept;

/// Why the supervisor holds.
enum class HoldReason : std::uint8_t {
  kNone,
  kPlannerFailed,   ///< the last plan failed; retried after hold_retry_s
  kStaleMap,        ///< no map fresher than map_stop_after_s
  kNoMap,           ///< no map received yet
  kLostRobotState,  ///< the robot state was lost (then recovered)
  /// Reflexive, but the back-track and every escape direction are blocked: stopped, the
  /// reflex re-evaluated every cycle; planning resumes when no longer reflexive.
  kReflexBlocked,
};
const char* toString(HoldReason reason) noexcept;

/// Which planner plans the motions.
enum class PlannerKind : std::uint8_t {
  kPredictive,  ///< PredictivePlanner: danger-weighted (Eq. 4), K solutions
  kReactive,    ///< the paper's baseline: ReactivePlanner (danger ignored)
};

/// Settings; defaults from the paper's Table I and DESIGN.md.
struct SupervisorConfig {
  PlannerKind planner = PlannerKind::kPredictive;
  bool reflex = true;      ///< run the reflex layer
  PlannerConfig planning;  ///< kReactive: its danger settings are overridden
  /// 50 % speed, 60 % acceleration; with `blend_deviation_rad` > 0 (off by default), corners
  /// are rounded where the rounded motion passes the remaining-path check against the map
  /// the plan is accepted on (later remaining-path checks test the path's straight motions).
  TimeParameterizationConfig timing;
  ReflexConfig reflex_monitor;  ///< Eq. 2–3, γ = 1.5, T = 1, 5 cm guard
  /// ISO/TS 15066 speed and separation monitoring of the executed path (off by default): the
  /// path's time runs slower, down to standstill, as tracked obstacles come near the body
  /// points moving towards them (see `SpeedSeparationConfig`). The obstacles are assessed
  /// every cycle also with `reflex` off.
  SpeedSeparationConfig speed_separation;
  ObstacleTrackerConfig tracker;      ///< clusters of the voxels occupied now
  double position_gain_per_s = 8.0;   ///< tracking law: qd = qd_ref + gain·(q_ref − q)
  double goal_tolerance_rad = 0.01;   ///< per joint, for "goal reached"
  double rest_speed_rad_s = 0.02;     ///< |qd|∞ below this is at rest
  double stop_decel_rad_s2 = 9.0;     ///< ordinary stops (60 % of 15 rad/s²)
  double reflex_accel_rad_s2 = 15.0;  ///< reflex moves and stops on lost state
  /// No map newer than this (seconds behind `now`): the path's time runs slower, reaching
  /// standstill at map_stop_after_s.
  double map_slowdown_after_s = 0.25;
  double map_stop_after_s = 0.5;  ///< no map newer than this: stop and hold
  /// A robot state older than this (seconds), or none, is lost: stop.
  double state_timeout_s = 0.02;
  /// The remaining path is re-checked against the newest map at most this often, seconds.
  double check_period_s = 0.05;
  /// Re-check the remaining path (a blocked remainder stops and replans). Off leaves only
  /// the reflex between the arm and new obstacles (the intrusion trials).
  bool check_remaining_path = true;
  /// Clearance kept from the voxels occupied now beyond the reflex's guard distance (metres):
  /// planned paths keep guard + all of it (`CollisionCheckerConfig::map_clearance_m`), the
  /// remaining-path and back-track checks guard + half of it.
  double check_padding_m = 0.02;
  double backtrack_fraction = 0.10;    ///< Table I: 10 % of the executed path's length
  double min_backtrack_rad = 0.05;     ///< shorter executed stretches escape instead
  double reflex_speed_fraction = 0.5;  ///< of the joint speed limits, reflex moves
  double escape_distance_m = 0.15;     ///< the escape moves the nearest body point this far
  /// … at this speed (the UR5's typical tool speed; the joint speeds stay within
  /// reflex_speed_fraction of the limits)
  double escape_speed_m_s = 1.0;
  double hold_retry_s = 0.5;  ///< after a planner failure, seconds
  /// Plan on a worker thread (real time); false plans inside `tick` (simulated time).
  bool threaded_planning = false;
  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// The robot's state as the supervisor sees it.
struct RobotFeedback {
  bool valid = false;    ///< a state has been received and the connection is up
  double stamp_s = 0.0;  ///< when it was sampled (the supervisor's clock)
  Eigen::VectorXd q;     ///< joint angles, rad
  Eigen::VectorXd qd;    ///< joint speeds, rad/s
};

/// One control command: a joint-velocity command (speedj) or a stop (stopj).
struct SupervisorCommand {
  bool stop = true;           ///< true: decelerate to rest at `acceleration`
  Eigen::VectorXd qd;         ///< speedj target, rad/s (empty for a stop)
  double acceleration = 9.0;  ///< rad/s², leading axis
};

/// Something that happened, for logs and reports.
struct SupervisorEvent {
  double t_s = 0.0;
  SupervisorState from = SupervisorState::kIdle;
  SupervisorState to = SupervisorState::kIdle;
  /// Why, in words ("remaining path blocked", "reflex (Eq. 2): D_risk 1.7 at 0.18 m, …"). A
  /// reflex names the rule that tripped on its worst obstacle: "Eq. 2" (or "ISO SSM"),
  /// "distance guard" or "new obstacle".
  std::string what;
};

/// One motion to a goal, from setGoal to the goal reached (or cancelled).
struct MotionRecord {
  Eigen::VectorXd goal;
  double start_s = 0.0;          ///< setGoal
  double first_motion_s = -1.0;  ///< first executed command (after the first plan)
  double end_s = -1.0;           ///< goal reached; −1 while under way
  double planning_s = 0.0;       ///< RRT-Connect time over all plans of this motion (wall)
  double smoothing_s = 0.0;      ///< smoothing time over all plans (wall)
  int plans = 0;                 ///< planner queries
  /// (planning, smoothing) wall seconds of every query.
  std::vector<std::pair<double, double>> queries;
  int plan_failures = 0;
  int replans = 0;  ///< because the remaining path became blocked
  /// Reflex episodes: from the first reflexive assessment to the next one that is not (the
  /// back-tracks and escapes of one episode are counted below).
  int reflex_activations = 0;
  int backtracks = 0;  ///< back-tracks started (one per motion started)
  int escapes = 0;     ///< escapes started (one per motion started)
  /// Times the reflex found the back-track and every escape direction blocked and held the
  /// arm stopped (once per hold, however many cycles it re-evaluated).
  int reflex_blocked = 0;
  /// Time spent so held, seconds (the supervisor's clock).
  double reflex_blocked_s = 0.0;
  /// Time executing with the path's speed limited by speed and separation monitoring
  /// (scale < 1), seconds, and the part of it at scale 0 exactly (the path's time stopped; an
  /// arm creeping up to the separation is held at a scale that only tends to 0).
  double ssm_limited_s = 0.0;
  double ssm_stopped_s = 0.0;
  double min_obstacle_distance_m = 1e9;  ///< body to tracked obstacles, as monitored
  bool reached = false;
  /// Execution time: from the first motion to the goal, seconds (−1 while under way).
  double executionTime() const noexcept {
    return reached && first_motion_s >= 0.0 ? end_s - first_motion_s : -1.0;
  }
};

/// The supervisor. `tick` and `setGoal` come from one control thread; `onMap` may come from
/// another (it only queues the snapshot).
class Supervisor {
 public:
  /// Throws dangermap::Error for a bad config. `model` must outlive the supervisor.
  Supervisor(const RobotModel& model, SupervisorConfig config = {});
  ~Supervisor();
  Supervisor(const Supervisor&) = delete;
  Supervisor& operator=(const Supervisor&) = delete;

  /// A new joint goal; replaces the current one. Throws Error for a wrong size or a goal
  /// outside the joint limits.
  void setGoal(const Eigen::VectorXd& q_goal, double now_s);
  /// Drops the goal: stops and goes idle.
  void cancel(double now_s);
  /// A new map (thread-safe). Older or equal stamps than the last are ignored.
  void onMap(std::shared_ptr<const engine::Snapshot> map);
  /// One control cycle at `now_s`: the command to send now.
  SupervisorCommand tick(double now_s, const RobotFeedback& robot);

  SupervisorState state() const noexcept;
  HoldReason holdReason() const noexcept;
  /// The motions so far (the last one may be under way).
  const std::vector<MotionRecord>& motions() const noexcept;
  /// State changes so far.
  const std::vector<SupervisorEvent>& events() const noexcept;
  /// The last reflex assessment (empty obstacles before the first map).
  const ReflexAssessment& lastAssessment() const noexcept;
  /// The obstacles tracked from the maps so far.
  const ObstacleTracker& tracker() const noexcept;
  /// The path being executed (empty when none).
  const JointPath& currentPath() const noexcept;
  /// Compute time of the last reflex check (FK, capsules, assess), microseconds (wall).
  double lastReflexCheckUs() const noexcept;
  /// The reflex assessment's compute time per cycle, microseconds (wall), every cycle so far.
  const std::vector<float>& reflexCheckTimesUs() const noexcept;
  const SupervisorConfig& config() const noexcept;

  /// The joint path back along `executed` (oldest first) covering `fraction` of its length,
  /// starting at its last entry; empty if `executed` is shorter than `min_length_rad`.
  /// Exposed for tests.
  static JointPath backtrackPath(const std::vector<Eigen::VectorXd>& executed, double fraction,
                                 double min_length_rad);
  /// Joint speeds that move `point_link` (a point fixed in link `link`) along the unit vector
  /// `direction_base` at `speed_m_s` (damped least squares on the point's Jacobian), scaled
  /// into `qd_max`. Exposed for tests.
  static Eigen::VectorXd escapeVelocity(const RobotModel& model, const Eigen::VectorXd& q, int link,
                                        const Eigen::Vector3d& point_link,
                                        const Eigen::Vector3d& direction_base, double speed_m_s,
                                        const Eigen::VectorXd& qd_max);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dangermap::planners
