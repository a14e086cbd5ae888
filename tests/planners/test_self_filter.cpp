// The robot self-filter's use of the model: posed, padded capsules remove the points seen on
// the robot's own surface and keep the rest of the scene.

#include <gtest/gtest.h>

#include <random>

#include "dangermap/kernels/capsules.hpp"
#include "dangermap/planners/robot_model.hpp"
#include "planners_test_support.hpp"

namespace dangermap::planners {
namespace {

// Points on the surface of the URDF's collision cylinders (sides and flat ends), posed at q,
// in the base frame: what a camera sees of the robot.
kernels::PointsSoA robotSurface(const RobotModel& m, const Eigen::VectorXd& q, std::mt19937& rng,
                                int per_cylinder) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const auto poses = m.forwardKinematics(q);
  kernels::PointsSoA out;
  for (const LinkCapsule& lc : m.collisionModel()) {
    const Eigen::Vector3d a = lc.capsule.a, b = lc.capsule.b;
    const Eigen::Vector3d axis = (b - a).normalized();
    const Eigen::Vector3d e1 = axis.unitOrthogonal(), e2 = axis.cross(e1);
    const double r = lc.capsule.radius;
    for (int i = 0; i < per_cylinder; ++i) {
      const double phi = 2.0 * M_PI * u(rng);
      const Eigen::Vector3d radial = std::cos(phi) * e1 + std::sin(phi) * e2;
      Eigen::Vector3d p;
      if (i % 4 == 0) {  // an end disc
        p = (i % 8 == 0 ? a : b) + std::sqrt(u(rng)) * r * radial;
      } else {
        p = a + u(rng) * (b - a) + r * radial;
      }
      const Eigen::Vector3f pb = (poses[lc.link] * p).cast<float>();
      out.push_back(pb.x(), pb.y(), pb.z());
    }
  }
  return out;
}

TEST(SelfFilter, PaddedCapsulesRemoveTheRobotsSurfaceAndKeepTheScene) {
  const RobotModel m = RobotModel::fromFile(test::ur5UrdfPath());
  std::mt19937 rng(21);
  std::uniform_real_distribution<float> scene(-1.2f, 1.2f);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::VectorXd q = test::randomJoints(m, rng);
    std::vector<kernels::Capsule> capsules;
    for (const auto& c : m.collisionCapsules(q, 0.005)) capsules.push_back(c.cast<float>());
    const std::vector<kernels::CapsuleD> unpadded = m.collisionCapsules(q);

    kernels::PointsSoA cloud = robotSurface(m, q, rng, 400);
    const std::size_t robot_points = cloud.size();
    // Scene points at least 1 cm clear of the padded robot.
    std::size_t scene_points = 0;
    while (scene_points < 5000) {
      const Eigen::Vector3d p(scene(rng), scene(rng), scene(rng));
      bool clear = true;
      for (const auto& c : unpadded) clear = clear && kernels::capsulePointDistance(c, p) > 0.015;
      if (!clear) continue;
      cloud.push_back(float(p.x()), float(p.y()), float(p.z()));
      ++scene_points;
    }
    const std::size_t removed = kernels::removePointsInCapsules(cloud, capsules);
    EXPECT_EQ(removed, robot_points) << "q = " << q.transpose();
    EXPECT_EQ(cloud.size(), scene_points);

    // A model 2 mm too thin misses part of the surface: the count above is not a given.
    kernels::PointsSoA shifted = robotSurface(m, q, rng, 400);
    std::vector<kernels::Capsule> tight;
    for (const auto& c : m.collisionCapsules(q, 0.0)) {
      kernels::CapsuleD shrunk = c;
      shrunk.radius -= 0.002;  // a model 2 mm too thin misses the surface
      tight.push_back(shrunk.cast<float>());
    }
    EXPECT_LT(kernels::removePointsInCapsules(shifted, tight), robot_points);
  }
}

}  // namespace
}  // namespace dangermap::planners
