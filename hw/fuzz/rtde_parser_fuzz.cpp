// libFuzzer target for the RTDE package framer and every decoder: arbitrary bytes, cut
// into arbitrary chunks, must end in packages or a clear framing error — never a crash,
// an out-of-bounds read or an unbounded buffer. Build and run: hw/fuzz/run_rtde_fuzz.sh.

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include "dangermap/hw/ur/rtde_protocol.hpp"

using namespace dangermap::hw::ur;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 2) return 0;
  // First byte: chunk size for the feeds (1..64); second: the framer's package limit.
  const std::size_t chunk = 1 + data[0] % 64;
  const std::size_t limit = 3 + static_cast<std::size_t>(data[1]) * 16;
  data += 2;
  size -= 2;
  static const std::vector<RtdeType> recipe = {
      RtdeType::kDouble, RtdeType::kVector6d, RtdeType::kVector6d, RtdeType::kVector6d,
      RtdeType::kInt32,  RtdeType::kInt32,    RtdeType::kUint32};
  static const std::vector<RtdeType> every = {
      RtdeType::kBool,         RtdeType::kUint8,        RtdeType::kUint32,   RtdeType::kUint64,
      RtdeType::kInt32,        RtdeType::kDouble,       RtdeType::kVector3d, RtdeType::kVector6d,
      RtdeType::kVector6Int32, RtdeType::kVector6Uint32};
  RtdeFramer framer(limit);
  RtdePackage p;
  for (std::size_t off = 0; off < size; off += chunk) {
    framer.feed(data + off, std::min(chunk, size - off));
    FrameStatus s;
    while ((s = framer.next(p)) == FrameStatus::kPackage) {
      if (p.payload.size() + kRtdeHeaderBytes > limit) std::abort();
      std::string error;
      decodeProtocolVersionRequest(p, error);
      decodeAccepted(p, error);
      decodeControllerVersion(p, error);
      decodeTextMessage(p, error);
      decodeSetupReply(p, error);
      decodeSetupOutputsRequest(p, error);
      decodeSetupInputsRequest(p, error);
      dataRecipeId(p, error);
      decodeData(p, recipe, error);
      decodeData(p, every, error);
    }
    if (s == FrameStatus::kError) {
      if (framer.error().empty()) std::abort();
      return 0;
    }
    if (framer.buffered() > limit + chunk) std::abort();
  }
  return 0;
}
