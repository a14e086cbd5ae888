#include "dangermap/hw/sim/depth_camera.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include "dangermap/error.hpp"
#include "depth_noise.hpp"
#include "scene_internal.hpp"

namespace dangermap::hw::sim {
namespace {

using detail::kInf;

constexpr int kTile = 4;  // 4×4 pixel tiles = one 16-ray packet
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

/// Normalised image coordinates of every column and row: the camera-frame ray of pixel
/// (u, v) is (ru[u], rv[v], 1), so the ray parameter of a hit is its depth z.
struct PixelRays {
  std::vector<double> ru;
  std::vector<double> rv;

  explicit PixelRays(const kernels::CameraModel& c) : ru(c.width), rv(c.height) {
    for (int u = 0; u < c.width; ++u) ru[u] = (u - c.cx) / c.fx;
    for (int v = 0; v < c.height; ++v) rv[v] = (v - c.cy) / c.fy;
  }
};

/// Farthest true depth traced: beyond the range so that flying pixels can mix with a
/// background slightly past max range, and noise can push a surface back inside it.
double traceLimit(const DepthCameraModel& m) { return m.camera.max_range_m * 1.2 + 0.1; }

void checkPose(const Eigen::Isometry3d& T, const char* what) {
  const Eigen::Matrix3d R = T.linear();
  const double err = (R.transpose() * R - Eigen::Matrix3d::Identity()).norm();
  if (!T.matrix().allFinite() || err > 1e-6 || R.determinant() <= 0.0) {
    throw makeError(what, ": T_base_cam is not a finite rigid transform (|R^T R - I| = ", err, ")");
  }
}

/// Base-frame ray direction of pixel (u, v) = column term(u) + row term(v) per axis, padded
/// to whole 4×4 tiles by repeating the last column and row. Every render path builds its
/// directions from these tables, so all of them intersect the very same rays.
struct RayDirections {
  std::vector<double> col[3];
  std::vector<double> row[3];

  RayDirections(const Eigen::Matrix3d& R, const PixelRays& rays, int width, int height) {
    const int tiles_x = (width + kTile - 1) / kTile;
    const int tiles_y = (height + kTile - 1) / kTile;
    for (int k = 0; k < 3; ++k) {
      col[k].resize(static_cast<std::size_t>(tiles_x) * kTile);
      row[k].resize(static_cast<std::size_t>(tiles_y) * kTile);
      for (int u = 0; u < tiles_x * kTile; ++u) {
        col[k][u] = R(k, 0) * rays.ru[std::min(u, width - 1)];
      }
      for (int v = 0; v < tiles_y * kTile; ++v) {
        row[k][v] = R(k, 1) * rays.rv[std::min(v, height - 1)] + R(k, 2);
      }
    }
  }

