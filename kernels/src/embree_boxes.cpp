#include "dangermap/kernels/embree_boxes.hpp"

#include <embree3/rtcore.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <atomic>
#include <cmath>
#include <limits>
#include <memory>
#include <utility>

#include "dangermap/error.hpp"

// Design, from measurements on the target machine (2 cores, Embree 3.13.5 with AVX-512,
// clustered voxel boxes at 5 cm; segments from one camera or between random points):
//  - One user geometry of boxes with our own slab test beats 6 quads or 12 triangles per
//    box with an occlusion filter: the build is 4-6x faster (1e4 boxes: 2.8 ms against 10 ms
//    for quads and 17 ms for triangles) and each query 1.5-2x faster (1e4 boxes, 100k
//    camera segments: 150 ns against 300 ns per segment), and a segment lying inside one
//    box, which crosses no face, is found without a special case.
//  - rtcOccluded1 per segment beats rtcIntersect1 by ~10 % and rtcOccluded8/16 packets by
//    2-3x (multi-hit rays never terminate, so packets only add lane bookkeeping).
//  - RTC_BUILD_QUALITY_MEDIUM over LOW: LOW builds ~30 % faster (1e4 boxes: 1.9 against
//    2.8 ms) but queries are 25-35 % slower, so MEDIUM has the lower build + query total from
//    about 10k segments per build, and loses by under 0.5 ms below that.

namespace dangermap::kernels {
namespace {

// Box i occupies [lower[3i..3i+2], upper[3i..3i+2]] in float, the precision Embree uses.
struct BoxArrays {
  std::vector<float> lower;
  std::vector<float> upper;
};

// Per-ray state handed to the box callback. Embree passes back the context pointer it was
// given, so the RTCIntersectContext must be the first member of this standard-layout struct.
struct SegmentContext {
  RTCIntersectContext embree;
  std::atomic<std::uint8_t>* marks = nullptr;
  float origin[3] = {0.0f, 0.0f, 0.0f};
  float inv_direction[3] = {0.0f, 0.0f, 0.0f};
  bool parallel[3] = {false, false, false};  // direction component is 0
};

void boxBounds(const RTCBoundsFunctionArguments* args) {
  const auto* boxes = static_cast<const BoxArrays*>(args->geometryUserPtr);
  const float* lo = &boxes->lower[3 * std::size_t{args->primID}];
  const float* hi = &boxes->upper[3 * std::size_t{args->primID}];
  // Widened by ~2 µm at 1 m (~17 float ulps) so that Embree's float node tests, whose
  // rounding is relative to the ray origin, never cull a box the exact test below accepts;
  // the callback alone decides.
  const auto widen = [](float v, float sign) { return v + sign * 1e-6f * (1.0f + std::fabs(v)); };
  RTCBounds* b = args->bounds_o;
  b->lower_x = widen(lo[0], -1.0f);
  b->lower_y = widen(lo[1], -1.0f);
  b->lower_z = widen(lo[2], -1.0f);
  b->upper_x = widen(hi[0], 1.0f);
  b->upper_y = widen(hi[1], 1.0f);
  b->upper_z = widen(hi[2], 1.0f);
}

// Slab test of the closed box against the open parameter interval (0, 1) of the segment.
inline bool segmentCrossesBox(const SegmentContext& s, const float* lo, const float* hi) {
  float t_enter = -std::numeric_limits<float>::infinity();
  float t_exit = std::numeric_limits<float>::infinity();
  for (int i = 0; i < 3; ++i) {
    if (s.parallel[i]) {
      if (s.origin[i] < lo[i] || s.origin[i] > hi[i]) return false;
      continue;
    }
    float t0 = (lo[i] - s.origin[i]) * s.inv_direction[i];
    float t1 = (hi[i] - s.origin[i]) * s.inv_direction[i];
    if (t0 > t1) std::swap(t0, t1);
    t_enter = t0 > t_enter ? t0 : t_enter;
    t_exit = t1 < t_exit ? t1 : t_exit;
  }
  return t_enter <= t_exit && t_exit > 0.0f && t_enter < 1.0f;
}

inline void markIfCrossed(const void* user, unsigned prim, RTCIntersectContext* context) {
  const auto* boxes = static_cast<const BoxArrays*>(user);
  const auto* s = reinterpret_cast<const SegmentContext*>(context);
  const std::size_t i = prim;
  if (segmentCrossesBox(*s, &boxes->lower[3 * i], &boxes->upper[3 * i])) {
    // Load first so that boxes crossed by many segments do not bounce their cache line.
    std::atomic<std::uint8_t>& mark = s->marks[i];
    if (mark.load(std::memory_order_relaxed) == 0) mark.store(1, std::memory_order_relaxed);
  }
}

// Never reports a hit, so Embree keeps the full segment and visits every box along it.
// Only rtcOccluded1 is issued (N = 1); the ray itself is read from the context.
void boxOccluded(const RTCOccludedFunctionNArguments* args) {
  if (args->valid[0] != 0) markIfCrossed(args->geometryUserPtr, args->primID, args->context);
}

void boxIntersect(const RTCIntersectFunctionNArguments* args) {
  if (args->valid[0] != 0) markIfCrossed(args->geometryUserPtr, args->primID, args->context);
}

void throwIfDeviceError(RTCDevice device, const char* what) {
  const RTCError code = rtcGetDeviceError(device);
  if (code != RTC_ERROR_NONE) {
    throw makeError("VoxelBoxScene: Embree error ", static_cast<int>(code), " in ", what);
  }
}

}  // namespace

struct VoxelBoxScene::Impl {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  BoxArrays boxes;

