#pragma once
// Checks shared by the io readers before they hand a path to a parser (private to io/).

#include <filesystem>
#include <fstream>
#include <string>

#include "dangermap/error.hpp"

namespace dangermap::io::detail {

/// Throws Error, prefixed with `what`, unless `path` is an existing regular file that opens.
inline void requireReadableFile(const std::string& path, const char* what) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    throw makeError(what, ": cannot read '", path, "': no such file");
  }
  if (!std::filesystem::is_regular_file(path, ec)) {
    throw makeError(what, ": cannot read '", path, "': not a regular file");
  }
  std::ifstream probe(path, std::ios::binary);
  if (!probe) throw makeError(what, ": cannot read '", path, "': permission denied or I/O error");
}

}  // namespace dangermap::io::detail