  Eigen::Vector3d at(int u, int v) const {
    return {col[0][u] + row[0][v], col[1][u] + row[1][v], col[2][u] + row[2][v]};
  }
};

/// Whether the origin `ol` (in the solid's frame) lies outside the closed solid.
bool originOutside(const detail::SolidGeometry& s, const Eigen::Vector3d& ol) {
  switch (s.kind) {
    case SolidKind::kBox:
      return (ol.cwiseAbs() - s.shape).maxCoeff() > 0.0;
    case SolidKind::kSphere:
      return ol.norm() > s.shape.x();
    case SolidKind::kCapsule: {
      const double z = std::clamp(ol.z(), -s.shape.y(), s.shape.y());
      return (ol - Eigen::Vector3d(0.0, 0.0, z)).norm() > s.shape.x();
    }
    case SolidKind::kPlane:
      return ol.z() != 0.0;
  }
  return false;
}

/// The largest true depth that every render of model `m` turns into an invalid pixel: the
/// worst-case noise (the draws reach ±6.3σ; 7σ is used) and the rounding of the disparity
/// quantisation (at most half a step) still leave it below the minimum range. −1 if none.
double surelyInvalidDepth(const DepthCameraModel& m) {
  const double z_lo = m.camera.min_range_m;
  const DepthNoise& n = m.noise;
  const bool quantise =
      m.noise_enabled && n.kind == DepthNoiseKind::kStructuredLight && n.disparity_step_px > 0.0;
  const double bf_steps = quantise ? n.baseline_m * m.camera.fx / n.disparity_step_px : 0.0;
  // Bisection on the monotone worst case z → z + 7σ(z) → z / (1 − z / (2·bf_steps)).
  auto worst = [&](double z) {
    double w = m.noise_enabled ? z + 7.0 * n.sigmaAt(z) : z;
    if (quantise) w = w < bf_steps ? w / (1.0 - 0.5 * w / bf_steps) : kInf;
    return w;
  };
  if (!(worst(0.0) < z_lo)) return -1.0;
  double lo = 0.0, hi = z_lo;
  for (int i = 0; i < 60; ++i) {
    const double mid = 0.5 * (lo + hi);
    (worst(mid) < z_lo ? lo : hi) = mid;
  }
  return lo * (1.0 - 1e-9);
}

/// Whether one convex solid of the scene covers the whole view nearer than `z_cut`: the
/// rays of the four corner pixels all enter it (from outside) no deeper than `z_cut`. The
/// hull of the four entry points lies in the solid and every pixel ray between the corners
/// crosses that hull, so every pixel's first hit is at most that deep.
bool viewCoveredNearerThan(const detail::SceneImpl& scene, const Eigen::Isometry3d& T_base_cam,
                           const RayDirections& dirs, int width, int height, double z_cut) {
  if (!(z_cut > 0.0)) return false;
  const Eigen::Vector3d o = T_base_cam.translation();
  const int us[4] = {0, width - 1, 0, width - 1};
  const int vs[4] = {0, 0, height - 1, height - 1};
  for (std::size_t id = 0; id < scene.committed_count; ++id) {
    const detail::SolidGeometry& s = scene.solids[id].committed;
    const Eigen::Vector3d ol = detail::toSolidFrame(s, o);
    if (!originOutside(s, ol)) continue;
    bool covers = true;
    for (int c = 0; c < 4 && covers; ++c) {
      const Eigen::Vector3d dl = detail::directionToSolidFrame(s, dirs.at(us[c], vs[c]));
      covers = detail::intersectSolidLocal(s, ol, dl, 0.0, z_cut) <= z_cut;
    }
    if (covers) return true;
  }
  return false;
}

/// An all-invalid frame.
void fillInvalid(kernels::PointsSoA& points) {
  std::fill(points.x.begin(), points.x.end(), kNaN);
  std::fill(points.y.begin(), points.y.end(), kNaN);
  std::fill(points.z.begin(), points.z.end(), kNaN);
}

/// Depth of every pixel against the solids for which `use(id)` holds, brute force, rows in
/// parallel: the first hit below `t_far` (+inf for none), with the Embree callbacks'
/// arithmetic and acceptance (a hit must lie strictly before the best so far).
template <typename Use>
void traceDepthOfSolids(const detail::SceneImpl& scene, const Eigen::Vector3d& o,
                        const RayDirections& dirs, int width, int height, double t_far, Use use,
                        double* depth) {
  std::vector<std::size_t> ids;
  std::vector<Eigen::Vector3d> origin_local;
  for (std::size_t id = 0; id < scene.committed_count; ++id) {
    if (!use(id)) continue;
    ids.push_back(id);
    origin_local.push_back(detail::toSolidFrame(scene.solids[id].committed, o));
  }
  tbb::parallel_for(tbb::blocked_range<int>(0, height, 4), [&](const tbb::blocked_range<int>& r) {
    for (int v = r.begin(); v != r.end(); ++v) {
      double* out = depth + static_cast<std::size_t>(v) * width;
      for (int u = 0; u < width; ++u) {
        const Eigen::Vector3d d = dirs.at(u, v);
        double best = t_far;
        bool hit = false;
        for (std::size_t j = 0; j < ids.size(); ++j) {
          const detail::SolidGeometry& s = scene.solids[ids[j]].committed;
          const double t = detail::intersectSolidLocal(
              s, origin_local[j], detail::directionToSolidFrame(s, d), 0.0, best);
          if (t < best) {
            best = t;
            hit = true;
          }
        }
        out[u] = hit ? best : kInf;
      }
    }
  });
}

/// Image rectangle [u0, u1] × [v0, v1] that holds every pixel whose ray can meet a solid
/// with base-frame bounds `box` (the projected corners, one pixel of margin), or false when
/// it is off the image. A box reaching behind the image plane takes the whole image.
bool projectedRect(const Eigen::AlignedBox3d& box, const Eigen::Isometry3d& T_cam_base,
                   const kernels::CameraModel& c, int rect[4]) {
  double umin = kInf, umax = -kInf, vmin = kInf, vmax = -kInf;
  for (int corner = 0; corner < 8; ++corner) {
    const Eigen::Vector3d q =
        T_cam_base * box.corner(static_cast<Eigen::AlignedBox3d::CornerType>(corner));
    if (!(q.z() > 1e-6)) {
      rect[0] = 0;
      rect[1] = c.width - 1;
      rect[2] = 0;
      rect[3] = c.height - 1;
      return true;
    }
    const double u = c.fx * q.x() / q.z() + c.cx;
    const double v = c.fy * q.y() / q.z() + c.cy;
    umin = std::min(umin, u);
    umax = std::max(umax, u);
    vmin = std::min(vmin, v);
    vmax = std::max(vmax, v);
  }
  rect[0] = static_cast<int>(std::max(0.0, std::floor(umin) - 1.0));
  rect[1] = static_cast<int>(std::min(c.width - 1.0, std::ceil(umax) + 1.0));
  rect[2] = static_cast<int>(std::max(0.0, std::floor(vmin) - 1.0));
  rect[3] = static_cast<int>(std::min(c.height - 1.0, std::ceil(vmax) + 1.0));
  return rect[0] <= rect[1] && rect[2] <= rect[3];
}

/// Pass 1 with Embree: exact true depth (+inf for no surface within `t_far`) of every
/// pixel, 16-ray packets over 4×4 tiles, tile rows in parallel. The callbacks intersect the
/// exact double rays (see ExactRayContext), so depths match the brute-force reference.
void traceDepthEmbree(const detail::SceneImpl& scene, const Eigen::Isometry3d& T_base_cam,
                      const PixelRays& rays, int width, int height, double t_far, double* depth) {
  const Eigen::Matrix3d R = T_base_cam.linear();
  const Eigen::Vector3d o = T_base_cam.translation();
  std::vector<Eigen::Vector3d> origin_local(scene.committed_count);
  for (std::size_t id = 0; id < scene.committed_count; ++id) {
    origin_local[id] = detail::toSolidFrame(scene.solids[id].committed, o);
  }
  const int tiles_x = (width + kTile - 1) / kTile;
  const int tiles_y = (height + kTile - 1) / kTile;
  const RayDirections dirs(R, rays, width, height);
  const std::vector<double>* col = dirs.col;
  const std::vector<double>* row = dirs.row;
  tbb::parallel_for(tbb::blocked_range<int>(0, tiles_y), [&](const tbb::blocked_range<int>& r) {
    alignas(64) double dir[3][16];
    alignas(64) double t_exact[16];
    detail::ExactRayContext exact;
    rtcInitIntersectContext(&exact.context);
    exact.context.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
    exact.origin_base = o;
    exact.dir_x = dir[0];
    exact.dir_y = dir[1];
    exact.dir_z = dir[2];
    exact.t_exact = t_exact;
    exact.origin_local = origin_local.data();
    alignas(64) RTCRayHit16 rh;
    alignas(64) int valid[16];
    float* ray_dir[3] = {rh.ray.dir_x, rh.ray.dir_y, rh.ray.dir_z};
    for (int i = 0; i < 16; ++i) {
      rh.ray.org_x[i] = static_cast<float>(o.x());
      rh.ray.org_y[i] = static_cast<float>(o.y());
      rh.ray.org_z[i] = static_cast<float>(o.z());
      rh.ray.tnear[i] = 0.0f;
      rh.ray.time[i] = 0.0f;
      rh.ray.mask[i] = 0xFFFFFFFFu;
      rh.ray.id[i] = static_cast<unsigned>(i);
      rh.ray.flags[i] = 0;
    }
    for (int ty = r.begin(); ty != r.end(); ++ty) {
      const int v0 = ty * kTile;
      for (int tx = 0; tx < tiles_x; ++tx) {
        const int u0 = tx * kTile;
        const bool interior = u0 + kTile <= width && v0 + kTile <= height;
        for (int i = 0; i < 16; ++i) {
          valid[i] = (interior || (u0 + i % kTile < width && v0 + i / kTile < height)) ? -1 : 0;
        }
        for (int k = 0; k < 3; ++k) {
          for (int j = 0; j < kTile; ++j) {
            for (int c = 0; c < kTile; ++c) dir[k][j * kTile + c] = col[k][u0 + c] + row[k][v0 + j];
          }
          for (int i = 0; i < 16; ++i) ray_dir[k][i] = static_cast<float>(dir[k][i]);
        }
        for (int i = 0; i < 16; ++i) {
          t_exact[i] = t_far;
          rh.ray.tfar[i] = static_cast<float>(t_far);
          rh.hit.geomID[i] = RTC_INVALID_GEOMETRY_ID;
          rh.hit.instID[0][i] = RTC_INVALID_GEOMETRY_ID;
        }
        rtcIntersect16(valid, scene.scene, &exact.context, &rh);
        for (int j = 0; j < kTile && v0 + j < height; ++j) {
          double* out = depth + static_cast<std::size_t>(v0 + j) * width + u0;
          for (int c = 0; c < kTile && u0 + c < width; ++c) {
            const int i = j * kTile + c;
            out[c] = rh.hit.geomID[i] != RTC_INVALID_GEOMETRY_ID ? t_exact[i] : kInf;
          }
        }
      }
    }
  });
}

/// Pass 1 by brute force (the plain reference).
void traceDepthReference(const Scene& scene, const Eigen::Isometry3d& T_base_cam,
                         const PixelRays& rays, int width, int height, double t_far,
                         double* depth) {
  const Eigen::Matrix3d R = T_base_cam.linear();
  const Eigen::Vector3d o = T_base_cam.translation();
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      const Eigen::Vector3d d = R.col(0) * rays.ru[u] + R.col(1) * rays.rv[v] + R.col(2);
      const RayHit hit = scene.intersectReference(o, d, t_far);
      depth[static_cast<std::size_t>(v) * width + u] = hit.hit ? hit.t : kInf;
    }
  }
}

