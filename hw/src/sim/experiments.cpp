#include "dangermap/hw/sim/experiments.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <string_view>

#include "dangermap/engine/danger_map.hpp"
#include "dangermap/error.hpp"
#include "dangermap/kernels/capsules.hpp"
#include "dangermap/planners/collision_checker.hpp"

namespace dangermap::hw::sim {

namespace {

using Clock = std::chrono::steady_clock;

Eigen::VectorXd toVector(const Joint6& q) { return Eigen::Map<const Eigen::VectorXd>(q.data(), 6); }

// Uniform in [0, 1) from the generator's top 53 bits (the same on every platform).
double uniform01(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * 0x1.0p-53; }
double uniform(std::mt19937_64& rng, double lo, double hi) {
  return lo + (hi - lo) * uniform01(rng);
}

// The tool pointing down at p, turned with the base (its x axis radial), so that points at
// the same radius and height differ by a base rotation only.
Eigen::Isometry3d toolDown(const Eigen::Vector3d& p) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = (Eigen::AngleAxisd(std::atan2(p.y(), p.x()), Eigen::Vector3d::UnitZ()) *
                Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  T.translation() = p;
  return T;
}

void checkRange(const char* what, double lo, double hi) {
  if (!(lo > 0.0) || !(hi >= lo) || !std::isfinite(hi)) {
    throw makeError("PersonModel: ", what, " range must satisfy 0 < min <= max, got [", lo, ", ",
                    hi, "]");
  }
}

// The exact distance between the robot's body and the scenario's obstacles (humans, static
// boxes); the table is not an obstacle here.
// The exact distance between the robot's body and one human arm.
double humanSeparation(const HumanArm& arm, const HumanArmState& s,
                       const std::vector<kernels::CapsuleD>& body) {
  double best = std::numeric_limits<double>::infinity();
  const kernels::CapsuleD forearm{s.wrist_base, s.elbow_base, arm.forearm_radius_m};
  for (const auto& c : body) {
    best = std::min({best, kernels::capsuleCapsuleDistance(c, forearm),
                     kernels::capsuleSphereDistance(c, s.hand_centre_base, arm.hand_radius_m)});
  }
  return best;
}

double obstacleSeparation(const Workcell& wc, const std::vector<kernels::CapsuleD>& body) {
  double best = std::numeric_limits<double>::infinity();
  const auto& sc = wc.scenario();
  for (std::size_t i = 0; i < sc.humans.size(); ++i) {
    best = std::min(best, humanSeparation(sc.humans[i], wc.humanAt(i, wc.time()), body));
  }
  for (const StaticBox& b : sc.static_boxes) {
    for (const auto& c : body) {
      best = std::min(best, kernels::capsuleBoxDistance(c, b.size_m, b.T_base_box));
    }
  }
  return best;
}

// The collision-free (table, self) IK solution of `T` nearest to `seed`.
std::optional<Eigen::VectorXd> freeSolution(const planners::RobotModel& model,
                                            const planners::CollisionChecker& checker,
                                            const Eigen::Isometry3d& T,
                                            const Eigen::VectorXd& seed) {
  std::vector<Eigen::VectorXd> free;
  for (const Eigen::VectorXd& q : model.inverseKinematics(T, seed)) {
    if (checker.isFree(q)) free.push_back(q);
  }
  if (free.empty()) return std::nullopt;
  return model.nearestSolution(free, seed);
}

}  // namespace

ExperimentEndpoints experimentEndpoints(const planners::RobotModel& model,
                                        const ExperimentsConfig& config,
                                        const Eigen::VectorXd& home) {
  engine::DangerMap empty{engine::MapConfig{}};
  empty.apply(engine::FrameUpdate{});
  const planners::CollisionChecker checker(model, *empty.publish());
  // The pair of free solutions with the shortest joint motion between them (the direct
  // motion is then a turn of the base and the last wrist joint), nearest to `home` on a tie.
  std::optional<ExperimentEndpoints> best;
  double best_score = std::numeric_limits<double>::infinity();
  for (const Eigen::VectorXd& q_a : model.inverseKinematics(toolDown(config.a_base), home)) {
    if (!checker.isFree(q_a)) continue;
    const auto q_b = freeSolution(model, checker, toolDown(config.b_base), q_a);
    if (!q_b) continue;
    const double score = (*q_b - q_a).norm() + 1e-3 * (q_a - home).norm();
    if (score < best_score) {
      best_score = score;
      best = ExperimentEndpoints{q_a, *q_b};
    }
  }
  if (!best) {
    throw makeError("experiments: points A [", config.a_base.transpose(), "] and B [",
                    config.b_base.transpose(), "] have no collision-free IK solutions");
  }
  return *best;
}

namespace {

Joint6 toJoint6(const Eigen::VectorXd& q) {
  Joint6 out{};
  for (int j = 0; j < 6; ++j) out[static_cast<std::size_t>(j)] = q(j);
  return out;
}

}  // namespace

void PersonModel::validate() const {
  if (zones.empty()) throw makeError("PersonModel: needs at least one zone");
  for (const ReachZone& z : zones) {
    if (!(z.weight > 0.0) || !std::isfinite(z.weight)) {
      throw makeError("PersonModel: zone '", z.name, "' weight must be > 0, got ", z.weight);
    }
    if (!((z.max_base - z.min_base).minCoeff() >= 0.0)) {
      throw makeError("PersonModel: zone '", z.name, "' needs min <= max");
    }
  }
  checkRange("reach_s", reach_s_min, reach_s_max);
  checkRange("hold_s", hold_s_min, hold_s_max);
  checkRange("pause_s", pause_s_min, pause_s_max);
}

std::vector<HandWaypoint> personWaypoints(const PersonModel& person, std::uint64_t seed,
                                          double duration_s, std::vector<int>* zones) {
  person.validate();
  std::mt19937_64 rng(seed ^ 0x9e3779b97f4a7c15ULL);
  double total_weight = 0.0;
  for (const ReachZone& z : person.zones) total_weight += z.weight;
  std::vector<HandWaypoint> out{{0.0, person.rest_base}};
  double t = 0.0;
  while (t < duration_s) {
    t += uniform(rng, person.pause_s_min, person.pause_s_max);
    out.push_back({t, person.rest_base});
    double pick = uniform01(rng) * total_weight;
    std::size_t zone = 0;
    while (zone + 1 < person.zones.size() && pick >= person.zones[zone].weight) {
      pick -= person.zones[zone].weight;
      ++zone;
    }
    const ReachZone& z = person.zones[zone];
    Eigen::Vector3d target;
    for (int k = 0; k < 3; ++k) target(k) = uniform(rng, z.min_base(k), z.max_base(k));
    t += uniform(rng, person.reach_s_min, person.reach_s_max);
    out.push_back({t, target});
    t += uniform(rng, person.hold_s_min, person.hold_s_max);
    out.push_back({t, target});
    t += uniform(rng, person.reach_s_min, person.reach_s_max);
    out.push_back({t, person.rest_base});
    if (zones) zones->push_back(static_cast<int>(zone));
  }
  return out;
}

void ExperimentsConfig::validate() const {
  if (returns < 1) throw makeError("ExperimentsConfig: returns must be >= 1, got ", returns);
  for (const std::string& e : experiments) {
    if (e != "exp1" && e != "exp2" && e != "exp3" && e != "direct") {
      throw makeError("ExperimentsConfig: unknown experiment '", e,
                      "' (expected exp1, exp2, exp3 or direct)");
    }
  }
  if (!(warmup_s >= 0.0) || !(dwell_s >= 0.0) || !(leg_timeout_s > 0.0)) {
    throw makeError("ExperimentsConfig: warmup_s, dwell_s must be >= 0 and leg_timeout_s > 0");
  }
  person.validate();
  loop.validate();
}

MeanStd MeanStd::of(const std::vector<double>& values) {
  MeanStd out;
  out.n = values.size();
  if (values.empty()) return out;
  out.mean = std::accumulate(values.begin(), values.end(), 0.0) / static_cast<double>(out.n);
  if (out.n > 1) {
    double ss = 0.0;
    for (double v : values) ss += (v - out.mean) * (v - out.mean);
    out.std = std::sqrt(ss / static_cast<double>(out.n - 1));  // sample standard deviation
  }
  return out;
}

ExperimentsReport runExperiments(const WorkcellConfig& workcell, const ExperimentsConfig& config,
                                 const ExperimentProgressFn& progress) {
  config.validate();
  const ExperimentEndpoints ends =
      experimentEndpoints(planners::RobotModel::fromFile(workcell.urdf_path), config,
                          toVector(workcell.controller.q_initial_rad));
  ExperimentsReport report;
  report.returns = config.returns;
  report.seed = config.seed;
  report.a_base = config.a_base;
  report.b_base = config.b_base;
  // Long enough for every leg to time out; the person's path covers it.
  const double horizon =
      config.warmup_s + 2.0 * config.returns * (config.leg_timeout_s + config.dwell_s) + 10.0;

  for (const std::string& name : config.experiments) {
    const auto t_wall = Clock::now();
    ExperimentResult res;
    res.name = name;
    Scenario sc;
    sc.name = name;
    sc.duration_s = horizon;
    ClosedLoopConfig lc = config.loop;
    lc.supervisor.planning.seed = static_cast<std::uint32_t>(config.seed);
    lc.supervisor.planner =
        name == "exp3" ? planners::PlannerKind::kPredictive : planners::PlannerKind::kReactive;
    lc.supervisor.reflex = name == "exp3";
    if (name == "exp1") {
      sc.static_boxes.push_back(config.static_obstacle);
      res.description = "reactive planner, static obstacle";
    } else if (name == "exp2" || name == "exp3") {
      HumanArm arm = config.arm;
      arm.random_reach.reset();
      arm.loop = false;
      arm.waypoints = personWaypoints(config.person, config.seed, horizon);
      sc.humans.push_back(arm);
      res.description = name == "exp2" ? "reactive planner, dynamic obstacle"
                                       : "predictive + reflexive, dynamic obstacle";
    } else {
      res.description = "direct, no obstacle";
    }
    WorkcellConfig wc = workcell;
    wc.controller.q_initial_rad = toJoint6(ends.q_a);
    wc.seed = config.seed;
    ClosedLoop loop(wc, sc, lc);
    double min_sep = std::numeric_limits<double>::infinity();
    std::vector<kernels::CapsuleD> body;
    const auto stepUntil = [&](const std::function<bool()>& done, double until_s) {
      while (loop.time() < until_s - 1e-9 && !done()) {
        loop.step();
        body = loop.workcell().robot().collisionCapsules(
            toVector(loop.workcell().controller().status().q));
        min_sep = std::min(min_sep, obstacleSeparation(loop.workcell(), body));
      }
    };
    stepUntil([] { return false; }, config.warmup_s);
    const std::size_t path_from = loop.toolPath().size();
    planners::Supervisor& sup = loop.supervisor();
    if (progress) progress(name, 0, config.returns);
    for (int r = 0; r < config.returns; ++r) {
      double execution = 0.0;
      bool complete = true;
      for (const Eigen::VectorXd* goal : {&ends.q_b, &ends.q_a}) {
        sup.setGoal(*goal, loop.time());
        const std::size_t m = sup.motions().size() - 1;
        stepUntil([&] { return sup.state() == planners::SupervisorState::kIdle; },
                  loop.time() + config.leg_timeout_s);
        const planners::MotionRecord rec = sup.motions()[m];
        if (!rec.reached) {
          sup.cancel(loop.time());
          ++res.legs_abandoned;
          complete = false;
        } else {
          execution += rec.executionTime();
        }
        stepUntil([] { return false; }, loop.time() + config.dwell_s);
      }
      if (complete) {
        res.execution_s.push_back(execution);
        ++res.returns_completed;
      }
      if (progress) progress(name, r + 1, config.returns);
    }
    for (const planners::MotionRecord& m : sup.motions()) {
      for (const auto& [p, s] : m.queries) {
        res.planning_s.push_back(p);
        res.smoothing_s.push_back(s);
      }
      res.reflex_activations += m.reflex_activations;
      res.backtracks += m.backtracks;
      res.escapes += m.escapes;
      res.reflex_blocked += m.reflex_blocked;
      res.reflex_blocked_s += m.reflex_blocked_s;
      res.ssm_limited_s += m.ssm_limited_s;
      res.ssm_stopped_s += m.ssm_stopped_s;
      res.replans += m.replans;
      res.plan_failures += m.plan_failures;
    }
    res.contacts = loop.workcell().controller().status().contact_onsets;
    res.min_separation_m = min_sep;
    for (std::size_t i = path_from; i < loop.toolPath().size(); ++i) {
      res.tool_path.push_back(loop.toolPath()[i].second);
    }
    res.resolution_m = loop.integrator().map().resolution();
    loop.integrator().map().forEachCosted(
        [&](const kernels::VoxelKey& k, float c) { res.danger.emplace_back(k, c); });
    std::sort(res.danger.begin(), res.danger.end(),
              [](const auto& a, const auto& b) { return a.first < b.first; });
    res.reflex_check_us = sup.reflexCheckTimesUs();
    res.loop = loop.stats();
    res.events = sup.events();
    res.simulated_s = loop.time();
    res.wall_s = std::chrono::duration<double>(Clock::now() - t_wall).count();
    report.experiments.push_back(std::move(res));
  }
  return report;
}

void IntrusionConfig::validate() const {
  if (trials < 1) throw makeError("IntrusionConfig: trials must be >= 1, got ", trials);
  if (!(appear_distance_m > 0.0) || !(appear_clearance_m >= 0.0) || !(hand_speed_m_s > 0.0) ||
      !(approach_m > 0.0) || !(trial_s > 0.0) || !(appear_after_s_min >= 0.0) ||
      !(appear_after_s_max >= appear_after_s_min) || !(warmup_s >= 0.0)) {
    throw makeError(
        "IntrusionConfig: distances, speed and times must be positive, and "
        "appear_after_s_min <= appear_after_s_max");
  }
  experiment.validate();
}

IntrusionReport runIntrusion(const WorkcellConfig& workcell, const IntrusionConfig& config,
                             const ExperimentProgressFn& progress) {
  config.validate();
  const ExperimentsConfig& ec = config.experiment;
  const ExperimentEndpoints ends =
      experimentEndpoints(planners::RobotModel::fromFile(workcell.urdf_path), ec,
                          toVector(workcell.controller.q_initial_rad));
  IntrusionReport report;
  // Below the table top, inside its footprint: no camera sees it.
  const Eigen::Vector3d hidden(0.45, 0.0, -0.35);
  for (int trial = 0; trial < config.trials; ++trial) {
    std::mt19937_64 rng(config.seed * 1000003ULL + static_cast<std::uint64_t>(trial));
    const double appear_after = uniform(rng, config.appear_after_s_min, config.appear_after_s_max);
    const double azimuth = uniform(rng, -0.5 * M_PI, 0.5 * M_PI);  // from the person's side
    const double elevation = uniform(rng, -0.3, 0.5);

    Scenario sc;
    sc.name = "intrusion";
    sc.duration_s = config.warmup_s + config.trial_s + 1.0;
    HumanArm arm = ec.arm;
    arm.random_reach.reset();
    arm.waypoints = {{0.0, hidden}};
    sc.humans.push_back(arm);
    ClosedLoopConfig lc = ec.loop;
    lc.caution.keep_away_m = 0.0;
    lc.supervisor.planner = planners::PlannerKind::kPredictive;
    lc.supervisor.reflex = true;
    lc.supervisor.check_remaining_path = false;  // the reflex alone
    lc.supervisor.planning.seed = static_cast<std::uint32_t>(config.seed + trial);
    WorkcellConfig wc = workcell;
    wc.controller.q_initial_rad = toJoint6(ends.q_a);
    wc.seed = config.seed + static_cast<std::uint64_t>(trial);
    ClosedLoop loop(wc, sc, lc);
    report.camera_period_s = 1e9;
    for (const auto& cam : loop.workcell().cameras()) {
      report.camera_period_s = std::min(report.camera_period_s, 1.0 / cam.model.rate_hz);
    }

    IntrusionTrial out;
    const double t_start = config.warmup_s;
    out.appear_s = t_start + appear_after;
    bool placed = false;
    Eigen::Vector3d p0 = hidden, dir = Eigen::Vector3d::Zero();
    const Workcell& cell = loop.workcell();
    loop.workcell().setHumanMotion([&](std::size_t, double t) {
      Eigen::Vector3d hand = hidden;
      Eigen::Vector3d v = Eigen::Vector3d::Zero();
      if (t >= out.appear_s) {
        if (!placed) {
          // Where the tool is as the hand appears: the controller's latest state. The trial's
          // direction is redrawn (from its own generator) while hand or forearm would appear
          // nearer than appear_clearance_m to any part of the arm: the trial is about the
          // reflex outrunning a hand, not about a hand that appears touching the arm.
          const Eigen::VectorXd q = toVector(cell.controller().status().q);
          const Eigen::Vector3d tool = cell.robot().toolPose(q).translation();
          const auto body = cell.robot().collisionCapsules(q);
          std::mt19937_64 redraw(rng());
          double az = azimuth, el = elevation, best_clearance = -1.0;
          for (int attempt = 0; attempt < 64; ++attempt) {
            const Eigen::Vector3d u(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az),
                                    std::sin(el));
            Eigen::Vector3d c = tool + config.appear_distance_m * u;
            c.z() = std::max(c.z(), 0.08);
            const Eigen::Vector3d d = (tool - c).normalized();
            const double clearance =
                humanSeparation(arm, humanArmFromHand(arm, c, config.hand_speed_m_s * d), body);
            if (clearance > best_clearance) {
              best_clearance = clearance;
              p0 = c;
              dir = d;
            }
            if (clearance >= config.appear_clearance_m) break;
            az = uniform(redraw, -0.5 * M_PI, 0.5 * M_PI);
            el = uniform(redraw, -0.3, 0.5);
          }
          out.appear_clearance_m = best_clearance;
          placed = true;
        }
        const double travelled =
            std::min(config.hand_speed_m_s * (t - out.appear_s), config.approach_m);
        hand = p0 + travelled * dir;
        if (travelled < config.approach_m) v = config.hand_speed_m_s * dir;
      }
      return humanArmFromHand(arm, hand, v);
    });

    double min_sep = std::numeric_limits<double>::infinity();
    loop.advanceTo(t_start);
    loop.supervisor().setGoal(ends.q_b, loop.time());
    while (loop.time() < t_start + config.trial_s) {
      loop.step();
      if (loop.time() >= out.appear_s) {
        const auto body = cell.robot().collisionCapsules(toVector(cell.controller().status().q));
        min_sep = std::min(min_sep, obstacleSeparation(cell, body));
      }
    }
    for (const auto& [delivered, stamp] : loop.mapDeliveries()) {
      if (stamp >= out.appear_s && (out.first_frame_s < 0.0 || stamp < out.first_frame_s)) {
        out.first_frame_s = stamp;
      }
    }
    // A reflex's reason reads "reflex (<rule>): …" (SupervisorEvent::what).
    constexpr std::string_view kPrefix = "reflex (";
    for (const auto& e : loop.supervisor().events()) {
      // A reflex that finds every motion blocked holds the arm stopped: its stop is the
      // reflex's first command too.
      const bool reflex_command =
          e.to == planners::SupervisorState::kBackTracking ||
          e.to == planners::SupervisorState::kEscaping ||
          (e.to == planners::SupervisorState::kHolding && e.what.rfind(kPrefix, 0) == 0);
      if (e.t_s >= out.appear_s && reflex_command) {
        out.first_reflex_s = e.t_s;
        const std::size_t open = e.what.find(kPrefix);
        const std::size_t close = e.what.find(')', open);
        if (open != std::string::npos && close != std::string::npos) {
          const std::size_t from = open + kPrefix.size();
          out.reflex_rule = e.what.substr(from, close - from);
        }
        out.reflex_move = e.to == planners::SupervisorState::kBackTracking ? "back-track"
                          : e.to == planners::SupervisorState::kEscaping   ? "escape"
                                                                           : "hold";
        break;
      }
    }
    if (out.first_reflex_s >= 0.0 && out.first_frame_s >= 0.0) {
      out.reaction_s = out.first_reflex_s - out.first_frame_s;
    }
    out.contacts = cell.controller().status().contact_onsets;
    out.min_separation_m = min_sep;
    const auto& us = loop.supervisor().reflexCheckTimesUs();
    report.reflex_check_us.insert(report.reflex_check_us.end(), us.begin(), us.end());
    report.trials.push_back(out);
    if (progress) progress("intrusion", trial + 1, config.trials);
  }
  return report;
}

}  // namespace dangermap::hw::sim
