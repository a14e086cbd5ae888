#include "dangermap/planners/robot_model.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "dangermap/error.hpp"

namespace dangermap::planners {
namespace {

constexpr double kTwoPi = 6.28318530717958647692;
// URDF vs DH agreement needed for the analytic IK (metres and rotation-matrix entries).
constexpr double kDhMatchTolerance = 1e-9;

// Configurations at which a chain must reproduce the DH flange pose: zero and a few generic
// ones (no symmetry of the arm can match them all by accident).
std::vector<Vector6d> dhProbeConfigurations() {
  std::vector<Vector6d> qs(4, Vector6d::Zero());
  qs[1] << 0.3, -1.1, 1.4, -0.7, 1.2, 2.1;
  qs[2] << -2.5, 0.4, -2.2, 2.9, -0.6, -1.3;
  qs[3] << 1.7, -2.8, 0.9, 0.2, 2.6, 0.5;
  return qs;
}

double poseDifference(const Eigen::Isometry3d& A, const Eigen::Isometry3d& B) {
  return std::max((A.translation() - B.translation()).cwiseAbs().maxCoeff(),
                  (A.linear() - B.linear()).cwiseAbs().maxCoeff());
}

// q shifted by multiples of 2π into [lo, hi] (nearest to `target` when several fit); false
// when no shift fits.
bool shiftIntoLimits(double& q, double lo, double hi, double target) {
  if (!std::isfinite(lo) || !std::isfinite(hi)) {
    q += kTwoPi * std::round((target - q) / kTwoPi);
    return true;
  }
  const double k0 = std::round((target - q) / kTwoPi);
  bool found = false;
  double best = 0.0;
  for (double k = k0 - 2.0; k <= k0 + 2.0; k += 1.0) {
    const double v = q + kTwoPi * k;
    if (v < lo || v > hi) continue;
    if (!found || std::abs(v - target) < std::abs(best - target)) best = v;
    found = true;
  }
  if (found) q = best;
  return found;
}

}  // namespace

void RobotModel::finishLoad(const RobotModelConfig& config) {
  if (!std::isfinite(config.acceleration_rad_s2) || !(config.acceleration_rad_s2 > 0.0)) {
    throw makeError("RobotModelConfig: acceleration_rad_s2 must be finite and > 0, got ",
                    config.acceleration_rad_s2);
  }
  for (JointLimits& l : limits_) l.acceleration = config.acceleration_rad_s2;

  if (!config.tool_link.empty()) {
    tool_link_ = linkIndex(config.tool_link);
    if (tool_link_ < 0) {
      throw makeError("URDF robot '", name_, "': tool link '", config.tool_link,
                      "' is not in the chain");
    }
  } else {
    const int tool0 = linkIndex("tool0");
    tool_link_ = tool0 >= 0 ? tool0 : static_cast<int>(link_names_.size()) - 1;
  }

  // The analytic IK: six rotary joints whose flange (the child of the last one) follows the
  // DH chain exactly, and a tool rigidly after the flange.
  const bool ur_shaped =
      numJoints() == 6 && std::all_of(joints_.begin(), joints_.end(), [](const MovableJoint& j) {
        return j.type != JointType::kPrismatic;
      });
  if (!ur_shaped) {
    if (config.ur_dh) {
      throw makeError("URDF robot '", name_, "': UR DH parameters given, but the chain has ",
                      numJoints(), " movable joints (need 6 revolute)");
    }
    return;
  }
  // The DH flange is rigidly attached to the last joint's child link; the offset between
  // the two (URDF puts a joint's fixed part before its motion, DH after) is read at q = 0
  // and must then hold at every probe configuration.
  const int last_link = joints_.back().chain_index + 1;
  const Vector6d zero = Vector6d::Zero();
  const std::vector<Eigen::Isometry3d> poses0 = forwardKinematics(Eigen::VectorXd(zero));
  const auto offsetFor = [&](const UrDhParameters& dh) {
    return Eigen::Isometry3d(poses0[last_link].inverse() * urForwardKinematics(dh, zero));
  };
  const auto matches = [&](const UrDhParameters& dh, double& worst) {
    const Eigen::Isometry3d T_link_flange = offsetFor(dh);
    worst = 0.0;
    std::vector<Eigen::Isometry3d> poses;
    for (const Vector6d& q : dhProbeConfigurations()) {
      forwardKinematics(Eigen::VectorXd(q), poses);
      worst = std::max(
          worst, poseDifference(poses[last_link] * T_link_flange, urForwardKinematics(dh, q)));
    }
    return worst <= kDhMatchTolerance;
  };
  double worst = 0.0;
  if (config.ur_dh) {
    if (!matches(*config.ur_dh, worst)) {
      throw makeError("URDF robot '", name_, "': the chain does not follow the given UR DH ",
                      "parameters (flange pose differs by ", worst, " beyond link '",
                      link_names_[last_link], "'); the URDF root link must be DH frame 0");
    }
    ur_dh_ = config.ur_dh;
  } else if (matches(UrDhParameters::ur5(), worst)) {
    ur_dh_ = UrDhParameters::ur5();
  }
  if (ur_dh_ && tool_link_ < last_link) {
    if (config.ur_dh) {
      throw makeError("URDF robot '", name_, "': tool link '", link_names_[tool_link_],
                      "' is before the last joint's link '", link_names_[last_link],
                      "'; IK needs it rigidly attached to the flange");
    }
    ur_dh_.reset();
  }
  if (ur_dh_) {
    const Eigen::Isometry3d T_base_flange0 = poses0[last_link] * offsetFor(*ur_dh_);
    T_flange_tool_ = T_base_flange0.inverse() * poses0[tool_link_];
  }
}

int RobotModel::linkIndex(const std::string& link) const {
  for (std::size_t i = 0; i < link_names_.size(); ++i) {
    if (link_names_[i] == link) return static_cast<int>(i);
  }
  return -1;
}

bool RobotModel::withinLimits(const Eigen::VectorXd& q, double tol) const {
  checkJointVector(q);
  for (int j = 0; j < numJoints(); ++j) {
    if (!(q(j) >= limits_[j].position_min - tol && q(j) <= limits_[j].position_max + tol)) {
      return false;
    }
  }
  return true;
}

void RobotModel::checkJointVector(const Eigen::VectorXd& q) const {
  if (q.size() != numJoints()) {
    throw makeError("robot '", name_, "': joint vector has ", q.size(), " values, the chain has ",
                    numJoints(), " movable joints");
  }
}

Eigen::Isometry3d RobotModel::jointMotion(int chain_index, double q) const {
  const ChainJoint& j = chain_[chain_index];
  Eigen::Isometry3d M = Eigen::Isometry3d::Identity();
  if (j.type == JointType::kPrismatic) {
    M.translation() = q * j.axis;
  } else {
    M.linear() = Eigen::AngleAxisd(q, j.axis).toRotationMatrix();
  }
  return M;
}

void RobotModel::forwardKinematics(const Eigen::VectorXd& q,
                                   std::vector<Eigen::Isometry3d>& link_poses) const {
  checkJointVector(q);
  link_poses.resize(link_names_.size());
  link_poses[0] = Eigen::Isometry3d::Identity();
  int movable = 0;
  for (std::size_t i = 0; i < chain_.size(); ++i) {
    const ChainJoint& j = chain_[i];
    link_poses[i + 1] = link_poses[i] * j.origin;
    if (!j.fixed)
      link_poses[i + 1] = link_poses[i + 1] * jointMotion(static_cast<int>(i), q(movable++));
  }
}

std::vector<Eigen::Isometry3d> RobotModel::forwardKinematics(const Eigen::VectorXd& q) const {
  std::vector<Eigen::Isometry3d> poses;
  forwardKinematics(q, poses);
  return poses;
}

Eigen::Isometry3d RobotModel::toolPose(const Eigen::VectorXd& q) const {
  return forwardKinematics(q)[tool_link_];
}

void RobotModel::collisionCapsules(const std::vector<Eigen::Isometry3d>& link_poses,
                                   double padding_m, std::vector<kernels::CapsuleD>& out) const {
  if (link_poses.size() != link_names_.size()) {
    throw makeError("robot '", name_, "': ", link_poses.size(), " link poses given, the chain has ",
                    link_names_.size(), " links");
  }
  if (!std::isfinite(padding_m) || padding_m < 0.0) {
    throw makeError("robot '", name_, "': capsule padding must be finite and >= 0, got ",
                    padding_m);
  }
  out.resize(collision_.size());
  for (std::size_t i = 0; i < collision_.size(); ++i) {
    const LinkCapsule& lc = collision_[i];
    const Eigen::Isometry3d& T = link_poses[lc.link];
    out[i].a = T * lc.capsule.a;
    out[i].b = T * lc.capsule.b;
    out[i].radius = lc.capsule.radius + padding_m;
  }
}

std::vector<kernels::CapsuleD> RobotModel::collisionCapsules(const Eigen::VectorXd& q,
                                                             double padding_m) const {
  std::vector<kernels::CapsuleD> out;
  collisionCapsules(forwardKinematics(q), padding_m, out);
  return out;
}

std::vector<Eigen::VectorXd> RobotModel::inverseKinematics(
    const Eigen::Isometry3d& T_base_tool, const std::optional<Eigen::VectorXd>& seed) const {
  if (!ur_dh_) {
    throw makeError("robot '", name_,
                    "': no analytic IK (the chain does not match a UR arm's "
                    "DH parameters)");
  }
  if (seed) checkJointVector(*seed);
  const double q6_seed = seed ? (*seed)(5) : 0.0;
  const Eigen::Isometry3d T_base_flange = T_base_tool * T_flange_tool_.inverse();
  std::vector<Eigen::VectorXd> out;
  for (const Vector6d& raw : urInverseKinematics(*ur_dh_, T_base_flange, q6_seed)) {
    Eigen::VectorXd q = raw;
    bool ok = true;
    for (int j = 0; j < 6 && ok; ++j) {
      // Keep the (−π, π] value when it is allowed; otherwise the allowed shift nearest to it.
      if (q(j) >= limits_[j].position_min && q(j) <= limits_[j].position_max) continue;
      ok = shiftIntoLimits(q(j), limits_[j].position_min, limits_[j].position_max, raw(j));
    }
    if (ok) out.push_back(q);
  }
  return out;
}

std::optional<Eigen::VectorXd> RobotModel::nearestSolution(
    const std::vector<Eigen::VectorXd>& solutions, const Eigen::VectorXd& seed) const {
  checkJointVector(seed);
  std::optional<Eigen::VectorXd> best;
  double best_d2 = std::numeric_limits<double>::infinity();
  for (const Eigen::VectorXd& s : solutions) {
    checkJointVector(s);
    Eigen::VectorXd q = s;
    for (int j = 0; j < numJoints(); ++j) {
      if (jointType(j) == JointType::kPrismatic) continue;
      shiftIntoLimits(q(j), limits_[j].position_min, limits_[j].position_max, seed(j));
    }
    const double d2 = (q - seed).squaredNorm();
    if (d2 < best_d2) {
      best_d2 = d2;
      best = q;
    }
  }
  return best;
}

std::optional<Eigen::VectorXd> RobotModel::nearestInverseKinematics(
    const Eigen::Isometry3d& T_base_tool, const Eigen::VectorXd& seed) const {
  return nearestSolution(inverseKinematics(T_base_tool, seed), seed);
}

}  // namespace dangermap::planners