/// Pass 2 for rows [v0, v1): noise, range limits and back-projection into camera-frame
/// points. Every pixel depends only on the true depths and its own noise draws (draw 0:
/// the Gaussian, draws 1 and 2: the flying-pixel decision and mix). Each row runs as a few
/// branch-free loops the compiler vectorises, with the rare cases (normal tails, flying
/// pixels) patched in between.
void shadeRows(const DepthCameraModel& m, const PixelRays& rays, const double* depth,
               std::uint64_t noise_key, int v0, int v1, kernels::PointsSoA& points) {
  const int w = m.camera.width;
  const int h = m.camera.height;
  const DepthNoise& noise = m.noise;
  const bool flying = m.noise_enabled && noise.kind == DepthNoiseKind::kTimeOfFlight &&
                      noise.flying_pixel_probability > 0.0;
  const bool quantise = m.noise_enabled && noise.kind == DepthNoiseKind::kStructuredLight &&
                        noise.disparity_step_px > 0.0;
  // Disparity in quantisation steps is bf_steps / z.
  const double bf_steps =
      noise.baseline_m * m.camera.fx / std::max(noise.disparity_step_px, 1e-300);
  const double z_lo = m.camera.min_range_m;
  const double z_hi = m.camera.max_range_m;
  const double c0 = noise.sigma_c0_m;
  const double c1 = noise.sigma_c1;
  const double c2 = noise.sigma_c2_per_m;
  std::vector<double> z(w), uniform(w), gaussian(w);
  std::vector<double> col_min(flying ? w : 0), col_max(flying ? w : 0);
  for (int v = v0; v < v1; ++v) {
    const std::size_t row_start = static_cast<std::size_t>(v) * w;
    const double* row = depth + row_start;
    std::copy(row, row + w, z.begin());
    if (m.noise_enabled) {
      for (int u = 0; u < w; ++u) {
        uniform[u] = detail::uniformFromDraw(detail::pixelDraw(noise_key, row_start + u, 0));
        gaussian[u] = detail::normalQuantileCentral(uniform[u]);
      }
      for (int u = 0; u < w; ++u) {
        if (uniform[u] <= detail::kNormalTail || uniform[u] >= 1.0 - detail::kNormalTail) {
          gaussian[u] = detail::normalQuantile(uniform[u]);
        }
      }
    }
    if (flying) {
      // 3×3 neighbourhood extremes of the valid true depths, separably: over three rows,
      // then three columns. No-hit pixels are +inf: neutral for the minimum, −inf for the
      // maximum.
      const double* up = depth + static_cast<std::size_t>(std::max(v - 1, 0)) * w;
      const double* down = depth + static_cast<std::size_t>(std::min(v + 1, h - 1)) * w;
      for (int u = 0; u < w; ++u) {
        col_min[u] = std::min(std::min(up[u], row[u]), down[u]);
        const double a = up[u] < kInf ? up[u] : -kInf;
        const double b = row[u] < kInf ? row[u] : -kInf;
        const double c = down[u] < kInf ? down[u] : -kInf;
        col_max[u] = std::max(std::max(a, b), c);
      }
      for (int u = 0; u < w; ++u) {
        const int ul = std::max(u - 1, 0);
        const int ur = std::min(u + 1, w - 1);
        const double lo = std::min(std::min(col_min[ul], col_min[u]), col_min[ur]);
        const double hi = std::max(std::max(col_max[ul], col_max[u]), col_max[ur]);
        // The pixel's footprint straddles a depth edge and mixes both returns.
        if (row[u] < kInf && hi - lo > noise.flying_pixel_min_jump_m &&
            detail::uniformFromDraw(detail::pixelDraw(noise_key, row_start + u, 1)) <
                noise.flying_pixel_probability) {
          z[u] = lo + detail::uniformFromDraw(detail::pixelDraw(noise_key, row_start + u, 2)) *
                          (hi - lo);
        }
      }
    }
    if (m.noise_enabled) {
      for (int u = 0; u < w; ++u) {
        const double noisy = z[u] + (c0 + c1 * z[u] + c2 * z[u] * z[u]) * gaussian[u];
        z[u] = row[u] < kInf ? noisy : kInf;  // no-hit pixels stay +inf, never NaN
      }
    }
    if (quantise) {
      for (int u = 0; u < w; ++u) {
        // Nearest whole step of disparity (positive, so truncating x + 0.5 rounds). The
        // clamp keeps the int conversion defined for depths near 0 or +inf (0 steps: +inf,
        // out of range like any depth near 0).
        const double d = bf_steps / z[u] + 0.5;
        const double clamped = d < 0x1.0p30 ? (d > 0.0 ? d : 0.0) : 0x1.0p30;
        const double steps = static_cast<double>(static_cast<std::int32_t>(clamped));
        z[u] = bf_steps / steps;
      }
    }
    float* px = points.x.data() + row_start;
    float* py = points.y.data() + row_start;
    float* pz = points.z.data() + row_start;
    const double ry = rays.rv[v];
    for (int u = 0; u < w; ++u) {
      // Convert unconditionally and select, so the loop has no branches.
      const bool in_range = (z[u] >= z_lo) & (z[u] <= z_hi);
      const float x = static_cast<float>(rays.ru[u] * z[u]);
      const float y = static_cast<float>(ry * z[u]);
      const float zf = static_cast<float>(z[u]);
      px[u] = in_range ? x : kNaN;
      py[u] = in_range ? y : kNaN;
      pz[u] = in_range ? zf : kNaN;
    }
  }
}

