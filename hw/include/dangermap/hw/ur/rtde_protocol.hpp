#pragma once
/// @file
/// UR's Real-Time Data Exchange (RTDE) protocol, version 2, as pure functions: a framer that
/// cuts a TCP byte stream into packages (robust to partial reads, coalesced packages,
/// unknown types, oversized and malformed headers, with bounded memory), and encoders and
/// decoders of every package the client and the simulated controller exchange.
///
/// Wire format: every package is a big-endian uint16 size (including the 3-byte header), a
/// uint8 type, then the payload. All numbers are big-endian. Nothing here does I/O.

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace dangermap::hw::ur {

/// RTDE package types (ASCII letters).
enum class RtdeCommand : std::uint8_t {
  kRequestProtocolVersion = 'V',  ///< uint16 version → uint8 accepted
  kGetUrControlVersion = 'v',     ///< () → uint32 major, minor, bugfix, build
  kTextMessage = 'M',             ///< uint8 len, message, uint8 len, source, uint8 level
  kDataPackage = 'U',             ///< uint8 recipe id, then the recipe's values
  kSetupOutputs = 'O',            ///< double frequency, names → uint8 id, types
  kSetupInputs = 'I',             ///< names → uint8 id, types
  kStart = 'S',                   ///< () → uint8 accepted
  kPause = 'P',                   ///< () → uint8 accepted
};

inline constexpr std::uint16_t kRtdeProtocolVersion = 2;
inline constexpr std::size_t kRtdeHeaderBytes = 3;
/// Largest package the framer accepts by default. UR limits a recipe's name list to 2048
/// bytes; data packages of any recipe dangermap uses are far below this.
inline constexpr std::size_t kRtdeDefaultMaxPackageBytes = 4096;

/// RTDE data types of recipe fields.
enum class RtdeType {
  kBool,
  kUint8,
  kUint32,
  kUint64,
  kInt32,
  kDouble,
  kVector3d,
  kVector6d,
  kVector6Int32,
  kVector6Uint32,
};

/// "DOUBLE", "VECTOR6D", … as the controller spells them.
const char* toString(RtdeType type) noexcept;
/// The type named `name`, or nullopt ("NOT_FOUND", "IN_USE", anything unknown).
std::optional<RtdeType> parseRtdeType(std::string_view name) noexcept;
/// Bytes of one value of `type` on the wire.
std::size_t wireBytes(RtdeType type) noexcept;
/// Number of components (1, 3 or 6).
int componentCount(RtdeType type) noexcept;

/// One field value; every component is held as a double (exact for all RTDE integer types
/// except UINT64 above 2^53, which dangermap does not use).
struct RtdeValue {
  RtdeType type = RtdeType::kDouble;
  std::array<double, 6> v{};
};

/// One package: its type byte and payload (header removed).
struct RtdePackage {
  std::uint8_t type = 0;
  std::vector<std::uint8_t> payload;
};

/// Result of asking the framer for the next package.
enum class FrameStatus { kPackage, kNeedMore, kError };

/// Cuts a byte stream into packages. Holds at most one incomplete package plus the bytes of
/// the last `feed`. After an error the stream is desynchronised: every later `next` returns
/// kError until `reset` (the caller closes the connection). Not thread-safe.
class RtdeFramer {
 public:
  explicit RtdeFramer(std::size_t max_package_bytes = kRtdeDefaultMaxPackageBytes);

  /// Appends received bytes.
  void feed(const std::uint8_t* data, std::size_t n);

  /// Extracts the next complete package into `out`. kError for a size field below the
  /// header size or above the maximum (message in `error()`).
  FrameStatus next(RtdePackage& out);

  /// Bytes received but not yet returned as a package (a truncated package at EOF).
  std::size_t buffered() const noexcept { return buffer_.size() - start_; }
  const std::string& error() const noexcept { return error_; }
  void reset();

 private:
  std::size_t max_package_bytes_;
  std::vector<std::uint8_t> buffer_;
  std::size_t start_ = 0;
  std::string error_;
};

// ---- decoders: nullopt plus `error` set for a malformed payload -------------------------

struct RtdeControllerVersion {
  std::uint32_t major = 0, minor = 0, bugfix = 0, build = 0;
};
struct RtdeTextMessage {
  std::string message, source;
  std::uint8_t level = 0;  ///< 0 exception, 1 error, 2 warning, 3 info
};
/// Reply to a recipe setup: the recipe id and one type name per requested field
/// ("NOT_FOUND" / "IN_USE" for refused fields).
struct RtdeSetupReply {
  std::uint8_t recipe_id = 0;
  std::vector<std::string> types;
};
struct RtdeSetupOutputsRequest {
  double frequency_hz = 0.0;
  std::vector<std::string> names;
};
struct RtdeDataPackage {
  std::uint8_t recipe_id = 0;
  std::vector<RtdeValue> values;
};

std::optional<std::uint16_t> decodeProtocolVersionRequest(const RtdePackage& p, std::string& error);
/// The uint8 "accepted" of V, S and P replies.
std::optional<bool> decodeAccepted(const RtdePackage& p, std::string& error);
std::optional<RtdeControllerVersion> decodeControllerVersion(const RtdePackage& p,
                                                             std::string& error);
std::optional<RtdeTextMessage> decodeTextMessage(const RtdePackage& p, std::string& error);
std::optional<RtdeSetupReply> decodeSetupReply(const RtdePackage& p, std::string& error);
std::optional<RtdeSetupOutputsRequest> decodeSetupOutputsRequest(const RtdePackage& p,
                                                                 std::string& error);
/// Names of an 'I' request (comma-separated in the payload).
std::optional<std::vector<std::string>> decodeSetupInputsRequest(const RtdePackage& p,
                                                                 std::string& error);
/// The recipe id byte of a data package (to pick the recipe).
std::optional<std::uint8_t> dataRecipeId(const RtdePackage& p, std::string& error);
/// A data package whose payload must be exactly the recipe's values (truncated or
/// oversized payloads are errors).
std::optional<RtdeDataPackage> decodeData(const RtdePackage& p, const std::vector<RtdeType>& recipe,
                                          std::string& error);

// ---- encoders: whole packages, header included. Throw dangermap::Error above 65535 bytes.

std::vector<std::uint8_t> encodePackage(RtdeCommand type, const std::vector<std::uint8_t>& payload);
std::vector<std::uint8_t> encodeProtocolVersionRequest(std::uint16_t version);
std::vector<std::uint8_t> encodeAccepted(RtdeCommand type, bool accepted);
std::vector<std::uint8_t> encodeEmptyRequest(RtdeCommand type);
std::vector<std::uint8_t> encodeControllerVersion(const RtdeControllerVersion& v);
std::vector<std::uint8_t> encodeTextMessage(const RtdeTextMessage& m);
std::vector<std::uint8_t> encodeSetupOutputsRequest(double frequency_hz,
                                                    const std::vector<std::string>& names);
std::vector<std::uint8_t> encodeSetupInputsRequest(const std::vector<std::string>& names);
std::vector<std::uint8_t> encodeSetupReply(RtdeCommand type, const RtdeSetupReply& reply);
std::vector<std::uint8_t> encodeData(std::uint8_t recipe_id, const std::vector<RtdeValue>& values);

/// Splits "a,b,c" (empty string → no names).
std::vector<std::string> splitNames(std::string_view list);
/// Joins names with commas.
std::string joinNames(const std::vector<std::string>& names);

}  // namespace dangermap::hw::ur