  ~Impl() {
    if (scene != nullptr) rtcReleaseScene(scene);
    if (device != nullptr) rtcReleaseDevice(device);
  }
};

VoxelBoxScene::VoxelBoxScene() : impl_(std::make_unique<Impl>()) {
  impl_->device = rtcNewDevice(nullptr);
  if (impl_->device == nullptr) {
    throw makeError("VoxelBoxScene: rtcNewDevice failed, Embree error ",
                    static_cast<int>(rtcGetDeviceError(nullptr)));
  }
}

VoxelBoxScene::~VoxelBoxScene() = default;

void VoxelBoxScene::build(const std::vector<VoxelKey>& keys, double resolution) {
  if (!(resolution > 0.0) || !std::isfinite(resolution)) {
    throw makeError("VoxelBoxScene::build: resolution must be positive and finite, got ",
                    resolution);
  }
  if (keys.size() > std::numeric_limits<unsigned>::max()) {
    throw makeError("VoxelBoxScene::build: ", keys.size(), " boxes exceed Embree's limit");
  }
  if (impl_->scene != nullptr) {
    rtcReleaseScene(impl_->scene);
    impl_->scene = nullptr;
  }
  BoxArrays& boxes = impl_->boxes;
  boxes.lower.resize(3 * keys.size());
  boxes.upper.resize(3 * keys.size());
  for (std::size_t i = 0; i < keys.size(); ++i) {
    const std::int32_t k[3] = {keys[i].x, keys[i].y, keys[i].z};
    for (int a = 0; a < 3; ++a) {
      // Neighbours share the float value of their common face.
      boxes.lower[3 * i + a] = static_cast<float>(k[a] * resolution);
      boxes.upper[3 * i + a] = static_cast<float>((std::int64_t{k[a]} + 1) * resolution);
    }
  }
  if (keys.empty()) return;

  RTCDevice device = impl_->device;
  RTCScene scene = rtcNewScene(device);
  rtcSetSceneBuildQuality(scene, RTC_BUILD_QUALITY_MEDIUM);
  RTCGeometry geometry = rtcNewGeometry(device, RTC_GEOMETRY_TYPE_USER);
  rtcSetGeometryUserPrimitiveCount(geometry, static_cast<unsigned>(keys.size()));
  rtcSetGeometryUserData(geometry, &boxes);
  rtcSetGeometryBoundsFunction(geometry, boxBounds, nullptr);
  rtcSetGeometryIntersectFunction(geometry, boxIntersect);
  rtcSetGeometryOccludedFunction(geometry, boxOccluded);
  rtcCommitGeometry(geometry);
  rtcAttachGeometry(scene, geometry);
  rtcReleaseGeometry(geometry);
  rtcCommitScene(scene);
  impl_->scene = scene;
  throwIfDeviceError(device, "build");
}

std::size_t VoxelBoxScene::size() const noexcept { return impl_->boxes.lower.size() / 3; }

void VoxelBoxScene::markCrossed(const std::vector<Segment>& segments,
                                std::vector<std::uint8_t>& crossed) const {
  const std::size_t n_boxes = size();
  crossed.resize(n_boxes, 0);
  if (n_boxes == 0 || segments.empty()) return;

  // Marks go to a private atomic array and are merged at the end, so concurrent segments may
  // mark the same box (TSan-clean) and `crossed` is left untouched if a segment is rejected.
  const std::unique_ptr<std::atomic<std::uint8_t>[]> marks(
      new std::atomic<std::uint8_t>[n_boxes]());
  std::atomic<std::size_t> first_bad{segments.size()};
  RTCScene scene = impl_->scene;

  // Chunks of 256 segments (~40 µs each) keep TBB's overhead small and still balance.
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, segments.size(), 256),
                    [&](const tbb::blocked_range<std::size_t>& range) {
                      SegmentContext context;
                      rtcInitIntersectContext(&context.embree);
                      context.marks = marks.get();
                      for (std::size_t i = range.begin(); i != range.end(); ++i) {
                        const Segment& segment = segments[i];
                        if (!segment.origin.allFinite() || !segment.end.allFinite()) {
                          std::size_t seen = first_bad.load(std::memory_order_relaxed);
                          while (i < seen && !first_bad.compare_exchange_weak(seen, i)) continue;
                          continue;
                        }
                        const Eigen::Vector3f direction = segment.end - segment.origin;
                        // A zero-length segment has an empty open interval: it crosses nothing.
                        if ((direction.array() == 0.0f).all()) continue;
                        RTCRay ray;
                        ray.org_x = segment.origin.x();
                        ray.org_y = segment.origin.y();
                        ray.org_z = segment.origin.z();
                        ray.tnear = 0.0f;
                        ray.dir_x = direction.x();
                        ray.dir_y = direction.y();
                        ray.dir_z = direction.z();
                        ray.time = 0.0f;
                        ray.tfar = 1.0f;
                        ray.mask = ~0u;
                        ray.id = 0;
                        ray.flags = 0;
                        for (int a = 0; a < 3; ++a) {
                          context.origin[a] = segment.origin[a];
                          context.parallel[a] = direction[a] == 0.0f;
                          context.inv_direction[a] =
                              context.parallel[a] ? 0.0f : 1.0f / direction[a];
                        }
                        rtcOccluded1(scene, &context.embree, &ray);
                      }
                    });

  const std::size_t bad = first_bad.load();
  if (bad < segments.size()) {
    const Segment& s = segments[bad];
    throw makeError("VoxelBoxScene::markCrossed: segment ", bad, " is not finite: (", s.origin.x(),
                    ", ", s.origin.y(), ", ", s.origin.z(), ") -> (", s.end.x(), ", ", s.end.y(),
                    ", ", s.end.z(), ")");
  }
  for (std::size_t i = 0; i < n_boxes; ++i) {
    if (marks[i].load(std::memory_order_relaxed) != 0) crossed[i] = 1;
  }
}

}  // namespace dangermap::kernels
