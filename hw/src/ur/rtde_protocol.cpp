#include "dangermap/hw/ur/rtde_protocol.hpp"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>

#include "dangermap/error.hpp"

namespace dangermap::hw::ur {
namespace {

// Bounds-checked big-endian reader over a payload.
class Reader {
 public:
  explicit Reader(const std::vector<std::uint8_t>& b) : b_(b) {}
  bool has(std::size_t n) const { return b_.size() - pos_ >= n; }
  std::size_t remaining() const { return b_.size() - pos_; }
  std::uint64_t uint(std::size_t n) {
    std::uint64_t v = 0;
    for (std::size_t i = 0; i < n; ++i) v = (v << 8) | b_[pos_ + i];
    pos_ += n;
    return v;
  }
  double float64() {
    const std::uint64_t bits = uint(8);
    double d;
    std::memcpy(&d, &bits, sizeof d);
    return d;
  }
  std::string text(std::size_t n) {
    std::string s(reinterpret_cast<const char*>(b_.data() + pos_), n);
    pos_ += n;
    return s;
  }

 private:
  const std::vector<std::uint8_t>& b_;
  std::size_t pos_ = 0;
};

void putUint(std::vector<std::uint8_t>& out, std::uint64_t v, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i)
    out.push_back(static_cast<std::uint8_t>(v >> (8 * (n - 1 - i))));
}
void putDouble(std::vector<std::uint8_t>& out, double d) {
  std::uint64_t bits;
  std::memcpy(&bits, &d, sizeof d);
  putUint(out, bits, 8);
}
void putText(std::vector<std::uint8_t>& out, const std::string& s) {
  out.insert(out.end(), s.begin(), s.end());
}

// Saturating conversion of a value component to an integer wire type (NaN → 0).
template <typename T>
T saturate(double x) {
  if (!(x == x)) return 0;
  if (x <= static_cast<double>(std::numeric_limits<T>::min())) return std::numeric_limits<T>::min();
  if (x >= static_cast<double>(std::numeric_limits<T>::max())) return std::numeric_limits<T>::max();
  return static_cast<T>(x);
}

std::string typeName(std::uint8_t t) {
  char buf[40];
  if (t >= 32 && t < 127)
    std::snprintf(buf, sizeof buf, "'%c' (%u)", static_cast<char>(t), t);
  else
    std::snprintf(buf, sizeof buf, "%u", t);
  return buf;
}

bool expectType(const RtdePackage& p, RtdeCommand type, std::string& error) {
  if (p.type == static_cast<std::uint8_t>(type)) return true;
  error =
      "expected package " + typeName(static_cast<std::uint8_t>(type)) + ", got " + typeName(p.type);
  return false;
}

bool expectSize(const RtdePackage& p, std::size_t n, std::string& error) {
  if (p.payload.size() == n) return true;
  error = "package " + typeName(p.type) + ": payload of " + std::to_string(p.payload.size()) +
          " bytes, expected " + std::to_string(n);
  return false;
}

}  // namespace

const char* toString(RtdeType type) noexcept {
  switch (type) {
    case RtdeType::kBool:
      return "BOOL";
    case RtdeType::kUint8:
      return "UINT8";
    case RtdeType::kUint32:
      return "UINT32";
    case RtdeType::kUint64:
      return "UINT64";
    case RtdeType::kInt32:
      return "INT32";
    case RtdeType::kDouble:
      return "DOUBLE";
    case RtdeType::kVector3d:
      return "VECTOR3D";
    case RtdeType::kVector6d:
      return "VECTOR6D";
    case RtdeType::kVector6Int32:
      return "VECTOR6INT32";
    case RtdeType::kVector6Uint32:
      return "VECTOR6UINT32";
  }
  return "?";
}

std::optional<RtdeType> parseRtdeType(std::string_view name) noexcept {
  static constexpr RtdeType kAll[] = {
      RtdeType::kBool,         RtdeType::kUint8,        RtdeType::kUint32,   RtdeType::kUint64,
      RtdeType::kInt32,        RtdeType::kDouble,       RtdeType::kVector3d, RtdeType::kVector6d,
      RtdeType::kVector6Int32, RtdeType::kVector6Uint32};
  for (RtdeType t : kAll)
    if (name == toString(t)) return t;
  return std::nullopt;
}

