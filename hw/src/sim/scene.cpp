#include "dangermap/hw/sim/scene.hpp"

#include <atomic>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

#include "dangermap/error.hpp"
#include "scene_internal.hpp"

namespace dangermap::hw::sim {
namespace {

using detail::kInf;
using detail::SceneImpl;
using detail::SolidGeometry;
using detail::SolidRecord;

void recordDeviceError(void* user, RTCError code, const char* message) {
  auto* impl = static_cast<SceneImpl*>(user);
  impl->device_error = "Embree error " + std::to_string(static_cast<int>(code)) + ": " +
                       (message != nullptr ? message : "");
}

void solidBoundsCallback(const RTCBoundsFunctionArguments* args) {
  const auto& solid = *static_cast<const SolidGeometry*>(args->geometryUserPtr);
  const Eigen::AlignedBox3d box = detail::solidBounds(solid);
  // Pad so the float bounds stay conservative after rounding.
  const Eigen::Vector3d pad =
      (box.min().cwiseAbs().cwiseMax(box.max().cwiseAbs()) * 1e-6).array() + 1e-6;
  const Eigen::Vector3d lo = box.min() - pad;
  const Eigen::Vector3d hi = box.max() + pad;
  args->bounds_o->lower_x = static_cast<float>(lo.x());
  args->bounds_o->lower_y = static_cast<float>(lo.y());
  args->bounds_o->lower_z = static_cast<float>(lo.z());
  args->bounds_o->upper_x = static_cast<float>(hi.x());
  args->bounds_o->upper_y = static_cast<float>(hi.y());
  args->bounds_o->upper_z = static_cast<float>(hi.z());
}

/// Rounds a double ray parameter up to a float, so that Embree's float culling never
/// drops a solid whose exact hit lies between the float and the exact value.
float roundUpToFloat(double t) {
  const float f = static_cast<float>(t);
  // One float ulp up (t > 0 here, and ±inf are never rounded).
  return static_cast<double>(f) < t ? f * (1.0f + 0x1.0p-23f) : f;
}

/// The intersect callback's lane loop for one kind of solid (the dispatch is hoisted out
/// of the loop).
template <SolidKind K>
void intersectLanesScalar(const RTCIntersectFunctionNArguments* args, const SolidGeometry& solid,
                          const detail::ExactRayContext& exact, const Eigen::Vector3d& ol) {
  const unsigned n = args->N;
  RTCRayN* ray = RTCRayHitN_RayN(args->rayhit, n);
  RTCHitN* hit = RTCRayHitN_HitN(args->rayhit, n);
  for (unsigned i = 0; i < n; ++i) {
    if (args->valid[i] != -1) continue;
    const unsigned id = RTCRayN_id(ray, n, i);
    const Eigen::Vector3d d(exact.dir_x[id], exact.dir_y[id], exact.dir_z[id]);
    const double t_best = exact.t_exact[id];
    // The same arithmetic as Scene::intersectReference, so results agree to the bit.
    const double t = detail::intersectLocal<K>(solid, ol, detail::directionToSolidFrame(solid, d),
                                               RTCRayN_tnear(ray, n, i), t_best);
    if (!(t < t_best)) continue;
    exact.t_exact[id] = t;
    RTCRayN_tfar(ray, n, i) = roundUpToFloat(t);
    RTCHitN_primID(hit, n, i) = args->primID;
    RTCHitN_geomID(hit, n, i) = args->geomID;
    RTCHitN_instID(hit, n, i, 0) = args->context->instID[0];
  }
}

/// Planes cover most pixels: their full 16-lane packets take a branch-free lane loop the
/// compiler vectorises, with the same arithmetic as the scalar path.
void intersectPlanePacket16(const RTCIntersectFunctionNArguments* args, const SolidGeometry& solid,
                            const detail::ExactRayContext& exact, const Eigen::Vector3d& ol) {
  constexpr unsigned kN = 16;
  RTCRayN* ray = RTCRayHitN_RayN(args->rayhit, kN);
  alignas(64) double dx[kN], dy[kN], dz[kN], t_near[kN], t_best[kN], t[kN];
  for (unsigned i = 0; i < kN; ++i) {
    const bool active = args->valid[i] == -1;
    const unsigned id = active ? RTCRayN_id(ray, kN, i) : 0;  // inactive ids may be junk
    dx[i] = exact.dir_x[id];
    dy[i] = exact.dir_y[id];
    dz[i] = exact.dir_z[id];
    t_best[i] = active ? exact.t_exact[id] : -kInf;
    t_near[i] = RTCRayN_tnear(ray, kN, i);
  }
  const Eigen::Matrix3d& R = solid.R_base_solid;
  const double hx = solid.shape.x();
  const double hy = solid.shape.y();
  for (unsigned i = 0; i < kN; ++i) {
    double lx, ly, lz;
    detail::rotateToSolid(R, dx[i], dy[i], dz[i], lx, ly, lz);
    t[i] = detail::intersectPlaneLocal(hx, hy, ol.x(), ol.y(), ol.z(), lx, ly, lz, t_near[i],
                                       t_best[i]);
  }
  RTCHitN* hit = RTCRayHitN_HitN(args->rayhit, kN);
  for (unsigned i = 0; i < kN; ++i) {
    if (!(t[i] < t_best[i])) continue;
    exact.t_exact[RTCRayN_id(ray, kN, i)] = t[i];
    RTCRayN_tfar(ray, kN, i) = roundUpToFloat(t[i]);
    RTCHitN_primID(hit, kN, i) = args->primID;
    RTCHitN_geomID(hit, kN, i) = args->geomID;
    RTCHitN_instID(hit, kN, i, 0) = args->context->instID[0];
  }
}

void solidIntersectCallback(const RTCIntersectFunctionNArguments* args) {
  const auto& solid = *static_cast<const SolidGeometry*>(args->geometryUserPtr);
  const auto& exact = *reinterpret_cast<const detail::ExactRayContext*>(args->context);
  const Eigen::Vector3d ol = exact.origin_local != nullptr
                                 ? exact.origin_local[args->geomID]
                                 : detail::toSolidFrame(solid, exact.origin_base);
  switch (solid.kind) {
    case SolidKind::kPlane:
      if (args->N == 16) {
        intersectPlanePacket16(args, solid, exact, ol);
      } else {
        intersectLanesScalar<SolidKind::kPlane>(args, solid, exact, ol);
      }
      break;
    case SolidKind::kBox:
      intersectLanesScalar<SolidKind::kBox>(args, solid, exact, ol);
      break;
    case SolidKind::kSphere:
      intersectLanesScalar<SolidKind::kSphere>(args, solid, exact, ol);
      break;
    case SolidKind::kCapsule:
      intersectLanesScalar<SolidKind::kCapsule>(args, solid, exact, ol);
      break;
  }
}

void solidOccludedCallback(const RTCOccludedFunctionNArguments* args) {
  const auto& solid = *static_cast<const SolidGeometry*>(args->geometryUserPtr);
  const auto& exact = *reinterpret_cast<const detail::ExactRayContext*>(args->context);
  const unsigned n = args->N;
  RTCRayN* ray = args->ray;
  for (unsigned i = 0; i < n; ++i) {
    if (args->valid[i] != -1) continue;
    const unsigned id = RTCRayN_id(ray, n, i);
    const Eigen::Vector3d d(exact.dir_x[id], exact.dir_y[id], exact.dir_z[id]);
    const double t = detail::intersectSolid(solid, exact.origin_base, d, RTCRayN_tnear(ray, n, i),
                                            exact.t_exact[id]);
    if (t < kInf) RTCRayN_tfar(ray, n, i) = -std::numeric_limits<float>::infinity();
  }
}

void checkRigid(const Eigen::Isometry3d& T, const char* what) {
  const Eigen::Matrix3d R = T.linear();
  const bool finite = T.matrix().allFinite();
  const double orthonormality = (R.transpose() * R - Eigen::Matrix3d::Identity()).norm();
  if (!finite || orthonormality > 1e-6 || R.determinant() <= 0.0) {
    throw makeError(what, ": pose is not a finite rigid transform (|R^T R - I| = ", orthonormality,
                    ", det R = ", R.determinant(), ")");
  }
}

void checkPositive(double value, const char* what) {
  if (!(value > 0.0) || !std::isfinite(value)) {
    throw makeError("Scene: ", what, " must be positive and finite, got ", value);
  }
}

void applyPose(SolidGeometry& g, const Eigen::Isometry3d& T) {
  // Spheres ignore rotation: their frame is the base frame shifted to the centre.
  g.R_base_solid = T.linear();
  if (g.kind == SolidKind::kSphere) g.R_base_solid.setIdentity();
  g.p_base_solid = T.translation();
}

}  // namespace

Eigen::Isometry3d segmentPose(const Eigen::Vector3d& a_base, const Eigen::Vector3d& b_base) {
  const Eigen::Vector3d axis = b_base - a_base;
  if (!a_base.allFinite() || !b_base.allFinite() || !(axis.norm() > 0.0)) {
    throw makeError("segmentPose: endpoints must be finite and distinct, got (", a_base.transpose(),
                    ") and (", b_base.transpose(), ")");
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond::FromTwoVectors(Eigen::Vector3d::UnitZ(), axis)
                   .normalized()
                   .toRotationMatrix();
  T.translation() = 0.5 * (a_base + b_base);
  return T;
}

Scene::Scene() : impl_(std::make_unique<SceneImpl>()) {
  static std::atomic<std::uint64_t> next_serial{1};
  impl_->scene_serial = next_serial.fetch_add(1, std::memory_order_relaxed);
  impl_->device = rtcNewDevice(nullptr);
  if (impl_->device == nullptr) {
    throw makeError("Scene: rtcNewDevice failed (Embree error ",
                    static_cast<int>(rtcGetDeviceError(nullptr)), ")");
  }
  rtcSetDeviceErrorFunction(impl_->device, recordDeviceError, impl_.get());
  impl_->scene = rtcNewScene(impl_->device);
  rtcSetSceneBuildQuality(impl_->scene, RTC_BUILD_QUALITY_MEDIUM);
  rtcCommitScene(impl_->scene);
  if (!impl_->device_error.empty()) throw makeError("Scene: ", impl_->device_error);
}

Scene::~Scene() = default;

Scene::Scene(Scene&& other) noexcept = default;
Scene& Scene::operator=(Scene&& other) noexcept = default;

SolidId Scene::addSolid(SolidKind kind, const Eigen::Vector3d& shape,
                        const Eigen::Isometry3d& T_base_solid) {
  SolidRecord& record = impl_->solids.emplace_back();
  record.committed.kind = kind;
  record.committed.shape = shape;
  record.pending_pose = T_base_solid;
  record.dirty = true;
  impl_->pending = true;
  return static_cast<SolidId>(impl_->solids.size() - 1);
}

SolidId Scene::addBox(const Eigen::Vector3d& size_m, const Eigen::Isometry3d& T_base_solid) {
  for (int i = 0; i < 3; ++i) checkPositive(size_m[i], "box size");
  checkRigid(T_base_solid, "Scene::addBox");
  return addSolid(SolidKind::kBox, 0.5 * size_m, T_base_solid);
}

SolidId Scene::addAxisAlignedBox(const Eigen::Vector3d& min_base, const Eigen::Vector3d& max_base) {
  if (!min_base.allFinite() || !max_base.allFinite() ||
      !(min_base.array() < max_base.array()).all()) {
    throw makeError("Scene::addAxisAlignedBox: need min < max on every axis, got min (",
                    min_base.transpose(), ") max (", max_base.transpose(), ")");
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = 0.5 * (min_base + max_base);
  return addSolid(SolidKind::kBox, 0.5 * (max_base - min_base), T);
}

SolidId Scene::addSphere(double radius_m, const Eigen::Vector3d& centre_base) {
  checkPositive(radius_m, "sphere radius");
  if (!centre_base.allFinite()) {
    throw makeError("Scene::addSphere: centre not finite (", centre_base.transpose(), ")");
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = centre_base;
  return addSolid(SolidKind::kSphere, Eigen::Vector3d(radius_m, 0.0, 0.0), T);
}

SolidId Scene::addCapsule(double radius_m, double length_m, const Eigen::Isometry3d& T_base_solid) {
  checkPositive(radius_m, "capsule radius");
  if (!(length_m >= 0.0) || !std::isfinite(length_m)) {
    throw makeError("Scene::addCapsule: length must be >= 0 and finite, got ", length_m);
  }
  checkRigid(T_base_solid, "Scene::addCapsule");
  return addSolid(SolidKind::kCapsule, Eigen::Vector3d(radius_m, 0.5 * length_m, 0.0),
                  T_base_solid);
}

SolidId Scene::addPlane(double size_x_m, double size_y_m, const Eigen::Isometry3d& T_base_solid) {
  checkPositive(size_x_m, "plane size x");
  checkPositive(size_y_m, "plane size y");
  checkRigid(T_base_solid, "Scene::addPlane");
  return addSolid(SolidKind::kPlane, Eigen::Vector3d(0.5 * size_x_m, 0.5 * size_y_m, 0.0),
                  T_base_solid);
}

void Scene::setPose(SolidId id, const Eigen::Isometry3d& T_base_solid) {
  if (id >= impl_->solids.size()) {
    throw makeError("Scene::setPose: unknown solid id ", id, " (scene has ", impl_->solids.size(),
                    " solids)");
  }
  checkRigid(T_base_solid, "Scene::setPose");
  SolidRecord& record = impl_->solids[id];
  record.pending_pose = T_base_solid;
  record.dirty = true;
  impl_->pending = true;
}

Eigen::Isometry3d Scene::pose(SolidId id) const {
  if (id >= impl_->solids.size()) {
    throw makeError("Scene::pose: unknown solid id ", id, " (scene has ", impl_->solids.size(),
                    " solids)");
  }
  return impl_->solids[id].pending_pose;
}

SolidKind Scene::kind(SolidId id) const {
  if (id >= impl_->solids.size()) {
    throw makeError("Scene::kind: unknown solid id ", id, " (scene has ", impl_->solids.size(),
                    " solids)");
  }
  return impl_->solids[id].committed.kind;
}

std::size_t Scene::size() const noexcept { return impl_->solids.size(); }

bool Scene::hasPendingChanges() const noexcept { return impl_->pending; }

void Scene::commit() {
  if (!impl_->pending) return;
  for (std::size_t id = 0; id < impl_->solids.size(); ++id) {
    SolidRecord& record = impl_->solids[id];
    if (!record.dirty) continue;
    // A solid committed before and posed again is dynamic from now on; a new solid is
    // static until it moves. Either way the static set changes.
    if (!record.attached) {
      ++impl_->static_version;
    } else if (!record.moving) {
      record.moving = true;
      ++impl_->static_version;
    }
    applyPose(record.committed, record.pending_pose);
    if (record.geometry == nullptr) {
      RTCGeometry g = rtcNewGeometry(impl_->device, RTC_GEOMETRY_TYPE_USER);
      if (g == nullptr)
        throw makeError("Scene::commit: rtcNewGeometry failed: ", impl_->device_error);
      rtcSetGeometryUserPrimitiveCount(g, 1);
      rtcSetGeometryUserData(g, &record.committed);
      rtcSetGeometryBoundsFunction(g, solidBoundsCallback, nullptr);
      rtcSetGeometryIntersectFunction(g, solidIntersectCallback);
      rtcSetGeometryOccludedFunction(g, solidOccludedCallback);
      record.geometry = g;
    }
    rtcCommitGeometry(record.geometry);
    if (!record.attached) {
      rtcAttachGeometryByID(impl_->scene, record.geometry, static_cast<unsigned>(id));
      record.attached = true;
    }
    record.dirty = false;
  }
  rtcCommitScene(impl_->scene);
  impl_->committed_count = impl_->solids.size();
  impl_->pending = false;
  if (!impl_->device_error.empty()) {
    const std::string message = impl_->device_error;
    impl_->device_error.clear();
    throw makeError("Scene::commit: ", message);
  }
}

RayHit Scene::intersect(const Eigen::Vector3d& origin_base, const Eigen::Vector3d& direction_base,
                        double t_max) const noexcept {
  RayHit result;
  double t_exact = t_max;
  detail::ExactRayContext exact;
  rtcInitIntersectContext(&exact.context);
  exact.origin_base = origin_base;
  exact.dir_x = &direction_base.x();
  exact.dir_y = &direction_base.y();
  exact.dir_z = &direction_base.z();
  exact.t_exact = &t_exact;
  RTCRayHit rh;
  rh.ray.org_x = static_cast<float>(origin_base.x());
  rh.ray.org_y = static_cast<float>(origin_base.y());
  rh.ray.org_z = static_cast<float>(origin_base.z());
  rh.ray.dir_x = static_cast<float>(direction_base.x());
  rh.ray.dir_y = static_cast<float>(direction_base.y());
  rh.ray.dir_z = static_cast<float>(direction_base.z());
  rh.ray.tnear = 0.0f;
  rh.ray.tfar = roundUpToFloat(t_max);
  rh.ray.mask = 0xFFFFFFFFu;
  rh.ray.time = 0.0f;
  rh.ray.flags = 0;
  rh.ray.id = 0;
  rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
  rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
  rtcIntersect1(impl_->scene, &exact.context, &rh);
  if (rh.hit.geomID == RTC_INVALID_GEOMETRY_ID) return result;
  result.hit = true;
  result.t = t_exact;
  result.solid = rh.hit.geomID;
  return result;
}

RayHit Scene::intersectReference(const Eigen::Vector3d& origin_base,
                                 const Eigen::Vector3d& direction_base,
                                 double t_max) const noexcept {
  RayHit result;
  for (std::size_t id = 0; id < impl_->committed_count; ++id) {
    const double t = detail::intersectSolid(impl_->solids[id].committed, origin_base,
                                            direction_base, 0.0, std::min(t_max, result.t));
    if (t < result.t) {
      result.hit = true;
      result.t = t;
      result.solid = static_cast<SolidId>(id);
    }
  }
  return result;
}

}  // namespace dangermap::hw::sim
