#include "dangermap/planners/sweep_bound.hpp"

#include <cmath>
#include <sstream>

#include "dangermap/error.hpp"

namespace dangermap::planners {

SweepBound::SweepBound(const RobotModel& model, double padding_m) {
  if (!(padding_m >= 0.0)) {
    std::ostringstream s;
    s << "SweepBound: padding_m must be >= 0, got " << padding_m;
    throw Error(s.str());
  }
  const int nj = model.numJoints();
  for (int j = 0; j < nj; ++j) {
    if (model.jointType(j) == JointType::kPrismatic) {
      throw Error("SweepBound: prismatic joint '" + model.jointNames()[j] +
                  "' is not supported (revolute and continuous joints only)");
    }
  }
  const Eigen::VectorXd q0 = Eigen::VectorXd::Zero(nj);
  const auto poses0 = model.forwardKinematics(q0);
  const int nl = static_cast<int>(poses0.size());
  // The first link each joint moves: the smallest link index whose pose changes with q_j.
  std::vector<int> child(nj, nl);
  for (int j = 0; j < nj; ++j) {
    Eigen::VectorXd q = q0;
    q(j) = 0.5;
    const auto poses = model.forwardKinematics(q);
    for (int l = 0; l < nl; ++l) {
      if (!poses[l].isApprox(poses0[l], 1e-12)) {
        child[j] = l;
        break;
      }
    }
  }
  // Offsets between consecutive link origins (constant for revolute joints).
  std::vector<double> offset(nl, 0.0);  // offset[l] = |p_l − p_{l−1}|
  for (int l = 1; l < nl; ++l) {
    offset[l] = (poses0[l].translation() - poses0[l - 1].translation()).norm();
  }
  joint_radii_.assign(nj, 0.0);
  for (const LinkCapsule& lc : model.collisionModel()) {
    int body = 0;
    for (int j = 0; j < nj; ++j) body += lc.link >= child[j] ? 1 : 0;
    capsule_bodies_.push_back(body);
    const double extent =
        std::max(lc.capsule.a.norm(), lc.capsule.b.norm()) + lc.capsule.radius + padding_m;
    for (int j = 0; j < nj; ++j) {
      if (lc.link < child[j]) continue;
      double r = extent;
      for (int l = child[j] + 1; l <= lc.link; ++l) r += offset[l];
      joint_radii_[j] = std::max(joint_radii_[j], r);
    }
  }
}

double SweepBound::displacementBound(const Eigen::VectorXd& q0,
                                     const Eigen::VectorXd& q1) const noexcept {
  double d = 0.0;
  for (std::size_t j = 0; j < joint_radii_.size(); ++j) {
    const auto i = static_cast<Eigen::Index>(j);
    d += joint_radii_[j] * std::abs(q1(i) - q0(i));
  }
  return d;
}

int SweepBound::steps(const Eigen::VectorXd& q0, const Eigen::VectorXd& q1,
                      double max_step_m) const noexcept {
  const double d = displacementBound(q0, q1);
  if (!(d > 0.0)) return 1;
  const double n = std::ceil(d / max_step_m);
  return n < 1.0 ? 1 : (n > 1e7 ? 10000000 : static_cast<int>(n));
}

}  // namespace dangermap::planners