std::size_t wireBytes(RtdeType type) noexcept {
  switch (type) {
    case RtdeType::kBool:
    case RtdeType::kUint8:
      return 1;
    case RtdeType::kUint32:
    case RtdeType::kInt32:
      return 4;
    case RtdeType::kUint64:
    case RtdeType::kDouble:
      return 8;
    case RtdeType::kVector3d:
      return 24;
    case RtdeType::kVector6d:
      return 48;
    case RtdeType::kVector6Int32:
    case RtdeType::kVector6Uint32:
      return 24;
  }
  return 0;
}

int componentCount(RtdeType type) noexcept {
  switch (type) {
    case RtdeType::kVector3d:
      return 3;
    case RtdeType::kVector6d:
    case RtdeType::kVector6Int32:
    case RtdeType::kVector6Uint32:
      return 6;
    default:
      return 1;
  }
}

// ---- framer --------------------------------------------------------------------------------

RtdeFramer::RtdeFramer(std::size_t max_package_bytes) : max_package_bytes_(max_package_bytes) {
  if (max_package_bytes_ < kRtdeHeaderBytes || max_package_bytes_ > 65535)
    throw makeError("RtdeFramer: max_package_bytes must be in [3, 65535], got ",
                    max_package_bytes_);
}

void RtdeFramer::feed(const std::uint8_t* data, std::size_t n) {
  if (n == 0) return;
  // Drop consumed bytes first so the buffer holds one partial package plus this chunk.
  if (start_ > 0) {
    buffer_.erase(buffer_.begin(), buffer_.begin() + static_cast<std::ptrdiff_t>(start_));
    start_ = 0;
  }
  buffer_.insert(buffer_.end(), data, data + n);
}

FrameStatus RtdeFramer::next(RtdePackage& out) {
  if (!error_.empty()) return FrameStatus::kError;
  const std::size_t avail = buffer_.size() - start_;
  if (avail < kRtdeHeaderBytes) return FrameStatus::kNeedMore;
  const std::uint8_t* h = buffer_.data() + start_;
  const std::size_t size = (static_cast<std::size_t>(h[0]) << 8) | h[1];
  if (size < kRtdeHeaderBytes) {
    error_ = "RTDE package header declares " + std::to_string(size) +
             " bytes, less than the 3-byte header (type " + typeName(h[2]) + ")";
    return FrameStatus::kError;
  }
  if (size > max_package_bytes_) {
    error_ = "RTDE package of " + std::to_string(size) + " bytes (type " + typeName(h[2]) +
             ") exceeds the limit of " + std::to_string(max_package_bytes_) + " bytes";
    return FrameStatus::kError;
  }
  if (avail < size) return FrameStatus::kNeedMore;
  out.type = h[2];
  out.payload.assign(h + kRtdeHeaderBytes, h + size);
  start_ += size;
  if (start_ == buffer_.size()) {
    buffer_.clear();
    start_ = 0;
  }
  return FrameStatus::kPackage;
}

void RtdeFramer::reset() {
  buffer_.clear();
  start_ = 0;
  error_.clear();
}

// ---- decoders ------------------------------------------------------------------------------

std::optional<std::uint16_t> decodeProtocolVersionRequest(const RtdePackage& p,
                                                          std::string& error) {
  if (!expectType(p, RtdeCommand::kRequestProtocolVersion, error) || !expectSize(p, 2, error))
    return std::nullopt;
  Reader r(p.payload);
  return static_cast<std::uint16_t>(r.uint(2));
}

std::optional<bool> decodeAccepted(const RtdePackage& p, std::string& error) {
  if (!expectSize(p, 1, error)) return std::nullopt;
  return p.payload[0] != 0;
}

std::optional<RtdeControllerVersion> decodeControllerVersion(const RtdePackage& p,
                                                             std::string& error) {
  if (!expectType(p, RtdeCommand::kGetUrControlVersion, error) || !expectSize(p, 16, error))
    return std::nullopt;
  Reader r(p.payload);
  RtdeControllerVersion v;
  v.major = static_cast<std::uint32_t>(r.uint(4));
  v.minor = static_cast<std::uint32_t>(r.uint(4));
  v.bugfix = static_cast<std::uint32_t>(r.uint(4));
  v.build = static_cast<std::uint32_t>(r.uint(4));
  return v;
}

std::optional<RtdeTextMessage> decodeTextMessage(const RtdePackage& p, std::string& error) {
  if (!expectType(p, RtdeCommand::kTextMessage, error)) return std::nullopt;
  Reader r(p.payload);
  RtdeTextMessage m;
  if (!r.has(1)) goto truncated;
  {
    const std::size_t n = r.uint(1);
    if (!r.has(n + 1)) goto truncated;
    m.message = r.text(n);
    const std::size_t k = r.uint(1);
    if (!r.has(k + 1)) goto truncated;
    m.source = r.text(k);
    m.level = static_cast<std::uint8_t>(r.uint(1));
    if (r.remaining() != 0) {
      error = "text message: " + std::to_string(r.remaining()) + " bytes after the level";
      return std::nullopt;
    }
    return m;
  }
truncated:
  error = "text message truncated (" + std::to_string(p.payload.size()) + " payload bytes)";
  return std::nullopt;
}