void prepareFrame(const DepthCameraModel& m, const Eigen::Isometry3d& T_base_cam, double stamp_s,
                  kernels::Frame& out) {
  out.stamp_s = stamp_s;
  out.organised = true;
  out.camera = m.camera;
  out.camera.sensor = m.noise.kind == DepthNoiseKind::kTimeOfFlight
                          ? kernels::DepthSensor::kTimeOfFlight
                          : kernels::DepthSensor::kStructuredLight;
  out.T_base_cam = T_base_cam;
  out.points.resize(static_cast<std::size_t>(m.camera.width) * m.camera.height);
}

}  // namespace

struct DepthRenderCache::State {
  std::uint64_t scene_serial = 0;
  std::uint64_t static_version = 0;
  Eigen::Matrix4d T = Eigen::Matrix4d::Constant(std::numeric_limits<double>::quiet_NaN());
  int width = 0;
  int height = 0;
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0, t_far = 0.0;
  std::vector<double> static_depth;  ///< first hits of the static solids, +inf for none
  std::vector<double> depth;         ///< the frame's true depths (scratch)
  std::size_t rebuilds = 0;
};

DepthRenderCache::DepthRenderCache() : state_(std::make_unique<State>()) {}
DepthRenderCache::~DepthRenderCache() = default;
DepthRenderCache::DepthRenderCache(DepthRenderCache&&) noexcept = default;
DepthRenderCache& DepthRenderCache::operator=(DepthRenderCache&&) noexcept = default;
std::size_t DepthRenderCache::rebuilds() const noexcept { return state_->rebuilds; }

