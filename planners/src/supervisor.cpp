#include "dangermap/planners/supervisor.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <limits>
#include <mutex>
#include <optional>
#include <thread>

#include "dangermap/engine/danger_map.hpp"
#include "dangermap/error.hpp"
#include "dangermap/planners/collision_checker.hpp"
#include "dangermap/planners/reactive_planner.hpp"

namespace dangermap::planners {

const char* toString(SupervisorState state) noexcept {
  switch (state) {
    case SupervisorState::kIdle:
      return "idle";
    case SupervisorState::kPlanning:
      return "planning";
    case SupervisorState::kExecuting:
      return "executing";
    case SupervisorState::kBackTracking:
      return "back-tracking";
    case SupervisorState::kEscaping:
      return "escaping";
    case SupervisorState::kReplanning:
      return "replanning";
    case SupervisorState::kHolding:
      return "holding";
    case SupervisorState::kStopped:
      return "stopped";
  }
  return "?";
}

const char* toString(HoldReason reason) noexcept {
  switch (reason) {
    case HoldReason::kNone:
      return "none";
    case HoldReason::kPlannerFailed:
      return "planner failed";
    case HoldReason::kStaleMap:
      return "stale map";
    case HoldReason::kNoMap:
      return "no map";
    case HoldReason::kLostRobotState:
      return "lost robot state";
    case HoldReason::kReflexBlocked:
      return "reflex blocked";
  }
  return "?";
}

void SupervisorConfig::validate() const {
  planning.validate();
  timing.validate();
  reflex_monitor.validate();
  speed_separation.validate();
  tracker.validate();
  const auto positive = [](const char* name, double v) {
    if (!(v > 0.0) || !std::isfinite(v)) {
      throw makeError("SupervisorConfig: ", name, " must be finite and > 0, got ", v);
    }
  };
  positive("position_gain_per_s", position_gain_per_s);
  positive("goal_tolerance_rad", goal_tolerance_rad);
  positive("rest_speed_rad_s", rest_speed_rad_s);
  positive("stop_decel_rad_s2", stop_decel_rad_s2);
  positive("reflex_accel_rad_s2", reflex_accel_rad_s2);
  positive("map_slowdown_after_s", map_slowdown_after_s);
  positive("state_timeout_s", state_timeout_s);
  positive("check_period_s", check_period_s);
  positive("reflex_speed_fraction", reflex_speed_fraction);
  positive("escape_distance_m", escape_distance_m);
  positive("escape_speed_m_s", escape_speed_m_s);
  positive("hold_retry_s", hold_retry_s);
  if (!(map_stop_after_s > map_slowdown_after_s) || !std::isfinite(map_stop_after_s)) {
    throw makeError("SupervisorConfig: map_stop_after_s must be > map_slowdown_after_s (",
                    map_slowdown_after_s, "), got ", map_stop_after_s);
  }
  if (!(backtrack_fraction > 0.0 && backtrack_fraction <= 1.0)) {
    throw makeError("SupervisorConfig: backtrack_fraction must be in (0, 1], got ",
                    backtrack_fraction);
  }
  if (!(check_padding_m >= 0.0) || !(min_backtrack_rad >= 0.0)) {
    throw makeError("SupervisorConfig: check_padding_m and min_backtrack_rad must be >= 0, got ",
                    check_padding_m, " and ", min_backtrack_rad);
  }
  if (reflex_speed_fraction > 1.0) {
    throw makeError("SupervisorConfig: reflex_speed_fraction must be <= 1, got ",
                    reflex_speed_fraction);
  }
}

namespace {

using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// A planner query and its answer.
struct PlanRequest {
  std::shared_ptr<const engine::Snapshot> map;
  Eigen::VectorXd start;
  Eigen::VectorXd goal;
  std::uint32_t seed = 1;
  std::uint64_t id = 0;
};

PlanResult planOnce(const RobotModel& model, const SupervisorConfig& config,
                    const PlanRequest& request, double clearance_m) {
  PlannerConfig pc = config.planning;
  pc.seed = request.seed;
  pc.collision.map_clearance_m += clearance_m;
  if (config.planner == PlannerKind::kReactive) {
    pc.max_solutions = 1;
    ReactivePlanner planner(model, *request.map, pc);
    return planner.plan(request.start, PlanningGoal::atJoints(request.goal));
  }
  PredictivePlanner planner(model, *request.map, pc);
  return planner.plan(request.start, PlanningGoal::atJoints(request.goal));
}

// Paths keep the reflex's guard distance plus the full clearance from the voxels occupied
// now; the checks of their remainder use half the clearance, so that a path neither counts
// as blocked by the obstacles it was planned around nor trips the guard. A start or goal
// nearer than that to an obstacle (the arm stopped beside one) is planned with the guard
// distance alone, then with none.
struct PlanAnswer {
  PlanResult result;
  double clearance_m = 0.0;  // the clearance the path keeps
};

PlanAnswer runPlanner(const RobotModel& model, const SupervisorConfig& config,
                      const PlanRequest& request) {
  const double guard = config.reflex_monitor.guard_distance_m;
  PlanAnswer total;
  for (const double clearance : {guard + config.check_padding_m, guard, 0.0}) {
    PlanResult r = planOnce(model, config, request, clearance);
    r.planning_s += total.result.planning_s;
    r.smoothing_s += total.result.smoothing_s;
    total = {std::move(r), clearance};
    if (total.result.status != PlanStatus::kStartInCollision &&
        total.result.status != PlanStatus::kGoalInCollision) {
      break;
    }
  }
  return total;
}

// Real-time mode: one worker thread answering the newest request.
class PlanWorker {
 public:
  PlanWorker(const RobotModel& model, const SupervisorConfig& config)
      : model_(model), config_(config), thread_([this] { loop(); }) {}
  ~PlanWorker() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      quit_ = true;
    }
    cv_.notify_all();
    thread_.join();
  }
  void post(PlanRequest request) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      request_ = std::move(request);
    }
    cv_.notify_all();
  }
  std::optional<std::pair<std::uint64_t, PlanAnswer>> take() {
    std::lock_guard<std::mutex> lock(mutex_);
    auto out = std::move(result_);
    result_.reset();
    return out;
  }

 private:
  void loop() {
    std::unique_lock<std::mutex> lock(mutex_);
    while (true) {
      cv_.wait(lock, [this] { return quit_ || request_.has_value(); });
      if (quit_) return;
      PlanRequest request = std::move(*request_);
      request_.reset();
      lock.unlock();
      PlanAnswer result;
      try {
        result = runPlanner(model_, config_, request);
      } catch (const std::exception&) {
        result.result.status = PlanStatus::kNoSolution;  // fails safe: the supervisor holds
      }
      lock.lock();
      result_ = std::make_pair(request.id, std::move(result));
    }
  }

  const RobotModel& model_;
  const SupervisorConfig& config_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::optional<PlanRequest> request_;
  std::optional<std::pair<std::uint64_t, PlanAnswer>> result_;
  bool quit_ = false;
  std::thread thread_;
};

