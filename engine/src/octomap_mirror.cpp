#include "dangermap/engine/octomap_mirror.hpp"

#include <octomap/ColorOcTree.h>
#include <octomap/OcTree.h>

#include <algorithm>
#include <cmath>

#include "dangermap/error.hpp"

namespace dangermap::engine {
namespace {

octomap::OcTreeKey toOctomap(const VoxelKey& k) {
  return octomap::OcTreeKey(static_cast<octomap::key_type>(k.x + kernels::kOctomapKeyOffset),
                            static_cast<octomap::key_type>(k.y + kernels::kOctomapKeyOffset),
                            static_cast<octomap::key_type>(k.z + kernels::kOctomapKeyOffset));
}

bool inOctomapRange(const VoxelKey& k) {
  auto ok = [](std::int32_t v) {
    return v >= -kernels::kOctomapKeyOffset && v < kernels::kOctomapKeyOffset;
  };
  return ok(k.x) && ok(k.y) && ok(k.z);
}

float toLogOdds(float p) {
  p = std::clamp(p, 1e-4f, 1.0f - 1e-4f);
  return octomap::logodds(p);
}

// Removes the leaf at `key` and every inner node left without children. OctoMap 1.9's own
// deleteNode deletes an emptied inner node while its (empty) child array is still allocated,
// which trips an assertion in Debian's build; here an emptied node is first expanded and
// pruned, which releases the array, before its parent deletes it.
void deleteLeaf(octomap::OcTree& tree, const octomap::OcTreeKey& key) {
  constexpr int kDepth = 16;
  octomap::OcTreeNode* path[kDepth + 1];
  unsigned idx[kDepth];
  path[0] = tree.getRoot();
  if (!path[0]) return;
  for (int d = 0; d < kDepth; ++d) {
    idx[d] = octomap::computeChildIdx(key, kDepth - 1 - d);
    if (!tree.nodeChildExists(path[d], idx[d])) return;  // no such leaf
    path[d + 1] = tree.getNodeChild(path[d], idx[d]);
  }
  if (tree.nodeHasChildren(path[kDepth])) return;
  tree.deleteNodeChild(path[kDepth - 1], idx[kDepth - 1]);
  for (int d = kDepth - 1; d >= 1; --d) {
    if (tree.nodeHasChildren(path[d])) return;
    tree.expandNode(path[d]);
    tree.pruneNode(path[d]);
    tree.deleteNodeChild(path[d - 1], idx[d - 1]);
  }
  if (!tree.nodeHasChildren(path[0])) tree.clear();
}

void configureTree(octomap::OcTree& t) {
  // Occupancy here is the danger cost itself: no clamping towards OctoMap's defaults.
  t.setClampingThresMin(1e-4);
  t.setClampingThresMax(1.0 - 1e-4);
  t.setOccupancyThres(0.5);
}

}  // namespace

RiskColour riskColour(float cost) noexcept {
  const float c = std::clamp(cost, 0.0f, 1.0f);
  // Green (0, 200, 0) → orange (255, 165, 0) → red (220, 0, 0).
  if (c < 0.5f) {
    const float t = c / 0.5f;
    return {static_cast<std::uint8_t>(255.0f * t), static_cast<std::uint8_t>(200.0f - 35.0f * t),
            0};
  }
  const float t = (c - 0.5f) / 0.5f;
  return {static_cast<std::uint8_t>(255.0f - 35.0f * t),
          static_cast<std::uint8_t>(165.0f * (1.0f - t)), 0};
}

struct OctomapMirror::Impl {
  DangerMap& map;
  octomap::OcTree danger;
  octomap::OcTree occupied_now;
  Impl(DangerMap& m, double res) : map(m), danger(res), occupied_now(res) {
    configureTree(danger);
    configureTree(occupied_now);
  }
  void push(const VoxelKey& k) {
    if (!inOctomapRange(k)) return;
    const auto ok = toOctomap(k);
    const float c = map.cost(k);
    if (c > 0.0f) {
      danger.setNodeValue(ok, toLogOdds(c), /*lazy_eval=*/true);
    } else {
      deleteLeaf(danger, ok);
    }
    if (map.isOccupiedNow(k)) {
      occupied_now.setNodeValue(ok, occupied_now.getClampingThresMaxLog(), true);
    } else {
      deleteLeaf(occupied_now, ok);
    }
  }
};

OctomapMirror::OctomapMirror(DangerMap& map)
    : impl_(std::make_unique<Impl>(map, map.resolution())) {
  map.setTrackChanges(true);
  map.drainChangedKeys();
  map.forEachCosted([&](const VoxelKey& k, float) { impl_->push(k); });
  for (const auto& k : map.occupiedNowKeys()) impl_->push(k);
  impl_->danger.updateInnerOccupancy();
  impl_->occupied_now.updateInnerOccupancy();
}

OctomapMirror::~OctomapMirror() = default;

std::size_t OctomapMirror::sync() {
  const auto keys = impl_->map.drainChangedKeys();
  for (const auto& k : keys) impl_->push(k);
  // Occupied-now also changes when a camera's frame ages out of the window without a
  // key change; re-check the tree's leaves against the map.
  std::vector<octomap::OcTreeKey> stale;
  for (auto it = impl_->occupied_now.begin_leafs(), end = impl_->occupied_now.end_leafs();
       it != end; ++it) {
    const auto ok = it.getKey();
    const VoxelKey k{static_cast<std::int32_t>(ok[0]) - kernels::kOctomapKeyOffset,
                     static_cast<std::int32_t>(ok[1]) - kernels::kOctomapKeyOffset,
                     static_cast<std::int32_t>(ok[2]) - kernels::kOctomapKeyOffset};
    if (!impl_->map.isOccupiedNow(k)) stale.push_back(ok);
  }
  for (const auto& ok : stale) deleteLeaf(impl_->occupied_now, ok);
  if (!keys.empty() || !stale.empty()) {
    impl_->danger.updateInnerOccupancy();
    impl_->occupied_now.updateInnerOccupancy();
  }
  return keys.size();
}

std::size_t OctomapMirror::dangerLeafCount() const { return impl_->danger.getNumLeafNodes(); }
std::size_t OctomapMirror::occupiedNowLeafCount() const {
  return impl_->occupied_now.getNumLeafNodes();
}
const void* OctomapMirror::dangerTree() const noexcept { return &impl_->danger; }
const void* OctomapMirror::occupiedNowTree() const noexcept { return &impl_->occupied_now; }

void OctomapMirror::writeColorOt(const std::string& path) const {
  engine::writeColorOt(impl_->map, path);
}

void OctomapMirror::writeDangerOt(const std::string& path) const {
  if (!impl_->danger.write(path)) throw makeError("cannot write OctoMap file '", path, "'");
}

void OctomapMirror::writeOccupiedNowBt(const std::string& path) const {
  if (!impl_->occupied_now.writeBinary(path)) {
    throw makeError("cannot write OctoMap file '", path, "'");
  }
}

namespace {

template <typename ForEach>
void writeColorTree(double resolution, const ForEach& for_each, const std::string& path) {
  octomap::ColorOcTree tree(resolution);
  tree.setClampingThresMin(1e-4);
  tree.setClampingThresMax(1.0 - 1e-4);
  for_each([&](const VoxelKey& k, float c) {
    if (!inOctomapRange(k) || !(c > 0.0f)) return;
    c = std::min(c, 1.0f);
    const auto ok = toOctomap(k);
    tree.setNodeValue(ok, toLogOdds(0.5f + 0.5f * c), true);
    const RiskColour col = riskColour(c);
    tree.setNodeColor(ok, col.r, col.g, col.b);
  });
  // ColorOcTree::updateInnerOccupancy dereferences the root without a check.
  if (tree.getRoot()) tree.updateInnerOccupancy();
  if (!tree.write(path)) throw makeError("cannot write OctoMap file '", path, "'");
}

}  // namespace

void writeColorOt(const MapReader& map, const std::string& path) {
  writeColorTree(
      map.resolution(), [&](const auto& visit) { map.forEachCosted(visit); }, path);
}

void writeColorOt(const std::vector<std::pair<VoxelKey, float>>& voxels, double resolution_m,
                  const std::string& path) {
  writeColorTree(
      resolution_m,
      [&](const auto& visit) {
        for (const auto& [k, c] : voxels) visit(k, c);
      },
      path);
}

}  // namespace dangermap::engine
