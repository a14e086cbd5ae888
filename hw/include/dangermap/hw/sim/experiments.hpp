#pragma once
/// @file
/// The paper's whole-system experiments (Section IV-C, Table II) in the simulated workcell,
/// and the sudden-intrusion trials of the reflex.
///
/// Points A and B lie in front of the robot with a blocking region between them; the robot
/// makes `returns` A→B→A returns in each experiment:
///   - exp1: the reactive planner, a static box on the direct path;
///   - exp2: the reactive planner, a person reaching into the blocking region;
///   - exp3: predictive planning + the reflex, the identical person (same seed);
///   - direct: the reactive planner, no obstacle.
///
/// The person (`PersonModel`) stands in front of the table. From a resting hand position they
/// reach into one of three zones of the blocking region — chosen with fixed weights (often,
/// sometimes, rarely) — hold there, withdraw and pause; travel, hold and pause times are
/// drawn uniformly from their ranges. They do not push their hand into the arm (see
/// `CautionConfig`). The same model and weights serve every experiment and seed.

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "dangermap/hw/sim/closed_loop.hpp"
#include "dangermap/hw/sim/scenario.hpp"

namespace dangermap::hw::sim {

/// A zone the person reaches into: an axis-aligned box (base frame) and its weight.
struct ReachZone {
  std::string name;                                    ///< "often", "sometimes", "rarely"
  Eigen::Vector3d min_base = Eigen::Vector3d::Zero();  ///< low corner, metres
  Eigen::Vector3d max_base = Eigen::Vector3d::Zero();  ///< high corner, metres
  double weight = 1.0;                                 ///< relative frequency (> 0)
};

/// The person of experiments 2 and 3.
struct PersonModel {
  Eigen::Vector3d rest_base{1.05, 0.0, 0.30};  ///< resting hand position (in front of the table)
  /// Defaults: on the direct (joint-space) motion between A and B, whose tool arc crosses
  /// y = 0 at x ≈ 0.57 m (often); beside it, towards the person (sometimes); above it
  /// (rarely).
  std::vector<ReachZone> zones{
      {"often", {0.50, -0.10, 0.18}, {0.64, 0.10, 0.36}, 0.6},
      {"sometimes", {0.72, -0.10, 0.15}, {0.86, 0.10, 0.35}, 0.3},
      {"rarely", {0.50, -0.10, 0.50}, {0.64, 0.10, 0.62}, 0.1},
  };
  double reach_s_min = 0.6;  ///< travel time each way, seconds
  double reach_s_max = 1.2;
  double hold_s_min = 0.5;  ///< time in the zone, seconds
  double hold_s_max = 2.0;
  double pause_s_min = 1.0;  ///< time at rest between reaches, seconds
  double pause_s_max = 4.0;
  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// The person's hand path over [0, duration_s] for `seed`: waypoints for `HumanArm`, and the
/// zone index of every reach (for reports). Deterministic.
std::vector<HandWaypoint> personWaypoints(const PersonModel& person, std::uint64_t seed,
                                          double duration_s, std::vector<int>* zones = nullptr);

/// Settings of the experiments.
struct ExperimentsConfig {
  int returns = 15;        ///< A→B→A returns per experiment (paper: 15)
  std::uint64_t seed = 1;  ///< person, planner and camera noise
  /// Experiments to run, by name ("exp1", "exp2", "exp3", "direct"), in this order.
  std::vector<std::string> experiments{"exp1", "exp2", "exp3", "direct"};
  /// The map is built for this long before the first motion (the person already active).
  double warmup_s = 30.0;
  double dwell_s = 0.5;          ///< at A and at B between legs, seconds
  double leg_timeout_s = 120.0;  ///< a leg not done by then is abandoned (reported), seconds
  /// Tool positions of A and B (tool z pointing down), base frame, metres.
  Eigen::Vector3d a_base{0.45, -0.35, 0.30};
  Eigen::Vector3d b_base{0.45, 0.35, 0.30};
  /// Exp. 1's static obstacle on the direct path (standing on the table).
  StaticBox static_obstacle{
      "static box", {0.16, 0.16, 0.36}, Eigen::Isometry3d(Eigen::Translation3d(0.57, 0.0, 0.18))};
  PersonModel person;     ///< exp2, exp3
  HumanArm arm;           ///< its geometry (waypoints replaced by the person's)
  ClosedLoopConfig loop;  ///< engine, supervisor (planner kind set per experiment), caution
  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// A and B as joint configurations.
struct ExperimentEndpoints {
  Eigen::VectorXd q_a, q_b;
};

/// A and B (tool pointing down at `a_base`, `b_base`): of the UR analytic IK solutions free
/// of the table and of self-collision, the pair with the shortest joint motion between them
/// (nearest to `home` on a tie). Throws dangermap::Error when there is none.
ExperimentEndpoints experimentEndpoints(const planners::RobotModel& model,
                                        const ExperimentsConfig& config,
                                        const Eigen::VectorXd& home);

/// Mean and standard deviation of a sample.
struct MeanStd {
  double mean = 0.0;
  double std = 0.0;
  std::size_t n = 0;
  static MeanStd of(const std::vector<double>& values);
};

/// One experiment's outcome.
struct ExperimentResult {
  std::string name;                 ///< "exp1", …
  std::string description;          ///< in words
  std::vector<double> planning_s;   ///< per planner query (wall)
  std::vector<double> smoothing_s;  ///< per planner query (wall)
  std::vector<double> execution_s;  ///< per completed return (A→B→A), simulated
  int returns_completed = 0;
  int legs_abandoned = 0;
  int reflex_activations = 0;     ///< reflex episodes (`MotionRecord::reflex_activations`)
  int backtracks = 0;             ///< back-tracks started
  int escapes = 0;                ///< escapes started
  int reflex_blocked = 0;         ///< holds with the back-track and every escape blocked
  double reflex_blocked_s = 0.0;  ///< simulated seconds so held
  /// Simulated seconds executing with the speed limited by speed and separation monitoring
  /// (`SupervisorConfig::speed_separation`), and of those at scale 0 (`MotionRecord`).
  double ssm_limited_s = 0.0;
  double ssm_stopped_s = 0.0;
  int replans = 0;
  int plan_failures = 0;
  std::uint64_t contacts = 0;              ///< contact onsets recorded by the controller
  double min_separation_m = 0.0;           ///< robot body to the obstacles, exact, over the run
  std::vector<Eigen::Vector3d> tool_path;  ///< tool positions during the returns
  std::vector<std::pair<kernels::VoxelKey, float>> danger;  ///< the final map's costs
  double resolution_m = 0.05;
  double simulated_s = 0.0;
  double wall_s = 0.0;
  ClosedLoopStats loop;                           ///< frames, maps and wall times by stage
  std::vector<planners::SupervisorEvent> events;  ///< the supervisor's state changes
  std::vector<float> reflex_check_us;             ///< compute time of every reflex check
};

/// The outcome of a run.
struct ExperimentsReport {
  int returns = 0;
  std::uint64_t seed = 0;
  Eigen::Vector3d a_base = Eigen::Vector3d::Zero();
  Eigen::Vector3d b_base = Eigen::Vector3d::Zero();
  std::vector<ExperimentResult> experiments;
};

/// Progress: experiment name, returns done, returns total.
using ExperimentProgressFn = std::function<void(const std::string&, int, int)>;

/// Runs the experiments on `workcell` (normally the paper's). Throws dangermap::Error for
/// invalid settings or an unreachable A or B.
ExperimentsReport runExperiments(const WorkcellConfig& workcell, const ExperimentsConfig& config,
                                 const ExperimentProgressFn& progress = {});

/// Settings of the sudden-intrusion trials: while the arm moves A→B (predictive planning +
/// reflex, the remaining-path check off so that the reflex acts alone) a hand appears, at a
/// seeded time, from below the table top (hidden from every camera) `appear_distance_m` from
/// the arm and moves straight at the tool's position at `hand_speed_m_s`, stopping
/// `approach_m` further on.
struct IntrusionConfig {
  int trials = 20;
  std::uint64_t seed = 1;
  double appear_distance_m = 0.25;  ///< from the tool when it appears
  /// Hand and forearm appear at least this far from every part of the arm (directions that
  /// would not are redrawn, seeded): at 0.8 m/s the hand covers 0.1 m in 0.125 s.
  double appear_clearance_m = 0.1;
  double hand_speed_m_s = 0.8;
  double approach_m = 0.2;          ///< how far it comes
  double appear_after_s_min = 0.6;  ///< after the leg starts, seconds
  double appear_after_s_max = 1.6;
  double trial_s = 6.0;  ///< simulated seconds per trial after the leg starts
  double warmup_s = 1.0;
  ExperimentsConfig experiment;  ///< A, B, the arm's geometry, the loop
  void validate() const;
};

/// One intrusion trial.
struct IntrusionTrial {
  double appear_s = 0.0;            ///< the hand appears (simulated time)
  double appear_clearance_m = 0.0;  ///< hand and forearm to the arm as it appears
  double first_frame_s = -1.0;      ///< stamp of the first frame taken after it appeared
  double first_reflex_s = -1.0;     ///< first reflex command; −1 if none
  double reaction_s = -1.0;         ///< first_reflex_s − first_frame_s
  /// The rule that started the first reflex ("Eq. 2", "ISO SSM", "distance guard", "new
  /// obstacle"; empty if none) and its first move ("back-track", "escape", "hold").
  std::string reflex_rule;
  std::string reflex_move;
  std::uint64_t contacts = 0;
  double min_separation_m = 0.0;
};

/// The outcome of the intrusion trials.
struct IntrusionReport {
  std::vector<IntrusionTrial> trials;
  std::vector<float> reflex_check_us;
  double camera_period_s = 0.0;  ///< the fastest active camera's period
};

IntrusionReport runIntrusion(const WorkcellConfig& workcell, const IntrusionConfig& config,
                             const ExperimentProgressFn& progress = {});

}  // namespace dangermap::hw::sim