void DepthCameraModel::validate() const {
  const kernels::CameraModel& c = camera;
  if (c.width <= 0 || c.height <= 0) {
    throw makeError("DepthCameraModel '", name, "': image size must be positive, got ", c.width,
                    "x", c.height);
  }
  if (!(c.fx > 0.0) || !(c.fy > 0.0) || !std::isfinite(c.fx) || !std::isfinite(c.fy)) {
    throw makeError("DepthCameraModel '", name, "': focal lengths must be positive, got fx=", c.fx,
                    " fy=", c.fy);
  }
  if (!std::isfinite(c.cx) || !std::isfinite(c.cy)) {
    throw makeError("DepthCameraModel '", name, "': principal point not finite (", c.cx, ", ", c.cy,
                    ")");
  }
  if (!(c.min_range_m >= 0.0) || !(c.max_range_m > c.min_range_m) ||
      !std::isfinite(c.max_range_m)) {
    throw makeError("DepthCameraModel '", name,
                    "': need 0 <= min_range_m < max_range_m < inf, got ", c.min_range_m, " and ",
                    c.max_range_m);
  }
  if (!(rate_hz > 0.0) || !std::isfinite(rate_hz)) {
    throw makeError("DepthCameraModel '", name, "': rate_hz must be positive, got ", rate_hz);
  }
  const DepthNoise& n = noise;
  if (!(n.sigma_c0_m >= 0.0) || !(n.sigma_c1 >= 0.0) || !(n.sigma_c2_per_m >= 0.0) ||
      !std::isfinite(n.sigma_c0_m + n.sigma_c1 + n.sigma_c2_per_m)) {
    throw makeError("DepthCameraModel '", name,
                    "': sigma coefficients must be >= 0, got c0=", n.sigma_c0_m, " c1=", n.sigma_c1,
                    " c2=", n.sigma_c2_per_m);
  }
  if (!(n.flying_pixel_probability >= 0.0 && n.flying_pixel_probability <= 1.0) ||
      !(n.flying_pixel_min_jump_m > 0.0)) {
    throw makeError("DepthCameraModel '", name,
                    "': need flying_pixel_probability in [0, 1] and flying_pixel_min_jump_m > 0, "
                    "got ",
                    n.flying_pixel_probability, " and ", n.flying_pixel_min_jump_m);
  }
  if (!(n.disparity_step_px >= 0.0) || (n.disparity_step_px > 0.0 && !(n.baseline_m > 0.0))) {
    throw makeError("DepthCameraModel '", name,
                    "': need disparity_step_px >= 0 and baseline_m > 0 when quantising, got ",
                    n.disparity_step_px, " and ", n.baseline_m);
  }
}

