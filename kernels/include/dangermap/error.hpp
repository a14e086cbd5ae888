#pragma once
/// @file
/// The one exception type dangermap throws at its API boundaries.

#include <sstream>
#include <stdexcept>
#include <string>

namespace dangermap {

/// Thrown for bad configuration or bad input at an API boundary. The message names the
/// offending values. Hot paths never throw; they return result structs instead.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

namespace detail {
inline void appendAll(std::ostringstream&) {}
template <typename T, typename... Rest>
void appendAll(std::ostringstream& os, const T& first, const Rest&... rest) {
  os << first;
  appendAll(os, rest...);
}
}  // namespace detail

/// Builds an Error whose message is the concatenation of the arguments (streamed).
template <typename... Args>
Error makeError(const Args&... args) {
  std::ostringstream os;
  detail::appendAll(os, args...);
  return Error(os.str());
}

}  // namespace dangermap