double maxAbs(const Eigen::VectorXd& v) { return v.size() == 0 ? 0.0 : v.cwiseAbs().maxCoeff(); }

}  // namespace

struct Supervisor::Impl {
  Impl(const RobotModel& m, SupervisorConfig c)
      : model(m),
        config((c.validate(), std::move(c))),
        monitor(config.reflex_monitor),
        tracker(config.tracker) {
    const int n = model.numJoints();
    qd_reflex.resize(n);
    for (int j = 0; j < n; ++j) {
      qd_reflex(j) =
          config.reflex_speed_fraction * model.limits()[static_cast<std::size_t>(j)].velocity;
    }
    check_clearance_m = config.reflex_monitor.guard_distance_m + 0.5 * config.check_padding_m;
    if (config.threaded_planning) worker = std::make_unique<PlanWorker>(model, config);
  }

  const RobotModel& model;
  SupervisorConfig config;
  ReflexMonitor monitor;
  ObstacleTracker tracker;
  Eigen::VectorXd qd_reflex;

  SupervisorState state = SupervisorState::kIdle;
  HoldReason hold = HoldReason::kNone;
  std::optional<Eigen::VectorXd> goal;
  std::vector<MotionRecord> motions;
  std::vector<SupervisorEvent> events;

  std::mutex map_mutex;
  std::shared_ptr<const engine::Snapshot> pending_map;
  std::shared_ptr<const engine::Snapshot> map;
  bool map_changed = false;
  double last_check_s = -1e9;
  double check_clearance_m = 0.0;  // of the remaining-path and back-track checks

  JointPath path;
  JointTrajectory trajectory;
  double tau = 0.0;         // trajectory time
  double time_scale = 1.0;  // < 1 while the map is getting old
  std::vector<Eigen::VectorXd> executed;

  JointPath reflex_path;
  std::size_t reflex_index = 0;
  int escape_link = -1;
  Eigen::Vector3d escape_point_link = Eigen::Vector3d::Zero();
  Eigen::Vector3d escape_direction = Eigen::Vector3d::Zero();
  double escaped_m = 0.0;

  double hold_since = 0.0;
  double last_tick_s = std::numeric_limits<double>::quiet_NaN();
  std::uint64_t plan_id = 0;
  bool plan_posted = false;
  std::unique_ptr<PlanWorker> worker;

  ReflexAssessment assessment;
  // Between a reflex and the first assessment that is not reflexive again: one activation.
  bool reflex_episode = false;
  bool reflex_stop = false;  // replanning after a reflex move: brake at reflex_accel_rad_s2
  bool stale_reflex_braking = false;  // the stale-map hold began in a reflex: brake as hard
  double last_reflex_us = 0.0;
  std::vector<float> reflex_us;
  std::vector<kernels::CapsuleD> body;

