#include "dangermap/planners/ur_kinematics.hpp"

#include <algorithm>
#include <cmath>

namespace dangermap::planners {
namespace {

constexpr double kPi = 3.14159265358979323846;
// acos/asin arguments this far past ±1 are rounding, not an unreachable pose.
constexpr double kDomainSlack = 1e-10;
// |sin q5| below this is the wrist singularity (q4 and q6 turn about one axis).
constexpr double kWristSingular = 1e-10;
// Solutions closer than this (every joint, radians) are one solution.
constexpr double kDuplicate = 1e-9;

// acos/asin with the argument clamped when it is within the slack; false when beyond.
bool clampUnit(double& v) {
  if (!(std::abs(v) <= 1.0 + kDomainSlack)) return false;
  v = std::clamp(v, -1.0, 1.0);
  return true;
}

void addUnique(std::vector<Vector6d>& out, const Vector6d& q) {
  for (const Vector6d& o : out) {
    bool same = true;
    for (int j = 0; j < 6 && same; ++j) same = std::abs(wrapToPi(o(j) - q(j))) < kDuplicate;
    if (same) return;
  }
  out.push_back(q);
}

}  // namespace

UrDhParameters UrDhParameters::ur5() {
  UrDhParameters p;
  p.d1 = 0.089159;
  p.a2 = -0.425;
  p.a3 = -0.39225;
  p.d4 = 0.10915;
  p.d5 = 0.09465;
  p.d6 = 0.0823;
  return p;
}

std::array<double, 6> UrDhParameters::alpha() {
  return {kPi / 2, 0.0, 0.0, kPi / 2, -kPi / 2, 0.0};
}

double wrapToPi(double angle) {
  double r = std::remainder(angle, 2.0 * kPi);  // [−π, π]
  if (r <= -kPi) r += 2.0 * kPi;
  return r;
}

Eigen::Isometry3d dhTransform(double theta, double d, double a, double alpha) {
  const double ct = std::cos(theta), st = std::sin(theta);
  const double ca = std::cos(alpha), sa = std::sin(alpha);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() << ct, -st * ca, st * sa,  //
      st, ct * ca, -ct * sa,            //
      0.0, sa, ca;
  T.translation() << a * ct, a * st, d;
  return T;
}

std::array<Eigen::Isometry3d, 6> urDhFrames(const UrDhParameters& dh, const Vector6d& q) {
  const auto d = dh.d();
  const auto a = dh.a();
  const auto alpha = UrDhParameters::alpha();
  std::array<Eigen::Isometry3d, 6> frames;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int i = 0; i < 6; ++i) {
    T = T * dhTransform(q(i), d[i], a[i], alpha[i]);
    frames[i] = T;
  }
  return frames;
}

Eigen::Isometry3d urForwardKinematics(const UrDhParameters& dh, const Vector6d& q) {
  return urDhFrames(dh, q)[5];
}

// The derivation, in DH frame terms (z1 = (sin q1, −cos q1, 0) is the joint 2 axis):
//  * the wrist centre p05 = p06 − d6·z6 lies at distance d4 along z1 from the base axis:
//    p05·z1 = d4  →  q1 = φ + asin(d4/R) or φ + π − asin(d4/R)  (φ, R: p05's azimuth, radius);
//  * z1 seen from frame 6 is (s5·c6, −s5·s6, c5), and p06·z1 = d4 + d6·c5  →  q5, q6;
//  * the remaining transform T14 = Rz(q2)·Tx(a2)·Rz(q3)·Tx(a3)·Rz(q4)·Tz(d4)·Rx(π/2) is a planar
//    two-link arm in frame 1's xy plane  →  q3 (law of cosines), q2, and q4 from the sum.
std::vector<Vector6d> urInverseKinematics(const UrDhParameters& dh,
                                          const Eigen::Isometry3d& T_base_flange,
                                          double q6_when_singular) {
  std::vector<Vector6d> out;
  const Eigen::Matrix3d R = T_base_flange.linear();
  const Eigen::Vector3d p06 = T_base_flange.translation();
  const Eigen::Vector3d p05 = p06 - dh.d6 * R.col(2);
  const double radius = std::hypot(p05.x(), p05.y());
  if (!(radius > 0.0)) return out;
  double s = dh.d4 / radius;
  if (!clampUnit(s)) return out;
  const double phi = std::atan2(p05.y(), p05.x());
  const double shoulder = std::asin(s);
  const auto alpha = UrDhParameters::alpha();
  for (const double q1 : {phi + shoulder, phi + kPi - shoulder}) {
    const double s1 = std::sin(q1), c1 = std::cos(q1);
    double c5 = (p06.x() * s1 - p06.y() * c1 - dh.d4) / dh.d6;
    if (!clampUnit(c5)) continue;
    const double wrist = std::acos(c5);
    for (const double q5 : {wrist, -wrist}) {
      const double s5 = std::sin(q5);
      double q6 = q6_when_singular;
      if (std::abs(s5) > kWristSingular) {
        q6 = std::atan2((-R(0, 1) * s1 + R(1, 1) * c1) / s5, (R(0, 0) * s1 - R(1, 0) * c1) / s5);
      }
      const Eigen::Isometry3d T01 = dhTransform(q1, dh.d1, 0.0, alpha[0]);
      const Eigen::Isometry3d T46 =
          dhTransform(q5, dh.d5, 0.0, alpha[4]) * dhTransform(q6, dh.d6, 0.0, alpha[5]);
      const Eigen::Isometry3d T14 = T01.inverse() * T_base_flange * T46.inverse();
      const Eigen::Vector3d p14 = T14.translation();
      double c3 = (p14.x() * p14.x() + p14.y() * p14.y() - dh.a2 * dh.a2 - dh.a3 * dh.a3) /
                  (2.0 * dh.a2 * dh.a3);
      if (!clampUnit(c3)) continue;
      const double elbow = std::acos(c3);
      for (const double q3 : {elbow, -elbow}) {
        const double q2 = std::atan2(p14.y(), p14.x()) -
                          std::atan2(dh.a3 * std::sin(q3), dh.a2 + dh.a3 * std::cos(q3));
        const double q234 = std::atan2(T14.linear()(1, 0), T14.linear()(0, 0));
        Vector6d q;
        q << q1, q2, q3, q234 - q2 - q3, q5, q6;
        for (int j = 0; j < 6; ++j) q(j) = wrapToPi(q(j));
        addUnique(out, q);
      }
    }
  }
  return out;
}

}  // namespace dangermap::planners
