#pragma once
/// @file
/// Kinematics of Universal Robots arms from their standard Denavit–Hartenberg parameters:
/// forward kinematics of the DH frames and the closed-form inverse kinematics of Hawkins
/// (2013, "Analytic Inverse Kinematics for the Universal Robots UR-5/UR-10 Arms"), all up to
/// eight solutions. Frames: the DH base frame 0 (z up along joint 1) and the DH flange frame 6
/// (z along joint 6, out of the tool flange). Angles in radians, lengths in metres.
/// Everything here is pure and thread-safe.

#include <Eigen/Geometry>
#include <array>
#include <vector>

namespace dangermap::planners {

/// Six joint values, radians.
using Vector6d = Eigen::Matrix<double, 6, 1>;

/// The standard DH parameters of a UR arm: T_{i−1,i}(θ) = Rz(θ)·Tz(d_i)·Tx(a_i)·Rx(α_i) with
/// α = [π/2, 0, 0, π/2, −π/2, 0] and d2 = d3 = a1 = a4 = a5 = a6 = 0 for every UR model.
struct UrDhParameters {
  double d1 = 0.0;  ///< base to shoulder height, m
  double a2 = 0.0;  ///< upper arm length (negative in UR's convention), m
  double a3 = 0.0;  ///< forearm length (negative), m
  double d4 = 0.0;  ///< net lateral offset of wrist 1 from the shoulder, m
  double d5 = 0.0;  ///< wrist 1 to wrist 2, m
  double d6 = 0.0;  ///< wrist 2 to the flange, m

  /// The UR5 (CB3), as published by Universal Robots (REFERENCE.md).
  static UrDhParameters ur5();

  /// The six joint transforms' d, a and α.
  std::array<double, 6> d() const { return {d1, 0.0, 0.0, d4, d5, d6}; }
  std::array<double, 6> a() const { return {0.0, a2, a3, 0.0, 0.0, 0.0}; }
  static std::array<double, 6> alpha();
};

/// One DH joint transform Rz(θ)·Tz(d)·Tx(a)·Rx(α).
Eigen::Isometry3d dhTransform(double theta, double d, double a, double alpha);

/// The DH frames 1..6 in the base frame 0 at joint values q (frames[5] is the flange).
std::array<Eigen::Isometry3d, 6> urDhFrames(const UrDhParameters& dh, const Vector6d& q);

/// The flange pose T_0_6 in the DH base frame at joint values q.
Eigen::Isometry3d urForwardKinematics(const UrDhParameters& dh, const Vector6d& q);

/// All joint solutions q with urForwardKinematics(dh, q) = T_base_flange: up to 8 (shoulder
/// left/right × wrist up/down × elbow up/down), each angle in (−π, π], duplicates (at
/// singular poses) removed. Empty when the pose is out of reach. At the wrist singularity
/// (sin q5 ≈ 0) joints 4 and 6 turn about the same axis and q6 is free: it is set to
/// `q6_when_singular` (for example the current q6) and q4 takes the rest. Not limited to any
/// joint range (RobotModel wraps the solutions into its limits).
std::vector<Vector6d> urInverseKinematics(const UrDhParameters& dh,
                                          const Eigen::Isometry3d& T_base_flange,
                                          double q6_when_singular = 0.0);

/// `angle` shifted by a multiple of 2π into (−π, π].
double wrapToPi(double angle);

}  // namespace dangermap::planners