std::optional<RtdeSetupReply> decodeSetupReply(const RtdePackage& p, std::string& error) {
  if (p.type != static_cast<std::uint8_t>(RtdeCommand::kSetupOutputs) &&
      p.type != static_cast<std::uint8_t>(RtdeCommand::kSetupInputs)) {
    error = "expected a recipe setup reply ('O' or 'I'), got " + typeName(p.type);
    return std::nullopt;
  }
  if (p.payload.empty()) {
    error = "recipe setup reply without a recipe id";
    return std::nullopt;
  }
  RtdeSetupReply reply;
  reply.recipe_id = p.payload[0];
  reply.types = splitNames(
      std::string_view(reinterpret_cast<const char*>(p.payload.data()) + 1, p.payload.size() - 1));
  return reply;
}

std::optional<RtdeSetupOutputsRequest> decodeSetupOutputsRequest(const RtdePackage& p,
                                                                 std::string& error) {
  if (!expectType(p, RtdeCommand::kSetupOutputs, error)) return std::nullopt;
  if (p.payload.size() < 8) {
    error = "output setup request shorter than its 8-byte frequency";
    return std::nullopt;
  }
  Reader r(p.payload);
  RtdeSetupOutputsRequest req;
  req.frequency_hz = r.float64();
  req.names = splitNames(r.text(r.remaining()));
  return req;
}

std::optional<std::vector<std::string>> decodeSetupInputsRequest(const RtdePackage& p,
                                                                 std::string& error) {
  if (!expectType(p, RtdeCommand::kSetupInputs, error)) return std::nullopt;
  return splitNames(
      std::string_view(reinterpret_cast<const char*>(p.payload.data()), p.payload.size()));
}

std::optional<std::uint8_t> dataRecipeId(const RtdePackage& p, std::string& error) {
  if (!expectType(p, RtdeCommand::kDataPackage, error)) return std::nullopt;
  if (p.payload.empty()) {
    error = "data package without a recipe id";
    return std::nullopt;
  }
  return p.payload[0];
}

std::optional<RtdeDataPackage> decodeData(const RtdePackage& p, const std::vector<RtdeType>& recipe,
                                          std::string& error) {
  const auto id = dataRecipeId(p, error);
  if (!id) return std::nullopt;
  std::size_t need = 1;
  for (RtdeType t : recipe) need += wireBytes(t);
  if (p.payload.size() != need) {
    error = "data package for recipe " + std::to_string(*id) + ": " +
            std::to_string(p.payload.size()) + " payload bytes, the recipe needs " +
            std::to_string(need) + (p.payload.size() < need ? " (truncated)" : " (oversized)");
    return std::nullopt;
  }
  Reader r(p.payload);
  r.uint(1);
  RtdeDataPackage data;
  data.recipe_id = *id;
  data.values.reserve(recipe.size());
  for (RtdeType t : recipe) {
    RtdeValue v;
    v.type = t;
    for (int c = 0; c < componentCount(t); ++c) {
      switch (t) {
        case RtdeType::kDouble:
        case RtdeType::kVector3d:
        case RtdeType::kVector6d:
          v.v[c] = r.float64();
          break;
        case RtdeType::kInt32:
        case RtdeType::kVector6Int32:
          v.v[c] = static_cast<std::int32_t>(static_cast<std::uint32_t>(r.uint(4)));
          break;
        case RtdeType::kUint32:
        case RtdeType::kVector6Uint32:
          v.v[c] = static_cast<double>(r.uint(4));
          break;
        case RtdeType::kUint64:
          v.v[c] = static_cast<double>(r.uint(8));
          break;
        case RtdeType::kBool:
        case RtdeType::kUint8:
          v.v[c] = static_cast<double>(r.uint(1));
          break;
      }
    }
    data.values.push_back(v);
  }
  return data;
}

// ---- encoders ------------------------------------------------------------------------------