  void transition(SupervisorState to, double now, std::string what) {
    if (to == state) return;
    // A stop out of a reflex move brakes as hard as the reflex moved.
    reflex_stop = to == SupervisorState::kReplanning &&
                  (state == SupervisorState::kEscaping || state == SupervisorState::kBackTracking);
    events.push_back({now, state, to, std::move(what)});
    state = to;
    plan_posted = false;
  }
  // Whether the arm is in a reflex: an episode, one of its moves, its blocked hold, or the
  // stop after a move. A stop for another reason then keeps the reflex's braking.
  bool inReflex() const {
    return reflex_episode || state == SupervisorState::kBackTracking ||
           state == SupervisorState::kEscaping ||
           (state == SupervisorState::kHolding && hold == HoldReason::kReflexBlocked) ||
           (state == SupervisorState::kReplanning && reflex_stop);
  }
  void holdFor(HoldReason reason, double now, std::string what) {
    hold = reason;
    hold_since = now;
    transition(SupervisorState::kHolding, now, std::move(what));
  }
  MotionRecord* motion() {
    return motions.empty() || motions.back().end_s >= 0.0 ? nullptr : &motions.back();
  }
  bool atRest(const RobotFeedback& fb) const { return maxAbs(fb.qd) < config.rest_speed_rad_s; }

  SupervisorCommand stopCommand(double decel) const {
    SupervisorCommand c;
    c.stop = true;
    c.acceleration = decel;
    return c;
  }
  SupervisorCommand speedCommand(Eigen::VectorXd qd, double accel) const {
    SupervisorCommand c;
    c.stop = false;
    c.qd = std::move(qd);
    c.acceleration = accel;
    return c;
  }

  // A checker of the newest map's voxels occupied now (and the table) with `clearance_m`
  // beyond the planning config's: the planner checked its paths against the robot itself;
  // these checks are about new obstacles, and the checkers are rebuilt for every new map.
  // The slot holds the snapshot it was built from: keyed by a bare pointer, a new snapshot
  // allocated where a freed one was would find the old map's checker.
  struct MapChecker {
    std::unique_ptr<CollisionChecker> checker;
    std::shared_ptr<const engine::Snapshot> map;
    double clearance_m = 0.0;
  };
  const CollisionChecker& mapChecker(MapChecker& slot, double clearance_m) {
    if (!slot.checker || slot.map != map || slot.clearance_m != clearance_m) {
      CollisionCheckerConfig cc = config.planning.collision;
      cc.map_clearance_m += clearance_m;
      cc.occupied_now_obstacles = true;
      cc.obstacle_min_cost = 2.0f;
      cc.check_self = false;
      cc.self_samples = 0;
      slot.checker = std::make_unique<CollisionChecker>(model, *map, cc);
      slot.map = map;
      slot.clearance_m = clearance_m;
    }
    return *slot.checker;
  }
  // The remaining-path and back-track checks: padded by check_clearance_m.
  MapChecker padded_checker;
  const CollisionChecker& currentChecker() { return mapChecker(padded_checker, check_clearance_m); }
  // The escape's check, unpadded: the padded checker would call every step blocked while the
  // arm is still within the padding of the obstacle it is escaping from.
  MapChecker exact_checker;
  const CollisionChecker& exactChecker() { return mapChecker(exact_checker, 0.0); }

  // Self-collision and the table (an empty map), built on first use: the escape's check.
  std::unique_ptr<engine::DangerMap> empty_map;
  std::unique_ptr<CollisionChecker> self_checker;
  const CollisionChecker& selfChecker() {
    if (!self_checker) {
      empty_map = std::make_unique<engine::DangerMap>(map->config());
      CollisionCheckerConfig cc = config.planning.collision;
      cc.occupied_now_obstacles = false;
      cc.obstacle_min_cost = 2.0f;
      self_checker = std::make_unique<CollisionChecker>(model, *empty_map, cc);
    }
    return *self_checker;
  }

  bool pathFree(const JointPath& p, const Eigen::VectorXd& q_now) {
    if (p.empty()) return false;
    return !firstBlockedMotion(currentChecker(), p, q_now, 0).has_value();
  }

  void acceptPlan(const PlanAnswer& answer, double now, const RobotFeedback& fb) {
    const PlanResult& r = answer.result;
    if (MotionRecord* m = motion()) {
      ++m->plans;
      m->queries.emplace_back(r.planning_s, r.smoothing_s);
      m->planning_s += r.planning_s;
      m->smoothing_s += r.smoothing_s;
      if (!r.ok()) ++m->plan_failures;
    }
    if (!r.ok()) {
      holdFor(HoldReason::kPlannerFailed, now,
              std::string("planner failed: ") + toString(r.status));
      return;
    }
    path = r.path;
    path.front() = fb.q;  // start exactly where the robot is
    // The remainder is checked with half the planning clearance's excess over the guard.
    check_clearance_m = std::max(0.0, answer.clearance_m - 0.5 * config.check_padding_m);
    // Corners are rounded only where the rounded motion passes the same check as the path's
    // remaining motions (TimeParameterizationConfig::blend_deviation_rad).
    const CollisionChecker& checker = currentChecker();
    trajectory = parameterizeTime(model, path, config.timing,
                                  [&checker](const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
                                    return checker.motionFree(a, b);
                                  });
    tau = 0.0;
    executed.assign(1, fb.q);
    hold = HoldReason::kNone;
    if (MotionRecord* m = motion(); m && m->first_motion_s < 0.0) m->first_motion_s = now;
    transition(SupervisorState::kExecuting, now,
               "path of " + std::to_string(path.size()) + " waypoints, " +
                   std::to_string(trajectory.duration()) + " s");
  }

