#pragma once
/// @file
/// Shared helpers of the planners tests: the UR5 URDF, random joint vectors, pose checks.

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "dangermap/planners/robot_model.hpp"

namespace dangermap::planners::test {

/// The repository root: $DANGERMAP_SOURCE_DIR (set by CTest), else derived from this path.
inline std::filesystem::path sourceDir() {
  if (const char* env = std::getenv("DANGERMAP_SOURCE_DIR"); env != nullptr && *env != '\0') {
    return env;
  }
  return std::filesystem::path(__FILE__).parent_path().parent_path().parent_path();
}

/// config/robots/ur5.urdf.
inline std::string ur5UrdfPath() { return (sourceDir() / "config/robots/ur5.urdf").string(); }

/// Uniform random joint vector within the model's limits.
inline Eigen::VectorXd randomJoints(const RobotModel& model, std::mt19937& rng) {
  Eigen::VectorXd q(model.numJoints());
  for (int j = 0; j < model.numJoints(); ++j) {
    std::uniform_real_distribution<double> u(model.limits()[j].position_min,
                                             model.limits()[j].position_max);
    q(j) = u(rng);
  }
  return q;
}

/// Largest absolute difference of translation and rotation-matrix entries.
inline double poseError(const Eigen::Isometry3d& A, const Eigen::Isometry3d& B) {
  return std::max((A.translation() - B.translation()).cwiseAbs().maxCoeff(),
                  (A.linear() - B.linear()).cwiseAbs().maxCoeff());
}

/// True when a and b are equal modulo 2π on every joint (to tol).
inline bool equalModulo2Pi(const Eigen::VectorXd& a, const Eigen::VectorXd& b, double tol) {
  if (a.size() != b.size()) return false;
  for (int j = 0; j < a.size(); ++j) {
    if (std::abs(std::remainder(a(j) - b(j), 2.0 * M_PI)) > tol) return false;
  }
  return true;
}

}  // namespace dangermap::planners::test
