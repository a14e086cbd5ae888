#pragma once
/// @file
/// Writing result files (benchmark and run reports) so that a reader never sees a
/// half-written file: the contents go to a temporary file in the same directory, which is
/// flushed to disk and then renamed over the target (rename(2) is atomic on one file
/// system). Takes JSON as text (e.g. `nlohmann::json::dump()`) so that this header pulls in
/// no JSON library.

#include <string>

namespace dangermap::io {

/// Writes `contents` to `path` atomically (temporary file `path.tmp.<pid>.<n>`, fsync,
/// rename). The directory must exist. On failure the temporary file is removed, an
/// existing `path` is left untouched, and dangermap::Error is thrown naming the file and
/// the system error. Thread-safe for distinct paths; concurrent writers of one path leave
/// one of the complete contents.
void writeFileAtomically(const std::string& path, const std::string& contents);

/// Parses `json_text`, which must be a JSON object, and writes it to `path` atomically,
/// pretty-printed with two-space indentation and a final newline. Throws dangermap::Error
/// naming the file when the text is not a JSON object or the write fails.
void writeJsonReport(const std::string& path, const std::string& json_text);

/// Reads a JSON file written by writeJsonReport (or any JSON object file) and returns it
/// re-serialised compactly, ready for `nlohmann::json::parse`. Throws dangermap::Error
/// naming the file when it is missing or not a JSON object.
std::string readJsonReport(const std::string& path);

}  // namespace dangermap::io