  SupervisorCommand planStep(double now, const RobotFeedback& fb) {
    if (!atRest(fb)) return stopCommand(config.stop_decel_rad_s2);
    PlanRequest request{map, fb.q, *goal,
                        config.planning.seed + static_cast<std::uint32_t>(plan_id), plan_id + 1};
    if (!worker) {
      ++plan_id;
      acceptPlan(runPlanner(model, config, request), now, fb);
      return stopCommand(config.stop_decel_rad_s2);
    }
    if (!plan_posted) {
      ++plan_id;
      worker->post(std::move(request));
      plan_posted = true;
    } else if (auto r = worker->take(); r && r->first == plan_id) {
      acceptPlan(r->second, now, fb);
    }
    return stopCommand(config.stop_decel_rad_s2);
  }

  // Follows `reflex_path` from the robot's position at the reflex speed; true when done.
  bool pursue(const RobotFeedback& fb, Eigen::VectorXd& qd) {
    while (reflex_index + 1 < reflex_path.size() &&
           maxAbs(reflex_path[reflex_index] - fb.q) < 0.02) {
      ++reflex_index;
    }
    const Eigen::VectorXd err = reflex_path[reflex_index] - fb.q;
    double remaining = err.norm();
    for (std::size_t i = reflex_index + 1; i < reflex_path.size(); ++i) {
      remaining += (reflex_path[i] - reflex_path[i - 1]).norm();
    }
    if (reflex_index + 1 == reflex_path.size() && maxAbs(err) < config.goal_tolerance_rad) {
      return true;
    }
    // Leading joint at its reflex speed, braking before the end (v² = 2·a·s).
    const Eigen::VectorXd ratio = err.cwiseAbs().cwiseQuotient(qd_reflex);
    const double lead = std::max(ratio.maxCoeff(), 1e-12);
    Eigen::VectorXd v = err / lead;  // reaches the leading joint's reflex speed
    const double v_norm = v.norm();
    const double v_brake = std::sqrt(2.0 * 0.5 * config.reflex_accel_rad_s2 * remaining);
    if (v_norm > v_brake) v *= v_brake / v_norm;
    qd = v;
    return false;
  }

  // What tripped the worst reflexive obstacle: "Eq. 2", "distance guard" or "new obstacle".
  std::string reflexCause() const {
    if (assessment.worst < 0) return "?";
    const ObstacleRisk& w = assessment.obstacles[static_cast<std::size_t>(assessment.worst)];
    if (w.by_new_obstacle_guard) return "new obstacle";
    if (w.by_guard) return "distance guard";
    return config.reflex_monitor.model == RiskModel::kPaper ? "Eq. 2" : "ISO SSM";
  }
  void startReflex(double now, const RobotFeedback& fb) {
    if (!reflex_episode) {
      if (MotionRecord* m = motion()) ++m->reflex_activations;
      reflex_episode = true;
    }
    const std::string why = "reflex (" + reflexCause() + "): D_risk " +
                            std::to_string(assessment.max_risk) + " at " +
                            std::to_string(assessment.min_distance_m) + " m";
    JointPath back = backtrackPath(executed, config.backtrack_fraction, config.min_backtrack_rad);
    if (!back.empty()) {
      back.front() = fb.q;
      if (pathFree(back, fb.q)) {
        reflex_path = std::move(back);
        reflex_index = 0;
        if (MotionRecord* m = motion()) ++m->backtracks;
        transition(SupervisorState::kBackTracking, now, why + ", back-tracking");
        return;
      }
    }
    startEscape(now, fb, why);
  }

  // Starts the escape if a direction is free (one escape counted); else holds, stopped.
  void startEscape(double now, const RobotFeedback& fb, const std::string& why) {
    aimEscape();
    Eigen::VectorXd qd;
    if (escape_link < 0 || escape_direction.squaredNorm() < 0.5 || !freeEscapeVelocity(fb, qd)) {
      holdReflexBlocked(now, why + ", back-track and escape blocked, holding");
      return;
    }
    if (MotionRecord* m = motion()) ++m->escapes;
    escaped_m = 0.0;
    transition(SupervisorState::kEscaping, now, why + ", escaping");
  }

  // Every motion the reflex could make is blocked: stop and stay stopped (never move blind).
  // The reflex is evaluated again every cycle from the hold; only the hold's start is
  // counted and logged, not each cycle that finds it still blocked.
  void holdReflexBlocked(double now, std::string what) {
    if (state == SupervisorState::kHolding && hold == HoldReason::kReflexBlocked) return;
    if (MotionRecord* m = motion()) ++m->reflex_blocked;
    if (state == SupervisorState::kHolding) {  // held for another reason: log the new one
      events.push_back({now, state, state, what});
    }
    holdFor(HoldReason::kReflexBlocked, now, std::move(what));
  }

