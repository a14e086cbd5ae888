#include "dangermap/io/json_report.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "dangermap/error.hpp"

namespace dangermap::io {
namespace {

std::atomic<unsigned> g_temp_counter{0};

std::string systemError(int err) { return std::strerror(err); }

}  // namespace

void writeFileAtomically(const std::string& path, const std::string& contents) {
  const std::string temp = path + ".tmp." + std::to_string(::getpid()) + "." +
                           std::to_string(g_temp_counter.fetch_add(1));
  const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) {
    throw makeError("writeFileAtomically: cannot create '", temp, "' for '", path,
                    "': ", systemError(errno));
  }
  auto fail = [&](const char* step, int err) {
    ::close(fd);
    ::unlink(temp.c_str());
    return makeError("writeFileAtomically: cannot write '", path, "' (", step,
                     "): ", systemError(err));
  };
  const char* p = contents.data();
  std::size_t left = contents.size();
  while (left > 0) {
    const ssize_t n = ::write(fd, p, left);
    if (n < 0) {
      if (errno == EINTR) continue;
      throw fail("write", errno);
    }
    p += n;
    left -= static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) throw fail("fsync", errno);
  if (::close(fd) != 0) {
    const int err = errno;
    ::unlink(temp.c_str());
    throw makeError("writeFileAtomically: cannot write '", path, "' (close): ", systemError(err));
  }
  if (std::rename(temp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    ::unlink(temp.c_str());
    throw makeError("writeFileAtomically: cannot rename '", temp, "' to '", path,
                    "': ", systemError(err));
  }
}

void writeJsonReport(const std::string& path, const std::string& json_text) {
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(json_text);
  } catch (const nlohmann::json::exception& e) {
    throw makeError("writeJsonReport '", path, "': text is not valid JSON: ", e.what());
  }
  if (!doc.is_object()) {
    throw makeError("writeJsonReport '", path, "': expected a JSON object, got a ",
                    doc.type_name());
  }
  writeFileAtomically(path, doc.dump(2) + "\n");
}

std::string readJsonReport(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw makeError("readJsonReport: cannot open '", path, "'");
  std::ostringstream text;
  text << in.rdbuf();
  nlohmann::json doc;
  try {
    doc = nlohmann::json::parse(text.str());
  } catch (const nlohmann::json::exception& e) {
    throw makeError("readJsonReport: '", path, "' is not valid JSON: ", e.what());
  }
  if (!doc.is_object()) {
    throw makeError("readJsonReport: '", path, "' holds a JSON ", doc.type_name(),
                    ", not an object");
  }
  return doc.dump();
}

}  // namespace dangermap::io
