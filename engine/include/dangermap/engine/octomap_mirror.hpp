#pragma once
/// @file
/// An OctoMap mirror of the danger map, updated incrementally from the keys that changed,
/// for viewers (octovis), FCL and file export. OctoMap types stay out of this header.

#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "dangermap/engine/danger_map.hpp"

namespace dangermap::engine {

/// Colour of a risk value, green (0) → orange (0.5) → red (1), as 8-bit RGB.
struct RiskColour {
  std::uint8_t r, g, b;
};
/// The paper's colour scale for a cost in [0, 1].
RiskColour riskColour(float cost) noexcept;

/// Keeps two `octomap::OcTree`s in step with a DangerMap: the full danger map (every
/// costed voxel, occupancy probability = cost) and the binary "occupied now" map. Changed
/// keys only (lazy evaluation, inner nodes updated once per sync). Single-threaded: call
/// from the integrator's thread.
class OctomapMirror {
 public:
  /// Mirrors `map` (which must outlive the mirror); turns on the map's change tracking and
  /// copies what the map already holds.
  explicit OctomapMirror(DangerMap& map);
  ~OctomapMirror();
  OctomapMirror(const OctomapMirror&) = delete;
  OctomapMirror& operator=(const OctomapMirror&) = delete;

  /// Pushes the keys changed since the last sync into the trees; returns how many.
  std::size_t sync();

  /// Number of leaves in the danger tree.
  std::size_t dangerLeafCount() const;
  /// Number of leaves in the occupied-now tree.
  std::size_t occupiedNowLeafCount() const;

  /// The danger tree as `octomap::OcTree*` (opaque here to keep OctoMap out of the header).
  const void* dangerTree() const noexcept;
  /// The occupied-now tree as `octomap::OcTree*`.
  const void* occupiedNowTree() const noexcept;

  /// Writes the danger map as an `octomap::ColorOcTree` `.ot` file: every costed voxel an
  /// occupied leaf (probability 0.5 + cost/2, so viewers show all of them) coloured by
  /// riskColour(cost). Throws dangermap::Error when the file cannot be written.
  void writeColorOt(const std::string& path) const;
  /// Writes the danger tree (probability = cost) as a full `.ot` file.
  void writeDangerOt(const std::string& path) const;
  /// Writes the occupied-now tree as a binary `.bt` file.
  void writeOccupiedNowBt(const std::string& path) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// Writes any map state as a ColorOcTree `.ot` (see OctomapMirror::writeColorOt) without a
/// mirror, e.g. from a Snapshot on another thread.
void writeColorOt(const MapReader& map, const std::string& path);

/// Writes voxels with costs in (0, 1] (others skipped) as a ColorOcTree `.ot` coloured by
/// riskColour, e.g. a time-averaged danger map. Throws dangermap::Error when the file cannot
/// be written.
void writeColorOt(const std::vector<std::pair<kernels::VoxelKey, float>>& voxels,
                  double resolution_m, const std::string& path);

}  // namespace dangermap::engine