  // The capsule of `body` whose surface is nearest to the body point p (body.size() with no
  // body), and p's parameter along that capsule's axis in `t_axis`.
  std::size_t capsuleAt(const Eigen::Vector3d& p, double* t_axis = nullptr) const {
    std::size_t found = body.size();
    double best = std::numeric_limits<double>::infinity();
    for (std::size_t c = 0; c < body.size(); ++c) {
      const auto& cap = body[c];
      const double t = kernels::closestSegmentParameter<double>(p, cap.a, cap.b);
      const double d = std::abs((cap.a + t * (cap.b - cap.a) - p).norm() - cap.radius);
      if (d < best) {
        best = d;
        found = c;
        if (t_axis != nullptr) *t_axis = t;
      }
    }
    return found;
  }

  // The escape's body point and direction from the last assessment: the body point nearest
  // to the worst obstacle, fixed in its link.
  void aimEscape() {
    escape_direction = assessment.escape_direction;
    escape_link = -1;
    if (assessment.worst >= 0) {
      const Eigen::Vector3d p =
          assessment.obstacles[static_cast<std::size_t>(assessment.worst)].nearest_robot_point;
      const std::size_t c = capsuleAt(p);
      if (c < body.size()) escape_link = model.collisionModel()[c].link;
      escape_point_link = poses[static_cast<std::size_t>(escape_link)].inverse() * p;
    }
  }

  // Never escape into the table, the robot itself or other voxels: straight away from the
  // obstacle if that is free for the next stopping distance of motion, else away and up,
  // else up. False (qd undefined) when all three are blocked.
  bool freeEscapeVelocity(const RobotFeedback& fb, Eigen::VectorXd& qd) {
    const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
    for (const Eigen::Vector3d& dir :
         {escape_direction, Eigen::Vector3d((escape_direction + up).normalized()), up}) {
      qd = escapeVelocity(model, fb.q, escape_link, escape_point_link, dir, config.escape_speed_m_s,
                          qd_reflex);
      // Far enough to stop in: braking from the leading joint's speed at the reflex
      // acceleration, plus a margin for the cycle and the command's ramp.
      const double horizon_s = maxAbs(qd) / (2.0 * config.reflex_accel_rad_s2) + 0.03;
      bool free = true;
      for (const double f : {0.5, 1.0}) {
        const Eigen::VectorXd ahead = fb.q + f * horizon_s * qd;
        if (exactChecker().check(ahead) != Contact::kNone || !selfChecker().isFree(ahead)) {
          free = false;
          break;
        }
      }
      if (free) return true;
    }
    return false;
  }

  std::vector<Eigen::Isometry3d> poses;

  void assessReflex(const RobotFeedback& fb) {
    const auto t0 = Clock::now();
    model.forwardKinematics(fb.q, poses);
    model.collisionCapsules(poses, 0.0, body);
    double robot_speed = 0.0;
    if (config.reflex_monitor.model == RiskModel::kIsoSsm) {
      constexpr double kDt = 1e-3;
      std::vector<Eigen::Isometry3d> ahead;
      model.forwardKinematics(fb.q + kDt * fb.qd, ahead);
      std::vector<kernels::CapsuleD> body_ahead;
      model.collisionCapsules(ahead, 0.0, body_ahead);
      for (std::size_t c = 0; c < body.size(); ++c) {
        robot_speed = std::max({robot_speed, (body_ahead[c].a - body[c].a).norm() / kDt,
                                (body_ahead[c].b - body[c].b).norm() / kDt});
      }
    }
    assessment = monitor.assess(body, tracker.obstacles(), map->resolution(), robot_speed);
    last_reflex_us = secondsSince(t0) * 1e6;
    reflex_us.push_back(static_cast<float>(last_reflex_us));
    if (!assessment.reflexive) reflex_episode = false;
    if (MotionRecord* m = motion()) {
      m->min_obstacle_distance_m = std::min(m->min_obstacle_distance_m, assessment.min_distance_m);
    }
  }

