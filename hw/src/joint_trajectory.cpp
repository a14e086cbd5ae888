#include "dangermap/hw/joint_trajectory.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "dangermap/error.hpp"

namespace dangermap::hw {

JointTrajectory::JointTrajectory(std::vector<JointWaypoint> waypoints)
    : points_(std::move(waypoints)) {
  if (points_.size() < 2)
    throw makeError("joint trajectory needs at least two waypoints, got ", points_.size());
  for (std::size_t i = 0; i < points_.size(); ++i) {
    const auto& p = points_[i];
    if (!std::isfinite(p.t_s) || p.t_s < 0)
      throw makeError("joint trajectory waypoint ", i, ": time ", p.t_s, " is not >= 0");
    if (i > 0 && !(p.t_s > points_[i - 1].t_s))
      throw makeError("joint trajectory waypoint ", i, ": time ", p.t_s,
                      " does not increase (previous ", points_[i - 1].t_s, ")");
    for (int j = 0; j < 6; ++j)
      if (!std::isfinite(p.q[j]))
        throw makeError("joint trajectory waypoint ", i, ": joint ", j + 1, " is not finite");
  }
}

JointTrajectory JointTrajectory::parseCsv(const std::string& text, const std::string& source) {
  std::istringstream in(text);
  std::string line;
  std::vector<JointWaypoint> points;
  int line_no = 0;
  bool first_content = true;
  while (std::getline(in, line)) {
    ++line_no;
    const auto begin = line.find_first_not_of(" \t\r");
    if (begin == std::string::npos || line[begin] == '#') continue;
    std::vector<double> values;
    std::stringstream fields(line);
    std::string field;
    bool numeric = true;
    while (std::getline(fields, field, ',')) {
      const char* s = field.c_str();
      char* end = nullptr;
      const double v = std::strtod(s, &end);
      while (end && (*end == ' ' || *end == '\t' || *end == '\r')) ++end;
      if (end == s || (end && *end != '\0')) {
        numeric = false;
        break;
      }
      values.push_back(v);
    }
    if (!numeric && first_content) {  // a header
      first_content = false;
      continue;
    }
    first_content = false;
    if (!numeric || values.size() != 7)
      throw makeError(source, ":", line_no, ": expected 't,q1,q2,q3,q4,q5,q6' (7 numbers), got '",
                      line, "'");
    JointWaypoint w;
    w.t_s = values[0];
    std::copy(values.begin() + 1, values.end(), w.q.begin());
    points.push_back(w);
  }
  try {
    return JointTrajectory(std::move(points));
  } catch (const Error& e) {
    throw makeError(source, ": ", e.what());
  }
}

JointTrajectory JointTrajectory::loadCsv(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw makeError("cannot read joint trajectory '", path, "'");
  std::stringstream ss;
  ss << f.rdbuf();
  return parseCsv(ss.str(), path);
}

std::size_t JointTrajectory::segment(double t_s) const noexcept {
  const auto it = std::upper_bound(points_.begin(), points_.end(), t_s,
                                   [](double t, const JointWaypoint& w) { return t < w.t_s; });
  const std::size_t k = static_cast<std::size_t>(it - points_.begin());
  return std::clamp<std::size_t>(k, 1, points_.size() - 1) - 1;
}

Joint6 JointTrajectory::position(double t_s) const noexcept {
  if (t_s <= points_.front().t_s) return points_.front().q;
  if (t_s >= points_.back().t_s) return points_.back().q;
  const std::size_t k = segment(t_s);
  const auto& a = points_[k];
  const auto& b = points_[k + 1];
  const double s = (t_s - a.t_s) / (b.t_s - a.t_s);
  Joint6 q;
  for (int j = 0; j < 6; ++j) q[j] = a.q[j] + s * (b.q[j] - a.q[j]);
  return q;
}

Joint6 JointTrajectory::velocity(double t_s) const noexcept {
  if (t_s < points_.front().t_s || t_s >= points_.back().t_s) return Joint6{};
  const std::size_t k = segment(t_s);
  const auto& a = points_[k];
  const auto& b = points_[k + 1];
  Joint6 v;
  for (int j = 0; j < 6; ++j) v[j] = (b.q[j] - a.q[j]) / (b.t_s - a.t_s);
  return v;
}

double JointTrajectory::maxSpeed() const noexcept {
  double m = 0.0;
  for (std::size_t k = 0; k + 1 < points_.size(); ++k)
    for (int j = 0; j < 6; ++j)
      m = std::max(m, std::abs(points_[k + 1].q[j] - points_[k].q[j]) /
                          (points_[k + 1].t_s - points_[k].t_s));
  return m;
}

Joint6 trackingVelocity(const JointTrajectory& trajectory, double t_s, const Joint6& q,
                        double gain_per_s) noexcept {
  const Joint6 ref = trajectory.position(t_s);
  const Joint6 ff = trajectory.velocity(t_s);
  Joint6 qd;
  for (int j = 0; j < 6; ++j) qd[j] = ff[j] + gain_per_s * (ref[j] - q[j]);
  return qd;
}

}  // namespace dangermap::hw
