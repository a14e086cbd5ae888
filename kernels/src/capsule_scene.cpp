#include "dangermap/kernels/capsule_scene.hpp"

#include <embree3/rtcore.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>

#include "dangermap/error.hpp"

namespace dangermap::kernels {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Smallest root t ≥ 0 of a·t² + 2·b·t + c = 0 (a > 0), or +inf.
double smallestNonNegativeRoot(double a, double b, double c) {
  const double disc = b * b - a * c;
  if (disc < 0.0) return kInf;
  const double s = std::sqrt(disc);
  const double t0 = (-b - s) / a;
  const double t1 = (-b + s) / a;
  if (t0 >= 0.0) return t0;
  if (t1 >= 0.0) return 0.0;  // inside (c <= 0) or the whole hit lies behind: see callers
  return kInf;
}

double raySphereHit(const Eigen::Vector3d& o, const Eigen::Vector3d& d, const Eigen::Vector3d& c,
                    double r) {
  const Eigen::Vector3d m = o - c;
  const double cc = m.squaredNorm() - r * r;
  if (cc <= 0.0) return 0.0;
  const double a = d.squaredNorm();
  const double b = m.dot(d);
  if (b >= 0.0) return kInf;  // outside and moving away
  return smallestNonNegativeRoot(a, b, cc);
}

struct SceneData {
  std::vector<CapsuleD> capsules;
};

// Per-ray context: Embree hands back the pointer it was given, so RTCIntersectContext
// comes first. The nearest exact hit so far is kept here (user geometry reports into it).
struct HitContext {
  RTCIntersectContext embree;
  Eigen::Vector3d origin;
  Eigen::Vector3d direction;
  double best = kInf;
};

void capsuleBounds(const RTCBoundsFunctionArguments* args) {
  const auto* data = static_cast<const SceneData*>(args->geometryUserPtr);
  const CapsuleD& c = data->capsules[args->primID];
  const Eigen::Vector3d lo = c.a.cwiseMin(c.b).array() - c.radius;
  const Eigen::Vector3d hi = c.a.cwiseMax(c.b).array() + c.radius;
  // Widened so that Embree's float traversal never culls what the exact test accepts.
  const auto widen = [](double v, double sign) {
    return static_cast<float>(v + sign * 1e-5 * (1.0 + std::fabs(v)));
  };
  RTCBounds* b = args->bounds_o;
  b->lower_x = widen(lo.x(), -1);
  b->lower_y = widen(lo.y(), -1);
  b->lower_z = widen(lo.z(), -1);
  b->upper_x = widen(hi.x(), 1);
  b->upper_y = widen(hi.y(), 1);
  b->upper_z = widen(hi.z(), 1);
}

void capsuleIntersect(const RTCIntersectFunctionNArguments* args) {
  if (args->valid[0] == 0) return;
  const auto* data = static_cast<const SceneData*>(args->geometryUserPtr);
  auto* ctx = reinterpret_cast<HitContext*>(args->context);
  const double t = rayCapsuleHit(ctx->origin, ctx->direction, data->capsules[args->primID]);
  if (t < ctx->best) ctx->best = t;
  // Never report to Embree: the ray's far end stays where the caller set it, and every
  // capsule whose box the ray meets is tested (a handful per robot).
}

void throwIfDeviceError(RTCDevice device, const char* what) {
  const RTCError code = rtcGetDeviceError(device);
  if (code != RTC_ERROR_NONE) {
    throw makeError("CapsuleScene: Embree error ", static_cast<int>(code), " in ", what);
  }
}

}  // namespace

double rayCapsuleHit(const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                     const CapsuleD& cap) noexcept {
  const Eigen::Vector3d ab = cap.b - cap.a;
  const double r = cap.radius;
  const double len2 = ab.squaredNorm();
  if (len2 <= 0.0) return raySphereHit(o, d, cap.a, r);
  // Inside test: distance from o to the segment.
  const double t_in = std::clamp((o - cap.a).dot(ab) / len2, 0.0, 1.0);
  if ((o - (cap.a + t_in * ab)).squaredNorm() <= r * r) return 0.0;
  // Infinite cylinder around the axis: |(o + t d − a) × ab|² = r²·|ab|², in projected form.
  const Eigen::Vector3d ao = o - cap.a;
  const double dd = d.dot(ab), od = ao.dot(ab);
  const double a = len2 * d.squaredNorm() - dd * dd;
  const double b = len2 * ao.dot(d) - od * dd;
  const double c = len2 * ao.squaredNorm() - od * od - r * r * len2;
  double best = kInf;
  if (a > 1e-300) {
    const double disc = b * b - a * c;
    if (disc >= 0.0) {
      const double t = (-b - std::sqrt(disc)) / a;  // entering the cylinder (o is outside it
      if (t >= 0.0) {                               // or beyond the caps' ends)
        const double s = od + t * dd;               // axial coordinate × |ab|²
        if (s >= 0.0 && s <= len2) best = t;
      }
    }
  }
  // The hemispherical caps.
  best = std::min(best, raySphereHit(o, d, cap.a, r));
  best = std::min(best, raySphereHit(o, d, cap.b, r));
  return best;
}

struct CapsuleScene::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  SceneData data;
  Eigen::AlignedBox3d bounds;
  ~Impl() {
    if (scene != nullptr) rtcReleaseScene(scene);
    if (device != nullptr) rtcReleaseDevice(device);
  }
};

CapsuleScene::CapsuleScene() : impl_(std::make_unique<Impl>()) {
  impl_->device = rtcNewDevice(nullptr);
  if (impl_->device == nullptr) {
    throw makeError("CapsuleScene: rtcNewDevice failed, Embree error ",
                    static_cast<int>(rtcGetDeviceError(nullptr)));
  }
}