  // Speed and separation monitoring: the largest scale of the path's speed (the unscaled
  // joint speeds `qd_path` at `fb.q`) that keeps every tracked obstacle of the last
  // assessment beyond its protective separation. v_r is the speed towards the obstacle of
  // the body point nearest it, from the body's rigid motion (the velocity of a point on a
  // link's axis is affine along it); T_b the time the leading joint takes to brake at
  // stop_decel_rad_s2 (how the scaled path slows).
  std::vector<Eigen::Isometry3d> poses_ahead;
  std::vector<kernels::CapsuleD> body_ahead;
  double ssmScale(const RobotFeedback& fb, const Eigen::VectorXd& qd_path) {
    const SpeedSeparationConfig& c = config.speed_separation;
    if (assessment.obstacles.empty() || body.empty()) return 1.0;
    constexpr double kDt = 1e-3;
    model.forwardKinematics(fb.q + kDt * qd_path, poses_ahead);
    model.collisionCapsules(poses_ahead, 0.0, body_ahead);
    const double braking_s = maxAbs(qd_path) / config.stop_decel_rad_s2;
    double scale = 1.0;
    for (const ObstacleRisk& r : assessment.obstacles) {
      const TrackedObstacle* ob = nullptr;
      for (const TrackedObstacle& t : tracker.obstacles()) {
        if (t.id == r.obstacle_id) ob = &t;
      }
      const bool measured = ob != nullptr && velocityMeasured(*ob, config.reflex_monitor);
      // A fragment too small for the tracker ever to measure its velocity (flying pixels,
      // `ReflexConfig::new_obstacle_min_voxels`) counts as still, as for the reflex's
      // new-obstacle guard; the 5 cm guard and Z_d + Z_r still keep the arm off it.
      const bool fragment =
          ob != nullptr && ob->voxels.size() < config.reflex_monitor.new_obstacle_min_voxels;
      const double v_h = measured || fragment ? std::max(r.speed_m_s, c.min_human_speed_m_s)
                                              : c.unmeasured_human_speed_m_s;
      // The body point nearest the obstacle: on the capsule whose surface it lies on.
      double t_best = 0.0;
      const std::size_t cap = capsuleAt(r.nearest_robot_point, &t_best);
      const Eigen::Vector3d va = (body_ahead[cap].a - body[cap].a) / kDt;
      const Eigen::Vector3d vb = (body_ahead[cap].b - body[cap].b) / kDt;
      const Eigen::Vector3d v = (1.0 - t_best) * va + t_best * vb;
      const double v_r = std::max(0.0, -v.dot(r.away));  // `away` points obstacle → body
      scale = std::min(scale, ssmSpeedScale(c, r.distance_m, v_h, v_r, braking_s));
    }
    return scale;
  }

  SupervisorCommand tick(double now, const RobotFeedback& fb);
};