std::vector<std::uint8_t> encodePackage(RtdeCommand type,
                                        const std::vector<std::uint8_t>& payload) {
  const std::size_t size = payload.size() + kRtdeHeaderBytes;
  if (size > 65535)
    throw makeError("RTDE package of ", size, " bytes does not fit the 16-bit size field");
  std::vector<std::uint8_t> out;
  out.reserve(size);
  putUint(out, size, 2);
  out.push_back(static_cast<std::uint8_t>(type));
  out.insert(out.end(), payload.begin(), payload.end());
  return out;
}

std::vector<std::uint8_t> encodeProtocolVersionRequest(std::uint16_t version) {
  std::vector<std::uint8_t> p;
  putUint(p, version, 2);
  return encodePackage(RtdeCommand::kRequestProtocolVersion, p);
}

std::vector<std::uint8_t> encodeAccepted(RtdeCommand type, bool accepted) {
  return encodePackage(type, {static_cast<std::uint8_t>(accepted ? 1 : 0)});
}

std::vector<std::uint8_t> encodeEmptyRequest(RtdeCommand type) { return encodePackage(type, {}); }

std::vector<std::uint8_t> encodeControllerVersion(const RtdeControllerVersion& v) {
  std::vector<std::uint8_t> p;
  putUint(p, v.major, 4);
  putUint(p, v.minor, 4);
  putUint(p, v.bugfix, 4);
  putUint(p, v.build, 4);
  return encodePackage(RtdeCommand::kGetUrControlVersion, p);
}

std::vector<std::uint8_t> encodeTextMessage(const RtdeTextMessage& m) {
  std::vector<std::uint8_t> p;
  const std::string msg = m.message.substr(0, 255), src = m.source.substr(0, 255);
  p.push_back(static_cast<std::uint8_t>(msg.size()));
  putText(p, msg);
  p.push_back(static_cast<std::uint8_t>(src.size()));
  putText(p, src);
  p.push_back(m.level);
  return encodePackage(RtdeCommand::kTextMessage, p);
}

std::vector<std::uint8_t> encodeSetupOutputsRequest(double frequency_hz,
                                                    const std::vector<std::string>& names) {
  std::vector<std::uint8_t> p;
  putDouble(p, frequency_hz);
  putText(p, joinNames(names));
  return encodePackage(RtdeCommand::kSetupOutputs, p);
}

std::vector<std::uint8_t> encodeSetupInputsRequest(const std::vector<std::string>& names) {
  std::vector<std::uint8_t> p;
  putText(p, joinNames(names));
  return encodePackage(RtdeCommand::kSetupInputs, p);
}

std::vector<std::uint8_t> encodeSetupReply(RtdeCommand type, const RtdeSetupReply& reply) {
  std::vector<std::uint8_t> p;
  p.push_back(reply.recipe_id);
  putText(p, joinNames(reply.types));
  return encodePackage(type, p);
}

std::vector<std::uint8_t> encodeData(std::uint8_t recipe_id, const std::vector<RtdeValue>& values) {
  std::vector<std::uint8_t> p;
  p.push_back(recipe_id);
  for (const RtdeValue& v : values) {
    for (int c = 0; c < componentCount(v.type); ++c) {
      switch (v.type) {
        case RtdeType::kDouble:
        case RtdeType::kVector3d:
        case RtdeType::kVector6d:
          putDouble(p, v.v[c]);
          break;
        case RtdeType::kInt32:
        case RtdeType::kVector6Int32:
          putUint(p, static_cast<std::uint32_t>(saturate<std::int32_t>(v.v[c])), 4);
          break;
        case RtdeType::kUint32:
        case RtdeType::kVector6Uint32:
          putUint(p, saturate<std::uint32_t>(v.v[c]), 4);
          break;
        case RtdeType::kUint64:
          putUint(p, saturate<std::uint64_t>(v.v[c]), 8);
          break;
        case RtdeType::kBool:
        case RtdeType::kUint8:
          p.push_back(saturate<std::uint8_t>(v.v[c]));
          break;
      }
    }
  }
  return encodePackage(RtdeCommand::kDataPackage, p);
}

std::vector<std::string> splitNames(std::string_view list) {
  std::vector<std::string> names;
  if (list.empty()) return names;
  std::size_t begin = 0;
  while (true) {
    const std::size_t comma = list.find(',', begin);
    names.emplace_back(list.substr(begin, comma == std::string_view::npos ? comma : comma - begin));
    if (comma == std::string_view::npos) break;
    begin = comma + 1;
  }
  return names;
}

std::string joinNames(const std::vector<std::string>& names) {
  std::string s;
  for (std::size_t i = 0; i < names.size(); ++i) s += (i ? "," : "") + names[i];
  return s;
}

}  // namespace dangermap::hw::ur