CapsuleScene::~CapsuleScene() = default;

std::size_t CapsuleScene::size() const noexcept { return impl_->data.capsules.size(); }

void CapsuleScene::build(const std::vector<Capsule>& capsules) {
  for (std::size_t i = 0; i < capsules.size(); ++i) {
    const Capsule& c = capsules[i];
    if (!c.a.allFinite() || !c.b.allFinite() || !(c.radius >= 0.0f) || !std::isfinite(c.radius)) {
      throw makeError("CapsuleScene::build: capsule ", i, " is invalid (a = ", c.a.transpose(),
                      ", b = ", c.b.transpose(), ", radius = ", c.radius, ")");
    }
  }
  if (impl_->scene != nullptr) {
    rtcReleaseScene(impl_->scene);
    impl_->scene = nullptr;
  }
  impl_->data.capsules.clear();
  impl_->bounds.setEmpty();
  for (const Capsule& c : capsules) {
    impl_->data.capsules.push_back(c.cast<double>());
    const CapsuleD& d = impl_->data.capsules.back();
    impl_->bounds.extend(Eigen::Vector3d(d.a.cwiseMin(d.b).array() - d.radius));
    impl_->bounds.extend(Eigen::Vector3d(d.a.cwiseMax(d.b).array() + d.radius));
  }
  if (capsules.empty()) return;
  RTCScene scene = rtcNewScene(impl_->device);
  RTCGeometry g = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_USER);
  rtcSetGeometryUserPrimitiveCount(g, static_cast<unsigned>(capsules.size()));
  rtcSetGeometryUserData(g, &impl_->data);
  rtcSetGeometryBoundsFunction(g, capsuleBounds, nullptr);
  rtcSetGeometryIntersectFunction(g, capsuleIntersect);
  rtcCommitGeometry(g);
  rtcAttachGeometry(scene, g);
  rtcReleaseGeometry(g);
  rtcCommitScene(scene);
  impl_->scene = scene;
  throwIfDeviceError(impl_->device, "build");
}

double CapsuleScene::firstHit(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                              double t_max) const noexcept {
  if (impl_->scene == nullptr || !origin.allFinite() || !direction.allFinite()) return kInf;
  HitContext ctx;
  rtcInitIntersectContext(&ctx.embree);
  ctx.origin = origin;
  ctx.direction = direction;
  RTCRayHit rh;
  rh.ray.org_x = static_cast<float>(origin.x());
  rh.ray.org_y = static_cast<float>(origin.y());
  rh.ray.org_z = static_cast<float>(origin.z());
  rh.ray.dir_x = static_cast<float>(direction.x());
  rh.ray.dir_y = static_cast<float>(direction.y());
  rh.ray.dir_z = static_cast<float>(direction.z());
  rh.ray.tnear = 0.0f;
  // A little beyond t_max in float, so that Embree keeps every capsule the exact test may hit.
  rh.ray.tfar = std::isfinite(t_max) ? static_cast<float>(t_max * (1.0 + 1e-5) + 1e-6)
                                     : std::numeric_limits<float>::infinity();
  rh.ray.mask = ~0u;
  rh.ray.flags = 0;
  rh.ray.time = 0.0f;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(impl_->scene, &ctx.embree, &rh);
  return ctx.best <= t_max ? ctx.best : kInf;
}

double CapsuleScene::firstHitReference(const Eigen::Vector3d& origin,
                                       const Eigen::Vector3d& direction,
                                       double t_max) const noexcept {
  double best = kInf;
  for (const CapsuleD& c : impl_->data.capsules) {
    best = std::min(best, rayCapsuleHit(origin, direction, c));
  }
  return best <= t_max ? best : kInf;
}

std::size_t CapsuleScene::maskHitPoints(const PointsSoA& points_cam,
                                        const Eigen::Isometry3d& T_base_cam, double tolerance_m,
                                        std::vector<std::uint8_t>& mask) const {
  const std::size_t n = points_cam.size();
  mask.assign(n, 0);
  if (impl_->scene == nullptr || n == 0) return 0;
  const Eigen::Vector3d origin = T_base_cam.translation();
  const Eigen::AlignedBox3d box = impl_->bounds;
  std::atomic<std::size_t> marked{0};
  tbb::parallel_for(
      tbb::blocked_range<std::size_t>(0, n, 4096), [&](const tbb::blocked_range<std::size_t>& r) {
        std::size_t here = 0;
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
          const Eigen::Vector3d p_cam(points_cam.x[i], points_cam.y[i], points_cam.z[i]);
          if (!p_cam.allFinite()) continue;
          const Eigen::Vector3d dir = T_base_cam.linear() * p_cam;
          const double len = dir.norm();
          if (!(len > 0.0)) continue;
          // Reach of the ray: the point plus the tolerance, in units of dir.
          const double t_max = 1.0 + tolerance_m / len;
          // Cheap cull against the robot's bounding box (slab test).
          double t0 = 0.0, t1 = t_max;
          bool miss = false;
          for (int a = 0; a < 3 && !miss; ++a) {
            if (dir[a] == 0.0) {
              miss = origin[a] < box.min()[a] || origin[a] > box.max()[a];
              continue;
            }
            double ta = (box.min()[a] - origin[a]) / dir[a];
            double tb = (box.max()[a] - origin[a]) / dir[a];
            if (ta > tb) std::swap(ta, tb);
            t0 = std::max(t0, ta);
            t1 = std::min(t1, tb);
            miss = t0 > t1;
          }
          if (miss) continue;
          if (firstHit(origin, dir, t_max) <= t_max) {
            mask[i] = 1;
            ++here;
          }
        }
        marked += here;
      });
  return marked.load();
}

}  // namespace dangermap::kernels