SupervisorCommand Supervisor::Impl::tick(double now, const RobotFeedback& fb) {
  const double dt = std::isfinite(last_tick_s) ? std::clamp(now - last_tick_s, 0.0, 0.1) : 0.0;
  last_tick_s = now;
  if (state == SupervisorState::kHolding && hold == HoldReason::kReflexBlocked) {
    if (MotionRecord* m = motion()) m->reflex_blocked_s += dt;  // the last cycle was held
  }
  {
    std::lock_guard<std::mutex> lock(map_mutex);
    if (pending_map) {
      map = std::move(pending_map);
      pending_map.reset();
      map_changed = true;
      tracker.update(*map);
    }
  }

  // Lost robot state: stop whatever else is going on.
  const int n = model.numJoints();
  if (!fb.valid || !(now - fb.stamp_s <= config.state_timeout_s) || fb.q.size() != n ||
      fb.qd.size() != n) {
    transition(SupervisorState::kStopped, now, "no fresh robot state");
    return stopCommand(config.reflex_accel_rad_s2);
  }
  if (state == SupervisorState::kStopped) {
    if (goal) {
      holdFor(HoldReason::kLostRobotState, now, "robot state back");
    } else {
      transition(SupervisorState::kIdle, now, "robot state back");
    }
  }
  if (!goal) {
    transition(SupervisorState::kIdle, now, "no goal");
    return stopCommand(config.stop_decel_rad_s2);
  }
  if (!map) {
    if (state != SupervisorState::kHolding || hold != HoldReason::kNoMap) {
      holdFor(HoldReason::kNoMap, now, "no map yet");
    }
    return stopCommand(config.stop_decel_rad_s2);
  }

  // Map freshness: slow down, then stop and hold.
  const double map_age = now - map->latestStamp();
  if (map_age > config.map_stop_after_s) {
    if (state != SupervisorState::kHolding || hold != HoldReason::kStaleMap) {
      // A map that goes stale in a reflex (near an obstacle) stops the arm as hard as the
      // reflex brakes, not at the ordinary deceleration.
      stale_reflex_braking = inReflex();
      holdFor(HoldReason::kStaleMap, now, "map " + std::to_string(map_age) + " s old");
    }
    return stopCommand(stale_reflex_braking ? config.reflex_accel_rad_s2
                                            : config.stop_decel_rad_s2);
  }
  {
    const double target = map_age <= config.map_slowdown_after_s
                              ? 1.0
                              : 1.0 - (map_age - config.map_slowdown_after_s) /
                                          (config.map_stop_after_s - config.map_slowdown_after_s);
    time_scale = std::clamp(target, 0.0, 1.0);
  }

  // The reflex layer: at control rate, overriding everything else. Speed and separation
  // monitoring uses the same assessment.
  if (config.reflex || config.speed_separation.enabled) assessReflex(fb);
  if (config.reflex) {
    if (assessment.reflexive) {
      switch (state) {
        case SupervisorState::kPlanning:
        case SupervisorState::kExecuting:
        case SupervisorState::kReplanning:
        case SupervisorState::kHolding:
          startReflex(now, fb);
          break;
        case SupervisorState::kBackTracking:
          // Keep going back while that stretch stays free; otherwise escape.
          if (map_changed) {
            map_changed = false;
            const JointPath rest(reflex_path.begin() + static_cast<std::ptrdiff_t>(reflex_index),
                                 reflex_path.end());
            if (!pathFree(rest, fb.q)) startEscape(now, fb, "back-track blocked");
          }
          break;
        default:
          break;
      }
    }
  }

  if (state == SupervisorState::kExecuting && !executed.empty() &&
      maxAbs(fb.q - executed.back()) > 0.005) {
    executed.push_back(fb.q);
  }

  SupervisorCommand out = stopCommand(config.stop_decel_rad_s2);
  switch (state) {
    case SupervisorState::kIdle:
      break;
    case SupervisorState::kPlanning:
      out = planStep(now, fb);
      break;
    case SupervisorState::kReplanning:
      if (atRest(fb)) {
        transition(SupervisorState::kPlanning, now, "at rest");
        out = planStep(now, fb);
      } else if (reflex_stop) {
        out = stopCommand(config.reflex_accel_rad_s2);
      }
      break;
    case SupervisorState::kHolding: {
      const bool retry =
          (hold == HoldReason::kPlannerFailed && now - hold_since >= config.hold_retry_s) ||
          (hold == HoldReason::kStaleMap && map_age <= config.map_slowdown_after_s) ||
          hold == HoldReason::kNoMap || hold == HoldReason::kLostRobotState ||
          (hold == HoldReason::kReflexBlocked && !assessment.reflexive);
      if (retry && atRest(fb)) {
        transition(SupervisorState::kPlanning, now, std::string("retry after ") + toString(hold));
        out = planStep(now, fb);
      } else if (hold == HoldReason::kReflexBlocked) {
        out = stopCommand(config.reflex_accel_rad_s2);  // brakes as hard as the reflex moves
      }
      break;
    }
    case SupervisorState::kExecuting: {
      double scale = time_scale;
      Eigen::VectorXd q_ref, qd_ref, qdd_ref;
      if (config.speed_separation.enabled) {
        trajectory.sample(tau, q_ref, qd_ref, qdd_ref);
        const double ssm = ssmScale(fb, qd_ref);
        if (MotionRecord* m = motion(); m != nullptr && ssm < 1.0) {
          m->ssm_limited_s += dt;
          if (ssm == 0.0) m->ssm_stopped_s += dt;
        }
        scale = std::min(scale, ssm);
      }
      tau += dt * scale;
      trajectory.sample(tau, q_ref, qd_ref, qdd_ref);
      if (tau >= trajectory.duration() && maxAbs(fb.q - *goal) < config.goal_tolerance_rad) {
        if (MotionRecord* m = motion()) {
          m->end_s = now;
          m->reached = true;
        }
        goal.reset();
        path.clear();
        transition(SupervisorState::kIdle, now, "goal reached");
        break;
      }
      if (config.check_remaining_path && map_changed &&
          now - last_check_s >= config.check_period_s) {
        last_check_s = now;
        map_changed = false;
        std::size_t next = 0;
        const auto& times = trajectory.waypointTimes();
        while (next < times.size() && times[next] <= tau) ++next;
        next = std::min(next, path.size() - 1);
        if (const auto blocked = firstBlockedMotion(currentChecker(), path, fb.q, next)) {
          if (MotionRecord* m = motion()) ++m->replans;
          transition(SupervisorState::kReplanning, now,
                     "remaining path blocked at waypoint " + std::to_string(blocked->waypoint));
          break;
        }
      }
      out = speedCommand(scale * qd_ref + config.position_gain_per_s * (q_ref - fb.q),
                         config.stop_decel_rad_s2);
      break;
    }
    case SupervisorState::kBackTracking: {
      Eigen::VectorXd qd;
      if (pursue(fb, qd)) {
        transition(SupervisorState::kReplanning, now, "back-track done");
        break;
      }
      out = speedCommand(time_scale * qd, config.reflex_accel_rad_s2);
      break;
    }
    case SupervisorState::kEscaping: {
      if (assessment.reflexive && assessment.escape_direction.squaredNorm() > 0.5) {
        escape_direction = assessment.escape_direction;
      }
      if (escape_link < 0 || escape_direction.squaredNorm() < 0.5 ||
          (escaped_m >= config.escape_distance_m && !assessment.reflexive) ||
          escaped_m >= 3.0 * config.escape_distance_m) {
        transition(SupervisorState::kReplanning, now, "escape done");
        break;
      }
      Eigen::VectorXd qd;
      if (!freeEscapeVelocity(fb, qd)) {
        holdReflexBlocked(now, "escape blocked, holding");
        out = stopCommand(config.reflex_accel_rad_s2);
        break;
      }
      escaped_m += config.escape_speed_m_s * dt;
      out = speedCommand(qd, config.reflex_accel_rad_s2);
      break;
    }
    case SupervisorState::kStopped:
      out = stopCommand(config.reflex_accel_rad_s2);
      break;
  }
  return out;
}

Supervisor::Supervisor(const RobotModel& model, SupervisorConfig config)
    : impl_(std::make_unique<Impl>(model, std::move(config))) {}

