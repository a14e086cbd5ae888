#pragma once
/// @file
/// A serial-chain robot loaded from URDF: joints and limits, forward kinematics of every
/// link, the posed collision capsules, and (for UR arms) the closed-form inverse kinematics.
/// Frames: every pose is in the frame of the URDF's root link ("base"). Units: metres,
/// radians, seconds. A RobotModel is immutable after loading: all const member functions are
/// thread-safe.

#include <Eigen/Geometry>
#include <optional>
#include <string>
#include <vector>

#include "dangermap/kernels/capsules.hpp"
#include "dangermap/planners/ur_kinematics.hpp"

namespace dangermap::planners {

/// Kind of a movable joint (fixed joints are folded into the chain; floating and planar
/// joints are rejected at load).
enum class JointType { kRevolute, kContinuous, kPrismatic };

/// Limits of one movable joint. Positions in rad (m for prismatic joints); continuous joints
/// have infinite position limits.
struct JointLimits {
  double position_min = 0.0;  ///< lower position limit
  double position_max = 0.0;  ///< upper position limit
  double velocity = 0.0;      ///< |q̇| limit, rad/s (m/s), from the URDF
  double acceleration = 0.0;  ///< |q̈| limit, rad/s² (m/s²): URDF has none, see config
  double effort = 0.0;        ///< N·m (N), from the URDF
};

/// Loading options.
struct RobotModelConfig {
  /// Acceleration limit given to every joint, rad/s². URDF cannot carry one and Universal
  /// Robots do not publish one; 8 rad/s² (≈ 460 °/s²) takes a UR5 joint from rest to its
  /// 180 °/s limit in 0.39 s over 0.62 rad, in the range of UR's own maximum joint
  /// accelerations and far above URScript's movej default (1.4 rad/s²). DESIGN.md executes
  /// at 60 % of it.
  double acceleration_rad_s2 = 8.0;
  /// The link whose pose `toolPose` returns and IK solves for. Empty: "tool0" if the chain
  /// has it, else the chain's last link.
  std::string tool_link;
  /// DH parameters the chain must match for the analytic IK: the root link is DH frame 0 and
  /// the DH flange is rigidly attached to the last joint's child link (checked at load by FK
  /// at sample configurations, to 1e-9 m and 1e-9 in the rotation). Empty: IK is enabled when the
  /// chain matches a known UR arm (currently the UR5), and `hasAnalyticIk()` is false otherwise.
  std::optional<UrDhParameters> ur_dh;
};

/// A collision capsule fixed to a link (link frame). URDF cylinders become the capsule with
/// the cylinder's axis as its segment and the cylinder's radius: it encloses the cylinder and
/// overshoots each flat end by one radius. Spheres become zero-length capsules; boxes the
/// capsule along their longest edge with half the cross-section's diagonal as radius.
struct LinkCapsule {
  int link = 0;               ///< index into `linkNames()`
  kernels::CapsuleD capsule;  ///< in the link's frame
};

/// The robot. Load with `fromFile` or `fromString`.
class RobotModel {
 public:
  /// Loads a URDF file. Throws dangermap::Error naming the file and the offending element
  /// for an unreadable or malformed file, a missing link or joint, a branching (non-serial)
  /// tree, an unsupported joint type or geometry, or bad limits. Safe to call from several
  /// threads: urdfdom's process-wide log handler is swapped under a lock while parsing.
  static RobotModel fromFile(const std::string& path, const RobotModelConfig& config = {});
  /// Loads URDF text; errors as `fromFile`.
  static RobotModel fromString(const std::string& urdf_xml, const RobotModelConfig& config = {});

  /// The URDF's robot name.
  const std::string& name() const { return name_; }
  /// Number of movable joints (the length of every joint vector q).
  int numJoints() const { return static_cast<int>(joints_.size()); }
  /// Names of the movable joints, base to tip.
  const std::vector<std::string>& jointNames() const { return joint_names_; }
  /// Kind of movable joint j.
  JointType jointType(int j) const { return joints_.at(j).type; }
  /// Limits of every movable joint, in joint order.
  const std::vector<JointLimits>& limits() const { return limits_; }
  /// True when every q(j) is within [position_min − tol, position_max + tol].
  bool withinLimits(const Eigen::VectorXd& q, double tol = 0.0) const;