void DepthCameraModel::renderDepth(const Scene& scene, const Eigen::Isometry3d& T_base_cam,
                                   double stamp_s, std::uint64_t frame_index,
                                   kernels::Frame& out) const {
  validate();
  checkPose(T_base_cam, "DepthCameraModel::renderDepth");
  const int w = camera.width;
  const int h = camera.height;
  const PixelRays rays(camera);
  prepareFrame(*this, T_base_cam, stamp_s, out);
  if (viewCoveredNearerThan(scene.impl(), T_base_cam,
                            RayDirections(T_base_cam.linear(), rays, w, h), w, h,
                            surelyInvalidDepth(*this))) {
    fillInvalid(out.points);
    return;
  }
  // Every entry is written by pass 1; no need to zero it first.
  const std::unique_ptr<double[]> depth(new double[static_cast<std::size_t>(w) * h]);
  traceDepthEmbree(scene.impl(), T_base_cam, rays, w, h, traceLimit(*this), depth.get());
  const std::uint64_t key = detail::frameNoiseKey(seed, frame_index);
  tbb::parallel_for(tbb::blocked_range<int>(0, h, 8), [&](const tbb::blocked_range<int>& r) {
    shadeRows(*this, rays, depth.get(), key, r.begin(), r.end(), out.points);
  });
}