Supervisor::~Supervisor() = default;

void Supervisor::setGoal(const Eigen::VectorXd& q_goal, double now_s) {
  const RobotModel& model = impl_->model;
  if (q_goal.size() != model.numJoints()) {
    throw makeError("Supervisor::setGoal: goal has ", q_goal.size(), " joints, the robot has ",
                    model.numJoints());
  }
  if (!model.withinLimits(q_goal)) {
    throw makeError("Supervisor::setGoal: goal outside the joint limits");
  }
  Impl& s = *impl_;
  if (MotionRecord* m = s.motion()) m->end_s = now_s;  // superseded
  s.goal = q_goal;
  MotionRecord record;
  record.goal = q_goal;
  record.start_s = now_s;
  s.motions.push_back(record);
  s.transition(SupervisorState::kReplanning, now_s, "new goal");
}

void Supervisor::cancel(double now_s) {
  Impl& s = *impl_;
  if (MotionRecord* m = s.motion()) m->end_s = now_s;
  s.goal.reset();
  s.path.clear();
  s.transition(SupervisorState::kIdle, now_s, "cancelled");
}

void Supervisor::onMap(std::shared_ptr<const engine::Snapshot> map) {
  if (!map) return;
  std::lock_guard<std::mutex> lock(impl_->map_mutex);
  const auto& newest = impl_->pending_map ? impl_->pending_map : impl_->map;
  if (newest && map->latestStamp() <= newest->latestStamp()) return;
  impl_->pending_map = std::move(map);
}

SupervisorCommand Supervisor::tick(double now_s, const RobotFeedback& robot) {
  return impl_->tick(now_s, robot);
}

SupervisorState Supervisor::state() const noexcept { return impl_->state; }
HoldReason Supervisor::holdReason() const noexcept { return impl_->hold; }
const std::vector<MotionRecord>& Supervisor::motions() const noexcept { return impl_->motions; }
const std::vector<SupervisorEvent>& Supervisor::events() const noexcept { return impl_->events; }
const ReflexAssessment& Supervisor::lastAssessment() const noexcept { return impl_->assessment; }
const ObstacleTracker& Supervisor::tracker() const noexcept { return impl_->tracker; }
const JointPath& Supervisor::currentPath() const noexcept { return impl_->path; }
double Supervisor::lastReflexCheckUs() const noexcept { return impl_->last_reflex_us; }
const std::vector<float>& Supervisor::reflexCheckTimesUs() const noexcept {
  return impl_->reflex_us;
}
const SupervisorConfig& Supervisor::config() const noexcept { return impl_->config; }

JointPath Supervisor::backtrackPath(const std::vector<Eigen::VectorXd>& executed, double fraction,
                                    double min_length_rad) {
  if (executed.size() < 2) return {};
  double total = 0.0;
  for (std::size_t i = 1; i < executed.size(); ++i) {
    total += (executed[i] - executed[i - 1]).norm();
  }
  const double want = fraction * total;
  if (!(want >= min_length_rad) || want <= 0.0) return {};
  JointPath out{executed.back()};
  double done = 0.0;
  for (std::size_t i = executed.size() - 1; i > 0; --i) {
    const double seg = (executed[i] - executed[i - 1]).norm();
    if (done + seg >= want) {
      const double f = seg > 0.0 ? (want - done) / seg : 0.0;
      out.push_back(executed[i] + f * (executed[i - 1] - executed[i]));
      return out;
    }
    done += seg;
    out.push_back(executed[i - 1]);
  }
  return out;
}

Eigen::VectorXd Supervisor::escapeVelocity(const RobotModel& model, const Eigen::VectorXd& q,
                                           int link, const Eigen::Vector3d& point_link,
                                           const Eigen::Vector3d& direction_base, double speed_m_s,
                                           const Eigen::VectorXd& qd_max) {
  const int n = model.numJoints();
  std::vector<Eigen::Isometry3d> poses;
  model.forwardKinematics(q, poses);
  const Eigen::Vector3d p0 = poses[static_cast<std::size_t>(link)] * point_link;
  Eigen::MatrixXd J(3, n);
  constexpr double kH = 1e-6;
  for (int j = 0; j < n; ++j) {
    Eigen::VectorXd qh = q;
    qh(j) += kH;
    model.forwardKinematics(qh, poses);
    J.col(j) = (poses[static_cast<std::size_t>(link)] * point_link - p0) / kH;
  }
  // Damped least squares: the point's motion along the direction, bounded near singularities.
  constexpr double kDamping = 0.05;
  const Eigen::Vector3d v = speed_m_s * direction_base.normalized();
  const Eigen::Matrix3d JJt = J * J.transpose() + kDamping * kDamping * Eigen::Matrix3d::Identity();
  Eigen::VectorXd qd = J.transpose() * JJt.ldlt().solve(v);
  double scale = 1.0;
  for (int j = 0; j < n; ++j) {
    if (std::abs(qd(j)) > qd_max(j)) scale = std::min(scale, qd_max(j) / std::abs(qd(j)));
  }
  return scale * qd;
}

}  // namespace dangermap::planners
