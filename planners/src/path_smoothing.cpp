#include "path_smoothing.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace dangermap::planners::detail {

namespace {
constexpr double kEps = 1e-9;
}  // namespace

PathShortcutter::PathShortcutter(std::vector<Eigen::VectorXd> path, const CollisionChecker& checker,
                                 const EdgeObjective& objective)
    : path_(std::move(path)), checker_(&checker), objective_(&objective) {
  if (path_.size() < 2) return;
  cumulative_.resize(path_.size() - 1);
  for (std::size_t e = 0; e + 1 < path_.size(); ++e) {
    objective_->within(path_[e], path_[e + 1], std::numeric_limits<double>::infinity(),
                       cumulative_[e]);
  }
}

double PathShortcutter::value() const {
  double t = 0.0;
  for (const auto& c : cumulative_) t += c.back();
  return t;
}

void PathShortcutter::shortcutRandomly(int attempts, std::mt19937& rng, int patience) {
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<double> arc;
  int since_accepted = 0;
  for (int attempt = 0; attempt < attempts && path_.size() > 2; ++attempt) {
    if (patience > 0 && since_accepted >= patience) break;
    const int accepted = stats_.accepted;
    arc.assign(path_.size(), 0.0);
    for (std::size_t i = 1; i < path_.size(); ++i)
      arc[i] = arc[i - 1] + (path_[i] - path_[i - 1]).norm();
    if (!(arc.back() > 0.0)) return;
    double s1 = unit(rng) * arc.back(), s2 = unit(rng) * arc.back();
    if (s1 > s2) std::swap(s1, s2);
    Point a = locate(arc, s1), b = locate(arc, s2);
    // Vertices as the start of their next edge (a) or the end of their previous one (b).
    if (a.k == steps(a.edge)) a = {a.edge + 1, 0};
    if (b.k == 0 && b.edge > 0) b = {b.edge - 1, steps(b.edge - 1)};
    if (a.edge >= b.edge) continue;  // one edge: a straight motion cannot get shorter
    tryShortcut(a, b);
    since_accepted = stats_.accepted > accepted ? 0 : since_accepted + 1;
  }
}

void PathShortcutter::shortcutDirectly() {
  if (path_.size() > 2) tryShortcut({0, 0}, {path_.size() - 2, steps(path_.size() - 2)});
}

PathShortcutter::Point PathShortcutter::locate(const std::vector<double>& arc, double s) const {
  auto e = static_cast<std::size_t>(std::upper_bound(arc.begin(), arc.end(), s) - arc.begin());
  e = e == 0 ? 0 : std::min(e - 1, path_.size() - 2);
  const double len = arc[e + 1] - arc[e];
  const double f = len > 0.0 ? std::clamp((s - arc[e]) / len, 0.0, 1.0) : 0.0;
  return {e, static_cast<int>(std::lround(f * steps(e)))};
}

// Sample state k of edge e, computed as the objective computes it.
Eigen::VectorXd PathShortcutter::state(const Point& p) const {
  const int n = steps(p.edge);
  if (p.k == 0) return path_[p.edge];
  if (p.k == n) return path_[p.edge + 1];
  return path_[p.edge] + (static_cast<double>(p.k) / n) * (path_[p.edge + 1] - path_[p.edge]);
}