  /// Names of all links of the chain, root (index 0) to tip, fixed-joint links included.
  const std::vector<std::string>& linkNames() const { return link_names_; }
  /// Index of a link by name, or −1.
  int linkIndex(const std::string& link) const;
  /// Index of the tool link (see RobotModelConfig::tool_link).
  int toolLink() const { return tool_link_; }

  /// Pose of every link in the base frame (T_base_link, indexed like `linkNames()`) at joint
  /// values q. Throws dangermap::Error when q has the wrong size.
  std::vector<Eigen::Isometry3d> forwardKinematics(const Eigen::VectorXd& q) const;
  /// As above into `link_poses` (resized; no allocation once it has the size).
  void forwardKinematics(const Eigen::VectorXd& q,
                         std::vector<Eigen::Isometry3d>& link_poses) const;
  /// T_base_tool at joint values q.
  Eigen::Isometry3d toolPose(const Eigen::VectorXd& q) const;

  /// The collision model in link frames (unpadded).
  const std::vector<LinkCapsule>& collisionModel() const { return collision_; }
  /// The collision capsules posed at q in the base frame, radii enlarged by `padding_m`
  /// (the self-filter uses 0.005 m), in `collisionModel()` order.
  std::vector<kernels::CapsuleD> collisionCapsules(const Eigen::VectorXd& q,
                                                   double padding_m = 0.0) const;
  /// As above from link poses already computed by `forwardKinematics` (no FK, no allocation
  /// once `out` has the size).
  void collisionCapsules(const std::vector<Eigen::Isometry3d>& link_poses, double padding_m,
                         std::vector<kernels::CapsuleD>& out) const;

  /// True when the chain is a UR arm and `inverseKinematics` is available.
  bool hasAnalyticIk() const { return ur_dh_.has_value(); }
  /// The DH parameters the chain matched (empty without IK).
  const std::optional<UrDhParameters>& urDhParameters() const { return ur_dh_; }
  /// All joint solutions q (up to 8) with toolPose(q) = T_base_tool, each within the joint
  /// limits: an angle outside them is shifted by 2π when that brings it inside, and a
  /// solution that still violates a limit is dropped. At the wrist singularity q6 is free
  /// and taken from `seed` (when given) or 0. Throws dangermap::Error without IK.
  std::vector<Eigen::VectorXd> inverseKinematics(
      const Eigen::Isometry3d& T_base_tool,
      const std::optional<Eigen::VectorXd>& seed = std::nullopt) const;
  /// The IK solution nearest to `seed` (Euclidean in joint space, each angle moved by the
  /// multiple of 2π that brings it closest to the seed within the limits), or empty when
  /// the pose is unreachable.
  std::optional<Eigen::VectorXd> nearestInverseKinematics(const Eigen::Isometry3d& T_base_tool,
                                                          const Eigen::VectorXd& seed) const;
  /// Of `solutions`, the one nearest to `seed` after the 2π shifts described above.
  std::optional<Eigen::VectorXd> nearestSolution(const std::vector<Eigen::VectorXd>& solutions,
                                                 const Eigen::VectorXd& seed) const;

 private:
  // One joint of the chain (movable or fixed), between link i and link i + 1.
  struct ChainJoint {
    std::string name;
    bool fixed = true;
    JointType type = JointType::kRevolute;
    Eigen::Isometry3d origin = Eigen::Isometry3d::Identity();  // T_parent_joint at q = 0
    Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();           // in the joint frame, unit
  };

  struct MovableJoint {
    int chain_index = 0;  // index into chain_
    JointType type = JointType::kRevolute;
  };

  RobotModel() = default;
  void finishLoad(const RobotModelConfig& config);
  void checkJointVector(const Eigen::VectorXd& q) const;
  Eigen::Isometry3d jointMotion(int chain_index, double q) const;

  std::string name_;
  std::vector<std::string> link_names_;
  std::vector<ChainJoint> chain_;  // chain_[i] connects link i to link i + 1
  std::vector<MovableJoint> joints_;
  std::vector<std::string> joint_names_;
  std::vector<JointLimits> limits_;
  std::vector<LinkCapsule> collision_;
  int tool_link_ = 0;
  std::optional<UrDhParameters> ur_dh_;
  Eigen::Isometry3d T_flange_tool_ = Eigen::Isometry3d::Identity();

  friend class RobotModelLoader;
};

}  // namespace dangermap::planners