void DepthCameraModel::renderDepth(const Scene& scene, const Eigen::Isometry3d& T_base_cam,
                                   double stamp_s, std::uint64_t frame_index, kernels::Frame& out,
                                   DepthRenderCache& cache) const {
  validate();
  checkPose(T_base_cam, "DepthCameraModel::renderDepth");
  const int w = camera.width;
  const int h = camera.height;
  const std::size_t n = static_cast<std::size_t>(w) * h;
  const detail::SceneImpl& impl = scene.impl();
  const PixelRays rays(camera);
  const RayDirections dirs(T_base_cam.linear(), rays, w, h);
  prepareFrame(*this, T_base_cam, stamp_s, out);
  if (viewCoveredNearerThan(impl, T_base_cam, dirs, w, h, surelyInvalidDepth(*this))) {
    fillInvalid(out.points);
    return;
  }
  const double t_far = traceLimit(*this);
  const Eigen::Vector3d o = T_base_cam.translation();
  DepthRenderCache::State& c = *cache.state_;
  const bool same = c.scene_serial == impl.scene_serial &&
                    c.static_version == impl.static_version && c.T == T_base_cam.matrix() &&
                    c.width == w && c.height == h && c.fx == camera.fx && c.fy == camera.fy &&
                    c.cx == camera.cx && c.cy == camera.cy && c.t_far == t_far &&
                    c.static_depth.size() == n;
  if (!same) {
    c.static_depth.resize(n);
    traceDepthOfSolids(
        impl, o, dirs, w, h, t_far, [&](std::size_t id) { return !impl.solids[id].moving; },
        c.static_depth.data());
    c.scene_serial = impl.scene_serial;
    c.static_version = impl.static_version;
    c.T = T_base_cam.matrix();
    c.width = w;
    c.height = h;
    c.fx = camera.fx;
    c.fy = camera.fy;
    c.cx = camera.cx;
    c.cy = camera.cy;
    c.t_far = t_far;
    ++c.rebuilds;
  }
  c.depth = c.static_depth;
  // The moving solids, each over the pixels its bounds project to. The first hit is the
  // nearest over all solids whatever the order they are tried in, so the result is the
  // full trace's to the bit.
  const Eigen::Isometry3d T_cam_base = T_base_cam.inverse();
  struct Moving {
    std::size_t id;
    Eigen::Vector3d origin_local;
    int rect[4];
  };
  std::vector<Moving> moving;
  for (std::size_t id = 0; id < impl.committed_count; ++id) {
    const detail::SolidGeometry& s = impl.solids[id].committed;
    if (!impl.solids[id].moving) continue;
    Moving m{id, detail::toSolidFrame(s, o), {0, 0, 0, 0}};
    if (projectedRect(detail::solidBounds(s), T_cam_base, camera, m.rect)) moving.push_back(m);
  }
  double* depth = c.depth.data();
  tbb::parallel_for(tbb::blocked_range<int>(0, h, 4), [&](const tbb::blocked_range<int>& r) {
    for (int v = r.begin(); v != r.end(); ++v) {
      double* row = depth + static_cast<std::size_t>(v) * w;
      for (const Moving& m : moving) {
        if (v < m.rect[2] || v > m.rect[3]) continue;
        const detail::SolidGeometry& s = impl.solids[m.id].committed;
        for (int u = m.rect[0]; u <= m.rect[1]; ++u) {
          const double limit = row[u] < kInf ? row[u] : t_far;
          const double t = detail::intersectSolidLocal(
              s, m.origin_local, detail::directionToSolidFrame(s, dirs.at(u, v)), 0.0, limit);
          if (t < limit) row[u] = t;
        }
      }
    }
  });
  const std::uint64_t key = detail::frameNoiseKey(seed, frame_index);
  tbb::parallel_for(tbb::blocked_range<int>(0, h, 8), [&](const tbb::blocked_range<int>& r) {
    shadeRows(*this, rays, depth, key, r.begin(), r.end(), out.points);
  });
}

