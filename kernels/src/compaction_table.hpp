#pragma once
// Stream compaction in AVX2 kernels: for every 8-bit keep mask, the lane indices of the set
// bits packed to the front, for _mm256_permutevar8x32_* (one aligned row per mask).

#include <cstdint>

namespace dangermap::kernels::detail {

struct PermuteTable {
  std::uint32_t lanes[256][8];
};

constexpr PermuteTable makePermuteTable() {
  PermuteTable t{};
  for (int m = 0; m < 256; ++m) {
    int out = 0;
    for (int b = 0; b < 8; ++b) {
      if ((m >> b) & 1) t.lanes[m][out++] = static_cast<std::uint32_t>(b);
    }
  }
  return t;
}

alignas(32) inline constexpr PermuteTable kPermute = makePermuteTable();

}  // namespace dangermap::kernels::detail
