#pragma once
// Where the dangermap command finds its shipped configuration (config/...): the directory
// in $DANGERMAP_CONFIG_DIR, else the source tree above build/bin, else the installed
// share/dangermap/config beside bin/.

#include <cstdlib>
#include <filesystem>
#include <string>
#include <system_error>

#include "dangermap/error.hpp"

namespace dangermap::apps {

/// The path of `relative` (e.g. "scenarios/danger_map_test.yaml") in the configuration
/// directory. Throws dangermap::Error listing the places searched when it is nowhere.
inline std::string shippedConfig(const std::string& relative) {
  namespace fs = std::filesystem;
  std::vector<fs::path> dirs;
  if (const char* env = std::getenv("DANGERMAP_CONFIG_DIR"); env != nullptr && *env != '\0') {
    dirs.emplace_back(env);
  }
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    dirs.push_back(exe.parent_path() / ".." / ".." / "config");
    dirs.push_back(exe.parent_path() / ".." / "share" / "dangermap" / "config");
  }
  std::string searched;
  for (const fs::path& d : dirs) {
    const fs::path p = d / relative;
    if (fs::exists(p, ec)) return fs::weakly_canonical(p, ec).string();
    searched += "\n  " + p.string();
  }
  throw makeError("cannot find config/", relative, "; searched:", searched,
                  "\n(set DANGERMAP_CONFIG_DIR to the config directory)");
}

}  // namespace dangermap::apps