void PathShortcutter::tryShortcut(const Point& a, const Point& b) {
  ++stats_.attempts;
  const int nb = steps(b.edge);
  const Eigen::VectorXd qa = state(a), qb = state(b);
  if ((qb - qa).norm() < kEps) return;
  // The kept partial edges must be sampled as the parts of their edges they were, so that
  // their cached values are theirs (the step count can differ only by rounding at a ceil).
  if (a.k > 0 && objective_->steps(path_[a.edge], qa) != a.k) return;
  if (b.k < nb && objective_->steps(qb, path_[b.edge + 1]) != nb - b.k) return;
  const auto& ca = cumulative_[a.edge];
  const auto& cb = cumulative_[b.edge];
  double old_part =
      (ca.back() - ca[static_cast<std::size_t>(a.k)]) + cb[static_cast<std::size_t>(b.k)];
  for (std::size_t e = a.edge + 1; e < b.edge; ++e) old_part += cumulative_[e].back();
  const double bound = old_part - kEps;
  // Cheapest rejection first: the bound needs two states; one state of the motion check, the
  // middle one, where most shortcuts that collide do; the objective (a coarse estimate in the
  // planner) stops once above the bound; the whole motion check last.
  if (objective_->lower_bound(qa, qb) >= bound) {
    ++stats_.bound_rejected;
    return;
  }
  const int n_check = checker_->motionSteps(qa, qb);
  if (n_check > 1 &&
      !checker_->isFree(qa + (static_cast<double>(n_check / 2) / n_check) * (qb - qa))) {
    ++stats_.collision_rejected;
    return;
  }
  std::vector<double> mid;
  if (!(objective_->within(qa, qb, bound, mid) < bound)) {
    ++stats_.cost_rejected;
    return;
  }
  if (!checker_->motionFree(qa, qb)) {
    ++stats_.collision_rejected;
    return;
  }
  ++stats_.accepted;
  std::vector<Eigen::VectorXd> np(path_.begin(), path_.begin() + static_cast<long>(a.edge) + 1);
  std::vector<std::vector<double>> nc(cumulative_.begin(),
                                      cumulative_.begin() + static_cast<long>(a.edge));
  if (a.k > 0) {
    np.push_back(qa);
    nc.emplace_back(ca.begin(), ca.begin() + a.k + 1);
  }
  nc.push_back(std::move(mid));
  if (b.k < nb) {
    np.push_back(qb);
    std::vector<double> tail(cb.begin() + b.k, cb.end());
    const double base = tail.front();
    for (double& v : tail) v -= base;
    nc.push_back(std::move(tail));
  }
  np.insert(np.end(), path_.begin() + static_cast<long>(b.edge) + 1, path_.end());
  nc.insert(nc.end(), std::make_move_iterator(cumulative_.begin() + static_cast<long>(b.edge) + 1),
            std::make_move_iterator(cumulative_.end()));
  path_ = std::move(np);
  cumulative_ = std::move(nc);
}

int removeWaypointsNotRaisingValue(
    std::vector<Eigen::VectorXd>& path,
    const std::function<bool(const Eigen::VectorXd&, const Eigen::VectorXd&)>& motion_free,
    const std::function<double(const Eigen::VectorXd&, const Eigen::VectorXd&)>& value) {
  if (path.size() <= 2) return 0;
  const int before = static_cast<int>(path.size());
  // Each edge's value, computed once; a removal replaces two entries by one.
  std::vector<double> edge(path.size() - 1);
  for (std::size_t i = 0; i + 1 < path.size(); ++i) edge[i] = value(path[i], path[i + 1]);
  double total = 0.0;
  for (double v : edge) total += v;
  if (motion_free(path.front(), path.back())) {
    const double direct = value(path.front(), path.back());
    if (direct <= total) {
      path = {path.front(), path.back()};
      return before - 2;
    }
  }
  bool removed = true;
  while (removed && path.size() > 2) {
    removed = false;
    for (std::size_t i = 1; i + 1 < path.size(); ++i) {
      if (!motion_free(path[i - 1], path[i + 1])) continue;
      const double joined = value(path[i - 1], path[i + 1]);
      if (joined > edge[i - 1] + edge[i]) continue;
      path.erase(path.begin() + static_cast<std::ptrdiff_t>(i));
      edge[i - 1] = joined;
      edge.erase(edge.begin() + static_cast<std::ptrdiff_t>(i));
      removed = true;
      break;
    }
  }
  return before - static_cast<int>(path.size());
}

}  // namespace dangermap::planners::detail