void DepthCameraModel::renderDepthReference(const Scene& scene, const Eigen::Isometry3d& T_base_cam,
                                            double stamp_s, std::uint64_t frame_index,
                                            kernels::Frame& out) const {
  validate();
  checkPose(T_base_cam, "DepthCameraModel::renderDepthReference");
  const int w = camera.width;
  const int h = camera.height;
  const PixelRays rays(camera);
  // Every entry is written by pass 1; no need to zero it first.
  const std::unique_ptr<double[]> depth(new double[static_cast<std::size_t>(w) * h]);
  traceDepthReference(scene, T_base_cam, rays, w, h, traceLimit(*this), depth.get());
  prepareFrame(*this, T_base_cam, stamp_s, out);
  shadeRows(*this, rays, depth.get(), detail::frameNoiseKey(seed, frame_index), 0, h, out.points);
}

DepthCameraModel kinectV2(std::uint64_t seed) {
  DepthCameraModel m;
  m.name = "Kinect V2";
  m.camera = {512, 424, 365.0, 365.0, 255.5, 211.5, 0.5, 4.5};
  m.rate_hz = 15.0;
  m.noise.kind = DepthNoiseKind::kTimeOfFlight;
  m.noise.sigma_c0_m = 0.5e-3;
  m.noise.sigma_c1 = 0.75e-3;
  m.noise.sigma_c2_per_m = 0.25e-3;
  m.noise.flying_pixel_min_jump_m = 0.05;
  m.noise.flying_pixel_probability = 0.3;
  m.seed = seed;
  return m;
}

DepthCameraModel kinectV1(std::uint64_t seed) {
  DepthCameraModel m;
  m.name = "Kinect V1";
  m.camera = {640, 480, 525.0, 525.0, 319.5, 239.5, 0.8, 4.0};
  m.rate_hz = 15.0;
  m.noise.kind = DepthNoiseKind::kStructuredLight;
  m.noise.sigma_c2_per_m = 1.5e-3;
  m.noise.baseline_m = 0.075;
  m.noise.disparity_step_px = 0.125;
  m.seed = seed;
  return m;
}

DepthCameraModel intelF200(std::uint64_t seed) {
  DepthCameraModel m;
  m.name = "Intel F200";
  m.camera = {640, 480, 475.0, 475.0, 319.5, 239.5, 0.2, 1.2};
  m.rate_hz = 30.0;
  m.noise.kind = DepthNoiseKind::kStructuredLight;
  m.noise.sigma_c2_per_m = 4.0e-3;
  m.noise.disparity_step_px = 0.0;
  m.seed = seed;
  return m;
}

Eigen::Isometry3d lookAt(const Eigen::Vector3d& eye_base, const Eigen::Vector3d& target_base,
                         const Eigen::Vector3d& up_base) {
  const Eigen::Vector3d forward = target_base - eye_base;
  if (!eye_base.allFinite() || !target_base.allFinite() || !up_base.allFinite() ||
      !(forward.norm() > 0.0)) {
    throw makeError("lookAt: eye (", eye_base.transpose(), ") and target (",
                    target_base.transpose(), ") must be finite and distinct");
  }
  const Eigen::Vector3d z = forward.normalized();
  const Eigen::Vector3d right = z.cross(up_base);
  if (!(right.norm() > 1e-9 * up_base.norm())) {
    throw makeError("lookAt: view direction (", z.transpose(), ") is parallel to up (",
                    up_base.transpose(), ")");
  }
  const Eigen::Vector3d x = right.normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear().col(0) = x;
  T.linear().col(1) = y;
  T.linear().col(2) = z;
  T.translation() = eye_base;
  return T;
}

}  // namespace dangermap::hw::sim
