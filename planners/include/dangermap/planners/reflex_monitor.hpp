#pragma once
/// @file
/// The reflex's risk test (paper III-G, Eq. 2 and 3), run every control cycle: the distance
/// from the robot's whole body (its collision capsules) to each tracked obstacle, and the
/// risk D_risk = |v|² / (γ·D_eucl); reflexive when D_risk ≥ T. ISO/TS 15066 speed and
/// separation monitoring is a second, configurable risk model.

#include <Eigen/Core>
#include <cstddef>
#include <vector>

#include "dangermap/kernels/capsules.hpp"
#include "dangermap/planners/obstacle_tracker.hpp"

namespace dangermap::planners {

/// Which rule decides "reflexive".
enum class RiskModel {
  kPaper,   ///< Eq. 2–3: |v|² / (γ·D) ≥ T, plus the minimum-distance guard
  kIsoSsm,  ///< ISO/TS 15066 SSM: D ≤ S_p (protective separation distance), plus the guard
};

/// Settings of the reflex monitor. Defaults: the paper's Table I and REFERENCE.md's SSM figures.
struct ReflexConfig {
  RiskModel model = RiskModel::kPaper;
  double gamma = 1.5;      ///< Eq. 2's γ (m/s² scale; γ = 2a makes it a braking-distance rule)
  double threshold = 1.0;  ///< Eq. 3's T
  /// The speed in Eq. 2 (and the ISO model's v_h). true: the obstacle's closing speed, the
  /// component of its velocity towards the robot's nearest point, max(0, v·n); false: |v|
  /// as the paper writes it. A braking-distance rule concerns the approach: with |v| a hand
  /// withdrawing at 1.2 m/s is "reflexive" within 0.96 m of the arm, and in the closed loop
  /// most reflexes fired on hands moving away or past (see README, experiments).
  bool closing_speed = true;
  /// Eq. 2 is 0 for an obstacle at rest however close it is; an obstacle (any tracked cluster,
  /// `ObstacleTrackerConfig::min_voxels` or more) nearer to the body than this is reflexive
  /// whatever its speed.
  /// 5 cm is one voxel: the planner keeps a voxel of clearance, so only something that came
  /// to the body on its own trips it.
  double guard_distance_m = 0.05;
  /// Obstacles tracked for less than this are judged on the guards only (their velocity is
  /// not yet measured).
  int min_observations_for_velocity = 2;
  /// A new obstacle — one that appeared (`TrackedObstacle::appeared`) less than
  /// `new_obstacle_window_s` before the tracker's latest update and is seen in it
  /// (`TrackedObstacle::seen_in_latest_update`), at least `new_obstacle_min_voxels` voxels, its
  /// velocity not yet measured — nearer to the body than this is reflexive: it appeared close to
  /// the arm (out of occlusion, from outside every view) and Eq. 2 cannot judge it for the
  /// velocity baseline. 0.3 m is what a hand at ISO 13855's 2.0 m/s covers in that baseline
  /// (0.1 s) plus the map latency and one camera period (≈ 0.05 s). 0 turns the rule off.
  double new_obstacle_guard_m = 0.3;
  double new_obstacle_window_s = 0.15;
  /// Smaller clusters are not judged by the new-obstacle guard (the 5 cm guard still judges
  /// them); equal to `ObstacleTrackerConfig::velocity_min_voxels`, below which the tracker never
  /// measures a velocity either. In `sim experiments` every new-obstacle reflex fired on 2–3
  /// voxels of the Kinect V2's flying pixels 0.2–0.5 m behind the person's forearm, seen for one
  /// to four updates; a hand and forearm coming into view showed 30–52 voxels on its first map
  /// in `sim intrusion` (README, experiments).
  std::size_t new_obstacle_min_voxels = 4;
  // ISO/TS 15066 SSM terms (RiskModel::kIsoSsm), S_p = S_h + S_r + S_s + C + Z_d + Z_r with
  // S_h = v_h·(T_r + T_s) and S_r = v_r·T_r; v_h is the obstacle's tracked speed, floored at
  // `iso_min_human_speed_m_s`.
  double iso_min_human_speed_m_s = 0.0;  ///< floor on v_h (the standard assumes 1.6 m/s)
  double iso_reaction_time_s = 0.1;      ///< T_r: detection to the robot starting to stop
  double iso_stopping_time_s = 0.4;      ///< T_s
  double iso_stopping_distance_m = 0.2;  ///< S_s at the robot's speed
  double iso_intrusion_m = 0.0;          ///< C (ISO 13855); 0: the cameras see the hand itself
  double iso_uncertainty_m = 0.06;       ///< Z_d + Z_r
  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// Whether the obstacle's velocity counts as measured: the tracker has one
/// (`TrackedObstacle::has_velocity`) and has seen the obstacle in at least
/// `min_observations_for_velocity` updates. Until then the reflex judges it on its guards and
/// the speed limit (SpeedSeparationConfig) assumes `unmeasured_human_speed_m_s`.
bool velocityMeasured(const TrackedObstacle& obstacle, const ReflexConfig& config);

/// ISO/TS 15066 speed and separation monitoring as a limit on the planned motion's speed
/// (`SupervisorConfig::speed_separation`, off by default): while executing a path the
/// supervisor runs the path's time at the largest scale s ∈ [0, 1] for which, against every
/// tracked obstacle, the protective separation distance
///     S_p(s) = v_h·(T_r + s·T_b) + s·v_r·T_r + s²·v_r·T_b / 2 + C + Z
/// is no more than the separation D. v_r is the speed of the body point nearest the obstacle
/// towards it on the unscaled path, T_b the time the unscaled joint speeds take to brake at the
/// supervisor's ordinary deceleration (both scale with s), v_h the obstacle's closing speed.
/// The reflex (`ReflexConfig`) still overrides it.
struct SpeedSeparationConfig {
  bool enabled = false;
  double reaction_time_s = 0.1;  ///< T_r: from the hand moving to the arm starting to slow
  /// v_h of an obstacle whose velocity is not yet measured (ISO/TS 15066 and ISO 13855's
  /// walking speed of a person's body).
  double unmeasured_human_speed_m_s = 1.6;
  double min_human_speed_m_s = 0.0;  ///< floor on a measured closing speed
  double intrusion_m = 0.0;          ///< C (ISO 13855); 0: the cameras see the hand itself
  double uncertainty_m = 0.06;       ///< Z_d + Z_r: position uncertainty of sensing and robot
  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// The largest s ∈ [0, 1] with S_p(s) ≤ `distance_m` (formula at `SpeedSeparationConfig`):
/// 0 when even a stopped arm is too near (v_h·T_r + C + Z ≥ D), 1 when the full speed keeps
/// the separation. `robot_speed_m_s` is v_r (towards the obstacle, ≥ 0) and `braking_time_s`
/// T_b, both at s = 1.
double ssmSpeedScale(const SpeedSeparationConfig& config, double distance_m, double human_speed_m_s,
                     double robot_speed_m_s, double braking_time_s);

/// The risk of one obstacle.
struct ObstacleRisk {
  int obstacle_id = 0;
  double distance_m = 0.0;  ///< D_eucl: body surface to the nearest voxel box (≥ 0)
  double speed_m_s = 0.0;   ///< the obstacle's speed as used (closing or |v|, see config)
  double risk = 0.0;        ///< Eq. 2 (kPaper) or S_p / D (kIsoSsm); ≥ threshold is reflexive
  bool reflexive = false;
  bool by_guard = false;               ///< tripped by the distance guard
  bool by_new_obstacle_guard = false;  ///< tripped by the new-obstacle guard
  Eigen::Vector3d nearest_obstacle_point = Eigen::Vector3d::Zero();  ///< on the voxel box
  Eigen::Vector3d nearest_robot_point = Eigen::Vector3d::Zero();     ///< on the body surface
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();                ///< of the obstacle
  /// Unit vector from the obstacle's nearest point to the nearest point of the link's axis
  /// (well defined also when the two overlap); from the centroid if the axis is inside.
  Eigen::Vector3d away = Eigen::Vector3d::Zero();
};

/// The result of one cycle.
struct ReflexAssessment {
  bool reflexive = false;
  double min_distance_m = 0.0;  ///< to the nearest obstacle (+inf with none)
  double max_risk = 0.0;
  int worst = -1;  ///< index into `obstacles` of the riskiest reflexive (else nearest) one
  /// The worst obstacle's `away` vector: the escape move's
  /// direction (paper: "opposite from where the obstacle is approaching"); zero with none.
  Eigen::Vector3d escape_direction = Eigen::Vector3d::Zero();
  std::vector<ObstacleRisk> obstacles;  ///< one per tracked obstacle, in tracker order
};

/// Stateless apart from its config; thread-safe for concurrent `assess` calls.
class ReflexMonitor {
 public:
  /// Throws dangermap::Error for an invalid config.
  explicit ReflexMonitor(const ReflexConfig& config = {});

  /// Assesses the robot body (posed capsules, base frame) against the tracked obstacles
  /// (voxel edge `resolution_m`). `robot_speed_m_s` is the body's fastest point speed (for
  /// the SSM model's S_r; ignored by kPaper).
  ReflexAssessment assess(const std::vector<kernels::CapsuleD>& body,
                          const std::vector<TrackedObstacle>& obstacles, double resolution_m,
                          double robot_speed_m_s = 0.0) const;

  /// Eq. 2: |v|² / (γ·D); +inf at D = 0 with v ≠ 0, 0 for v = 0.
  static double paperRisk(double speed_m_s, double distance_m, double gamma);
  /// ISO/TS 15066 protective separation distance S_p for the given speeds (metres).
  double protectiveSeparation(double human_speed_m_s, double robot_speed_m_s) const;

  const ReflexConfig& config() const noexcept { return config_; }

 private:
  ReflexConfig config_;
};

}  // namespace dangermap::planners
