#pragma once
/// @file
/// The whole system in the simulated workcell, in simulated time: the workcell's cameras →
/// robot self-filter → mapping engine → supervisor (planning, execution, reflex) → the
/// simulated UR5 controller, cycle by cycle at the controller's rate. Deterministic for a
/// configuration and seeds when planning runs inside the supervisor's tick (the default).
///
/// Processing time is modelled, not measured: a map reaches the supervisor `map_latency_s`
/// after the newest frame in it was taken, and the robot holds still while the supervisor
/// plans (planning and smoothing wall times are reported separately, as in Table II).

#include <Eigen/Core>
#include <cstddef>
#include <deque>
#include <memory>
#include <utility>
#include <vector>

#include "dangermap/engine/config.hpp"
#include "dangermap/engine/integrator.hpp"
#include "dangermap/hw/sim/workcell.hpp"
#include "dangermap/planners/self_filter.hpp"
#include "dangermap/planners/supervisor.hpp"

namespace dangermap::hw::sim {

/// How a simulated person treats the arm. With `keep_away_m` > 0 the hand follows its
/// scripted path (at most `max_hand_speed_m_s`) except for steps that would bring the hand or
/// forearm nearer than `keep_away_m` to the robot's body and nearer than they already are:
/// a person reaching into the area who does not push into the arm. 0: the scripted path.
struct CautionConfig {
  double keep_away_m = 0.0;         ///< metres; 0 follows the script exactly
  double max_hand_speed_m_s = 1.5;  ///< hand speed cap while catching up with the script
  double step_s = 0.002;            ///< integration step, seconds
  double history_s = 3.0;           ///< states kept for frames rendered late, seconds
  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// The arm's state with its hand centre at `hand_base` moving at `velocity_base`: the
/// forearm from the wrist (`wrist_offset_m` from the hand along `elbow_direction_base`) a
/// further `forearm_length_m` on, as `humanArmAt` builds it.
HumanArmState humanArmFromHand(const HumanArm& arm, const Eigen::Vector3d& hand_base,
                               const Eigen::Vector3d& velocity_base);

/// The humans of a workcell under `CautionConfig`, stepped lazily as the workcell asks for
/// them (install with `Workcell::setHumanMotion(humans.motionFunction())`). Not thread-safe.
class CautiousHumans {
 public:
  /// `workcell` must outlive this object.
  CautiousHumans(const Workcell& workcell, const CautionConfig& config);
  /// Human `index`'s state at `t_s` (steps up to it first; earlier times from the history).
  HumanArmState at(std::size_t index, double t_s);
  /// A function for `Workcell::setHumanMotion` calling `at`.
  HumanMotionFn motionFunction();

 private:
  struct Sample {
    double t_s;
    std::vector<HumanArmState> states;
  };
  void stepTo(double t_s);
  double clearance(std::size_t index, const HumanArmState& s,
                   const std::vector<kernels::CapsuleD>& body) const;

