#pragma once
/// @file
/// The paper's danger-map construction test (Section IV-B) through the real pipeline: the
/// simulated workcell's cameras → robot self-filter → integrator, an object carried on the
/// end effector around three near-circular paths. Every voxel's cost is sampled through the
/// run and averaged; the averages are summarised per ring (inner, middle, outer) in the
/// paper's cost bands.

#include <Eigen/Core>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "dangermap/engine/config.hpp"
#include "dangermap/hw/sim/scenario.hpp"
#include "dangermap/hw/sim/workcell.hpp"
#include "dangermap/planners/self_filter.hpp"

namespace dangermap::hw::sim {

/// Which voxels make up a ring (the area one of the three paths marks).
enum class RingMembership {
  /// The voxels the carried object (its box, swept between the workcell steps) overlapped
  /// while running that path's circle (the tool within `on_circle_tolerance_m` of it), and
  /// at no other time: not on another circle, not on the transfers between circles. The
  /// lead-in (from the rest pose until the tool first runs on a circle) is not marked. The
  /// paper's three areas are the three paths' sweeps; a voxel swept twice gets cost from
  /// both and belongs to no single area.
  /// Voxels swept more than once are reported as `shared`, voxels never swept (the arm's
  /// own surface where noise carries it out of the self-filter, ghost pixels) as
  /// `off_path`. Needs an attached box and exactly three circle segments in the script.
  kSweptFootprint,
  /// The nearest path radius to the voxel centre's distance from the base axis (the first
  /// version; it lets each circle's object, 10 cm across its path, cost a neighbouring
  /// ring's voxels too).
  kNearestRadius,
};

/// Settings of the test. Defaults: the paper's (α = 0.3 and the rest of Table I through
/// IntegratorConfig's defaults).
struct DangerMapTestConfig {
  engine::IntegratorConfig integrator;     ///< the mapping engine (paper Table I defaults)
  planners::SelfFilterConfig self_filter;  ///< 5 mm padding
  /// The costs of all voxels are sampled this often (seconds of simulated time) and averaged
  /// over the run; a voxel counts 0 in samples where it has no cost.
  double sample_period_s = 0.1;
  double step_s = 1.0 / 30.0;  ///< the workcell is advanced (and frames integrated) in steps
  /// How voxels are assigned to the rings (see RingMembership).
  RingMembership membership = RingMembership::kSweptFootprint;
  /// kSweptFootprint: the object sweeps a ring only while the tool is within this distance
  /// (metres) of that path's circle; before that (the arm catching up with its reference at
  /// the start of a circle) it counts as a transfer.
  double on_circle_tolerance_m = 0.01;
  /// The path radii (metres, ascending: inner, middle, outer), for kNearestRadius and the
  /// picture. kNearestRadius: a voxel belongs to the ring whose radius is nearest to the
  /// horizontal distance of its centre from `ring_centre_xy`, up to `ring_half_width_m`
  /// beyond the outer one.
  std::vector<double> ring_radii_m{0.20, 0.32, 0.46};
  Eigen::Vector2d ring_centre_xy = Eigen::Vector2d::Zero();
  double ring_half_width_m = 0.2;
  /// Voxels with their centre at or below this height are the table top, not danger.
  double min_z_m = 0.05;
  /// Throws dangermap::Error naming the bad value.
  void validate() const;
};

/// The summary of one ring.
struct RingSummary {
  std::string name;        ///< "inner", "middle", "outer"
  double radius_m = 0.0;   ///< its path radius
  std::size_t voxels = 0;  ///< voxels with an averaged cost > 0
  double mean_cost = 0.0;  ///< mean of their averaged costs
  /// Share of those voxels with averaged cost in [0, 0.2), [0.2, 0.5), [0.5, 1.0].
  double band_share[3] = {0.0, 0.0, 0.0};
};

/// The outcome of a run.
struct DangerMapTestResult {
  std::vector<RingSummary> rings;  ///< inner, middle, outer by `DangerMapTestConfig::membership`
  /// kSweptFootprint only: costed voxels swept by the object on more than one path or on a
  /// transfer ("shared"), and never swept ("off_path"); `radius_m` is 0.
  RingSummary shared;
  RingSummary off_path;
  /// The rings by kNearestRadius, whatever `membership` is, for comparison.
  std::vector<RingSummary> rings_nearest_radius;
  /// Every voxel with an averaged cost > 0 (table top included), sorted by key.
  std::vector<std::pair<kernels::VoxelKey, float>> averaged;
  double resolution_m = 0.05;
  int repetitions = 0;
  double simulated_s = 0.0;
  double wall_s = 0.0;
  std::size_t frames = 0;  ///< frames rendered
  /// Frames without a single valid pixel (the wrist F200 sees only the carried box, nearer
  /// than its 0.2 m minimum range): not offered to the integrator, which would drop them.
  std::size_t frames_empty = 0;
  std::size_t frames_integrated = 0;
  std::size_t points_self_filtered = 0;
  std::size_t samples = 0;                 ///< cost samples averaged
  double integrate_ms = 0.0;               ///< total integration time (wall)
  double render_ms = 0.0;                  ///< total workcell stepping + rendering time (wall)
  std::vector<Eigen::Vector3d> tool_path;  ///< end-effector positions every 0.1 s
};

/// Progress: simulated seconds done and the total.
using ProgressFn = std::function<void(double done_s, double total_s)>;

/// Runs the test in `scenario` (normally config/scenarios/danger_map_test.yaml) on a workcell
/// built from `workcell`. `repetitions` > 0 overrides the scenario's; `max_seconds` > 0 stops
/// the run early (for tests). Throws dangermap::Error for invalid settings.
DangerMapTestResult runDangerMapTest(const WorkcellConfig& workcell, Scenario scenario,
                                     const DangerMapTestConfig& config, int repetitions = 0,
                                     double max_seconds = 0.0, const ProgressFn& progress = {});

}  // namespace dangermap::hw::sim
