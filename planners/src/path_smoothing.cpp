#include "path_smoothing.hpp"

#include <algorithm>

namespace dangermap::planners::detail {

double shortcutPath(std::vector<Eigen::VectorXd>& path, const CollisionChecker& checker,
                    const EdgeObjective& objective, int attempts, std::mt19937& rng) {
  if (path.size() < 2) return 0.0;
  std::vector<double> edge(path.size() - 1);
  double total = 0.0;
  for (std::size_t i = 0; i + 1 < path.size(); ++i)
    total += edge[i] = objective(path[i], path[i + 1]);

  constexpr double kEps = 1e-9;
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int attempt = 0; attempt < attempts && path.size() > 2; ++attempt) {
    // Two points on the path, uniform in joint-space arc length.
    std::vector<double> cum(path.size(), 0.0);
    for (std::size_t i = 1; i < path.size(); ++i)
      cum[i] = cum[i - 1] + (path[i] - path[i - 1]).norm();
    const double L = cum.back();
    if (!(L > 0.0)) break;
    double s1 = unit(rng) * L, s2 = unit(rng) * L;
    if (s1 > s2) std::swap(s1, s2);
    auto locate = [&](double s, std::size_t& e, double& f) {
      e = static_cast<std::size_t>(std::upper_bound(cum.begin(), cum.end(), s) - cum.begin());
      e = e == 0 ? 0 : std::min(e - 1, path.size() - 2);
      const double len = cum[e + 1] - cum[e];
      f = len > 0.0 ? std::clamp((s - cum[e]) / len, 0.0, 1.0) : 0.0;
    };
    std::size_t e1 = 0, e2 = 0;
    double f1 = 0.0, f2 = 0.0;
    locate(s1, e1, f1);
    locate(s2, e2, f2);
    if (e1 == e2) continue;
    // Snap near-vertex points onto the vertex (no zero-length edges).
    if (f1 > 1.0 - kEps) {
      ++e1;
      f1 = 0.0;
    }
    if (f2 < kEps) {
      --e2;
      f2 = 1.0;
    }
    if (e1 >= e2) continue;  // one edge: a straight motion cannot get shorter
    const Eigen::VectorXd qa = path[e1] + f1 * (path[e1 + 1] - path[e1]);
    const Eigen::VectorXd qb = path[e2] + f2 * (path[e2 + 1] - path[e2]);
    if ((qb - qa).norm() < kEps) continue;
    double old_part = 0.0;
    for (std::size_t e = e1; e <= e2; ++e) old_part += edge[e];
    if (!checker.motionFree(qa, qb)) continue;
    const bool keep_a = f1 > 0.0, keep_b = f2 < 1.0;
    const double head = keep_a ? objective(path[e1], qa) : 0.0;
    const double mid = objective(qa, qb);
    const double tail = keep_b ? objective(qb, path[e2 + 1]) : 0.0;
    const double new_part = head + mid + tail;
    if (!(new_part < old_part - kEps)) continue;
    std::vector<Eigen::VectorXd> np(path.begin(), path.begin() + static_cast<long>(e1) + 1);
    std::vector<double> ne(edge.begin(), edge.begin() + static_cast<long>(e1));
    if (keep_a) {
      np.push_back(qa);
      ne.push_back(head);
    }
    ne.push_back(mid);
    if (keep_b) {
      np.push_back(qb);
      ne.push_back(tail);
    }
    np.insert(np.end(), path.begin() + static_cast<long>(e2) + 1, path.end());
    ne.insert(ne.end(), edge.begin() + static_cast<long>(e2) + 1, edge.end());
    path = std::move(np);
    edge = std::move(ne);
    total += new_part - old_part;
  }
  // The direct motion last: tried first, it would replace a detour whose raw RRT path costs
  // more than the straight motion before shortcuts could make the detour the cheaper one.
  if (path.size() > 2 && checker.motionFree(path.front(), path.back())) {
    const double direct = objective(path.front(), path.back());
    if (direct < total - kEps) {
      path = {path.front(), path.back()};
      return direct;
    }
  }
  return total;
}

}  // namespace dangermap::planners::detail