  const Workcell& workcell_;
  CautionConfig config_;
  std::deque<Sample> history_;
};

/// The engine's defaults (Table I) with the workspace crop also keeping only points at least
/// `above_table_m` above the table top (z = `table_z_m`) within the 1.5 m sphere: the table and
/// the floor are not mapped (rays to them still clear free space), as the paper crops its
/// workspace. Without it the table top's voxel layer touches the robot's base.
engine::IntegratorConfig workcellIntegratorConfig(double table_z_m = 0.0,
                                                  double above_table_m = 0.03);

/// SelfFilterConfig's defaults with `padding_m`.
inline planners::SelfFilterConfig paddedSelfFilter(double padding_m) {
  planners::SelfFilterConfig c;
  c.padding_m = padding_m;
  return c;
}

/// Settings of the closed loop.
struct ClosedLoopConfig {
  engine::IntegratorConfig integrator = workcellIntegratorConfig();  ///< the mapping engine
  /// The robot self-filter. 2 cm padding here, not the paper's 5 mm: with the ray-mask filter
  /// (`workcellIntegratorConfig`) it also removes the flying pixels along the arm's
  /// silhouette, whose rays pass just beside the body and which would otherwise leave voxels
  /// touching the arm (obstacles at distance 0 for the reflex and the planner).
  planners::SelfFilterConfig self_filter = paddedSelfFilter(0.02);
  planners::SupervisorConfig supervisor;  ///< planner kind, reflex, fail-safe timings
  CautionConfig caution;                  ///< how the scenario's humans treat the arm
  /// Frame stamp → map at the supervisor: the time the mapping of a frame takes, seconds.
  double map_latency_s = 0.02;
  /// speedj's t: a command not renewed within this stops the arm, seconds.
  double speedj_time_s = 0.02;
  /// Tool positions are recorded this often, seconds (pictures).
  double tool_path_period_s = 0.02;
  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// Counters and wall times of a closed loop.
struct ClosedLoopStats {
  std::uint64_t cycles = 0;
  std::size_t frames = 0;             ///< frames rendered and offered to the engine
  std::size_t frames_integrated = 0;  ///< of those, integrated
  std::size_t maps = 0;               ///< maps delivered to the supervisor
  double render_ms = 0.0;             ///< stepping the workcell and rendering (wall)
  double integrate_ms = 0.0;          ///< the engine (wall)
  double supervisor_ms = 0.0;         ///< supervisor ticks, planning included (wall)
};

/// The closed loop. Not thread-safe: one owner advances it.
class ClosedLoop {
 public:
  /// Builds the workcell (the scenario's motion script must be empty: the supervisor drives
  /// the arm), the engine and the supervisor. Throws dangermap::Error for bad settings.
  ClosedLoop(const WorkcellConfig& workcell, const Scenario& scenario,
             const ClosedLoopConfig& config);
  ~ClosedLoop();
  ClosedLoop(const ClosedLoop&) = delete;
  ClosedLoop& operator=(const ClosedLoop&) = delete;

  /// Runs control cycles until the simulated time reaches `t_s`.
  void advanceTo(double t_s);
  /// One control cycle.
  void step();
  /// Simulated time, seconds.
  double time() const noexcept { return workcell_->time(); }

  Workcell& workcell() noexcept { return *workcell_; }
  const Workcell& workcell() const noexcept { return *workcell_; }
  planners::Supervisor& supervisor() noexcept { return *supervisor_; }
  const planners::Supervisor& supervisor() const noexcept { return *supervisor_; }
  const engine::Integrator& integrator() const noexcept { return *integrator_; }
  const ClosedLoopStats& stats() const noexcept { return stats_; }
  /// Tool positions (base frame) every `tool_path_period_s`, with their times.
  const std::vector<std::pair<double, Eigen::Vector3d>>& toolPath() const noexcept {
    return tool_path_;
  }
  /// The robot's state as the supervisor gets it (valid while the controller runs).
  planners::RobotFeedback feedback() const;
  /// Simulates a lost robot connection from now until `until_s` (tests of the fail-safe).
  void dropRobotStateUntil(double until_s) noexcept { state_lost_until_s_ = until_s; }
  /// Stops delivering maps to the supervisor from now until `until_s` (tests).
  void dropMapsUntil(double until_s) noexcept { maps_dropped_until_s_ = until_s; }
  /// Every map delivered to the supervisor: (delivery time, the map's newest frame stamp).
  const std::vector<std::pair<double, double>>& mapDeliveries() const noexcept {
    return deliveries_;
  }
  const ClosedLoopConfig& config() const noexcept { return config_; }

 private:
  ClosedLoopConfig config_;
  std::unique_ptr<Workcell> workcell_;
  std::unique_ptr<CautiousHumans> humans_;
  std::unique_ptr<engine::Integrator> integrator_;
  std::unique_ptr<planners::SelfFilter> self_filter_;
  std::unique_ptr<planners::Supervisor> supervisor_;
  std::vector<kernels::Frame> frames_;
  std::deque<std::pair<double, std::shared_ptr<const engine::Snapshot>>> in_flight_;
  std::vector<std::pair<double, Eigen::Vector3d>> tool_path_;
  std::vector<std::pair<double, double>> deliveries_;  ///< (delivery time, map stamp)
  double next_tool_sample_s_ = 0.0;
  double state_lost_until_s_ = -1.0;
  double maps_dropped_until_s_ = -1.0;
  ClosedLoopStats stats_;
};

}  // namespace dangermap::hw::sim
