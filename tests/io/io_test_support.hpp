#pragma once
/// @file
/// Shared helpers of the io tests: the repository root and a scratch directory per test.

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <string>

namespace dangermap::io::test {

/// The repository root: $DANGERMAP_SOURCE_DIR (set by CTest), else derived from this
/// header's own path (tests/io/ inside the repository).
inline std::filesystem::path sourceDir() {
  if (const char* env = std::getenv("DANGERMAP_SOURCE_DIR"); env != nullptr && *env != '\0') {
    return env;
  }
  return std::filesystem::path(__FILE__).parent_path().parent_path().parent_path();
}

/// A fixture that gives every test an empty scratch directory, removed afterwards.
class ScratchDirTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    std::string name = std::string(info->test_suite_name()) + "_" + info->name();
    for (char& c : name) {
      if (c == '/') c = '_';
    }
    dir_ = std::filesystem::temp_directory_path() /
           ("dangermap_test_io_" + std::to_string(::getpid()) + "_" + name);
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
  /// A path inside the scratch directory.
  std::string path(const std::string& file) const { return (dir_ / file).string(); }

  std::filesystem::path dir_;
};

}  // namespace dangermap::io::test
