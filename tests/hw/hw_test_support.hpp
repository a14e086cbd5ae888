#pragma once
// Helpers shared by the hardware-layer tests.

#include <Eigen/Core>
#include <cstdlib>
#include <string>

#include "dangermap/hw/robot.hpp"

namespace dangermap::hw::test {

/// The shipped UR5 URDF, under DANGERMAP_SOURCE_DIR (set by CTest), else ./config.
inline std::string urdfPath() {
  const char* dir = std::getenv("DANGERMAP_SOURCE_DIR");
  return std::string(dir ? dir : ".") + "/config/robots/ur5.urdf";
}

/// Joint angles as the planners' vector type.
inline Eigen::VectorXd vec(const Joint6& q) {
  return Eigen::Map<const Eigen::Matrix<double, 6, 1>>(q.data());
}

}  // namespace dangermap::hw::test
