#pragma once
/// @file
/// The built-in simulated camera rig: the paper's four depth cameras around a UR5 on a
/// table, a default scene with a moving "human forearm and hand", and `SimulatedRig`, which
/// renders every camera's frames in stamp order as simulated time advances.
///
/// Frames of reference: the robot base frame has its origin at the robot base on the table
/// top, z up, x towards the front of the table where the person stands. All times are
/// seconds of simulated time.

#include <Eigen/Geometry>
#include <cstdint>
#include <functional>
#include <vector>

#include "dangermap/hw/sim/depth_camera.hpp"
#include "dangermap/hw/sim/scene.hpp"
#include "dangermap/kernels/types.hpp"

namespace dangermap::hw::sim {

/// Pose of a moving camera as a function of simulated time t (seconds) → T_base_cam.
using CameraTrajectory = std::function<Eigen::Isometry3d(double t_s)>;

/// Moves the solids of a scene to their state at simulated time t (seconds); the rig
/// commits the scene afterwards.
using SceneAnimator = std::function<void(Scene& scene, double t_s)>;

/// One camera of a rig.
struct RigCamera {
  int id = 0;                                                    ///< Frame::camera_id
  DepthCameraModel model;                                        ///< intrinsics, rate, noise
  Eigen::Isometry3d T_base_cam = Eigen::Isometry3d::Identity();  ///< fixed pose (optical)
  CameraTrajectory trajectory;  ///< pose over time for a moving camera; empty → T_base_cam
  double phase_s = 0.0;         ///< stamp of frame k is phase_s + k / model.rate_hz

  /// Camera pose at simulated time `t_s` (base ← camera optical frame).
  Eigen::Isometry3d poseAt(double t_s) const { return trajectory ? trajectory(t_s) : T_base_cam; }

  /// Stamp of this camera's frame `k`, seconds.
  double stampOf(std::uint64_t k) const noexcept {
    return phase_s + static_cast<double>(k) / model.rate_hz;
  }
};

/// The paper's rig (Fig. 2), ids 0–3, each model seeded from `seed` and its id:
///  0, 1: Kinect V2 at azimuth +45° and −45° from the base's +x axis, 2.2 m out horizontally
///        and 1.2 m above the table, looking at (0.3, 0, 0.3) m; 15 FPS, phases 0, 1/45 s.
///  2:    Kinect V1 overhead at (0.3, 0, 2.2) m looking straight down; 15 FPS, phase 2/45 s.
///  3:    Intel F200 at (0.45, 0, 0.6) m looking straight down; 30 FPS, phase 1/120 s. The
///        paper mounts it on the end effector; this fixed pose stands in for the wrist mount
///        until the robot model exists (give it a `trajectory` driven by forward kinematics
///        then).
std::vector<RigCamera> paperRig(std::uint64_t seed = 0);

/// Ground truth of the default scene's moving obstacle (base frame, metres).
struct ObstacleState {
  Eigen::Vector3d elbow_base;        ///< forearm capsule end away from the robot
  Eigen::Vector3d wrist_base;        ///< forearm capsule end at the hand
  Eigen::Vector3d hand_centre_base;  ///< centre of the hand sphere
};

/// The default scene and the ids of its parts.
///
/// Layout (base frame): a floor at z = −0.75 m (8 m × 8 m); the table top the robot stands
/// on at z = 0 (x ∈ [−0.4, 1.2], y ∈ [−0.8, 0.8]); a back wall at x = −1.6 m; three static
/// boxes on the table; and the moving obstacle, a forearm capsule (radius 4 cm, 26 cm) and a
/// hand sphere (radius 5 cm) reaching from the front edge of the table into the workspace
/// and back on a smooth periodic path (see `obstacleAt`).
struct DefaultScene {
  Scene scene;                 ///< the solids, committed at t = 0
  SolidId floor = 0;           ///< floor plane
  SolidId table = 0;           ///< table-top plane
  SolidId back_wall = 0;       ///< wall behind the robot
  std::vector<SolidId> boxes;  ///< static boxes on the table
  SolidId forearm = 0;         ///< moving capsule
  SolidId hand = 0;            ///< moving sphere

  /// Ground truth of the obstacle at simulated time `t_s`: the hand moves in and out of
  /// the workspace with an 8 s period (x from 1.15 m to 0.5 m), sways sideways (±0.35 m,
  /// 13 s period) and bobs (±5 cm, 5 s period); smooth and deterministic.
  static ObstacleState obstacleAt(double t_s);

  /// Moves the forearm and hand to their state at `t_s` and commits the scene.
  void updateScene(double t_s);

  /// An animator doing what `updateScene` does, for `SimulatedRig` (captures the ids only).
  SceneAnimator animator() const;
};

/// Builds the default scene at t = 0 (committed). Throws Error if Embree fails.
DefaultScene defaultScene();

/// A scene and its cameras, rendered in simulated time.
///
/// Each camera produces frames at its own rate and phase. `framesUntil` renders, in stamp
/// order, every frame whose stamp lies in (previous t_end, t_end] — the first call starts
/// before time zero, so frames stamped 0 are included — animating the scene to each stamp
/// first. Output depends only on the scene, the cameras and their seeds, not on how the
/// time line is split into calls or on the thread count. Not thread-safe; renders use the
/// caller's TBB arena.
class SimulatedRig {
 public:
  /// Takes the scene and cameras. `animate` may be empty for a static scene. Throws Error
  /// for an invalid camera model, duplicate camera ids or negative phases.
  SimulatedRig(Scene scene, std::vector<RigCamera> cameras, SceneAnimator animate = {});

  /// The paper's rig (`paperRig(seed)`) in the default scene (`defaultScene()`).
  static SimulatedRig paper(std::uint64_t seed = 0);

  /// Renders every frame with stamp in (last t_end, t_end] into `out` (resized to the
  /// number of frames, existing buffers reused), sorted by stamp, ties by camera order;
  /// `Frame::camera_id` is the camera's id. Pass the same `out` on every call: filling
  /// fresh buffers costs more than rendering into warm ones. Throws Error if t_end is
  /// earlier than the previous t_end or not finite.
  void framesUntil(double t_end, std::vector<kernels::Frame>& out);

  /// The t_end of the previous `framesUntil` call (−inf before the first).
  double lastTime() const noexcept { return last_t_; }

  /// The cameras, in the order given.
  const std::vector<RigCamera>& cameras() const noexcept { return cameras_; }

  /// The scene (at the stamp of the last frame rendered).
  const Scene& scene() const noexcept { return scene_; }

 private:
  Scene scene_;
  std::vector<RigCamera> cameras_;
  SceneAnimator animate_;
  std::vector<std::uint64_t> next_frame_;  ///< per camera, index of its next frame
  double last_t_;
};

}  // namespace dangermap::hw::sim
