#pragma once
// Conversions between OctoMap's keys and dangermap's, and key-set comparison, for the tests
// that check dangermap against OctoMap.

#include <octomap/OcTreeKey.h>

#include <algorithm>
#include <iostream>
#include <iterator>
#include <vector>

#include "dangermap/kernels/types.hpp"

namespace dangermap::testing {

/// dangermap's key of an OctoMap key.
inline kernels::VoxelKey fromOctomap(const octomap::OcTreeKey& k) {
  return {int(k[0]) - kernels::kOctomapKeyOffset, int(k[1]) - kernels::kOctomapKeyOffset,
          int(k[2]) - kernels::kOctomapKeyOffset};
}

/// An OctoMap key set as sorted dangermap keys.
inline std::vector<kernels::VoxelKey> fromOctomap(const octomap::KeySet& set) {
  std::vector<kernels::VoxelKey> v;
  v.reserve(set.size());
  for (const auto& k : set) v.push_back(fromOctomap(k));
  std::sort(v.begin(), v.end());
  return v;
}

/// |a Δ b| of two sorted key lists; prints the first few differences.
inline std::size_t symmetricDifference(const std::vector<kernels::VoxelKey>& a,
                                       const std::vector<kernels::VoxelKey>& b) {
  std::vector<kernels::VoxelKey> d;
  std::set_symmetric_difference(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(d));
  for (std::size_t i = 0; i < std::min<std::size_t>(d.size(), 5); ++i) {
    std::cout << "  differs: (" << d[i].x << ", " << d[i].y << ", " << d[i].z << ")\n";
  }
  return d.size();
}

}  // namespace dangermap::testing
