#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <string>

#include "dangermap/error.hpp"
#include "dangermap/io/json_report.hpp"
#include "io_test_support.hpp"

namespace dangermap::io {
namespace {

using JsonReport = test::ScratchDirTest;

TEST_F(JsonReport, WritesPrettyJsonAndLeavesNoTemporaryFile) {
  nlohmann::json report = {{"name", "bench"}, {"ratio", 2.5}, {"runs", {1, 2, 3}}};
  const std::string file = path("report.json");
  writeJsonReport(file, report.dump());
  EXPECT_EQ(nlohmann::json::parse(readJsonReport(file)), report);
  std::ifstream in(file);
  const std::string text((std::istreambuf_iterator<char>(in)), {});
  EXPECT_EQ(text, report.dump(2) + "\n");
  // Overwriting replaces the whole file.
  writeJsonReport(file, R"({"a": 1})");
  EXPECT_EQ(nlohmann::json::parse(readJsonReport(file)), nlohmann::json({{"a", 1}}));
  std::size_t entries = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir_)) {
    (void)e;
    ++entries;
  }
  EXPECT_EQ(entries, 1u) << "a temporary file was left behind";
}

TEST_F(JsonReport, RejectsNonObjectsAndBadPaths) {
  const std::string file = path("r.json");
  EXPECT_THROW(writeJsonReport(file, "[1, 2]"), Error);
  EXPECT_THROW(writeJsonReport(file, "{not json"), Error);
  EXPECT_FALSE(std::filesystem::exists(file));
  const std::string bad = path("no_such_dir/r.json");
  try {
    writeJsonReport(bad, "{}");
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << e.what();
  }
  EXPECT_THROW(readJsonReport(path("missing.json")), Error);
  writeFileAtomically(path("list.json"), "[1]");
  EXPECT_THROW(readJsonReport(path("list.json")), Error);
}

TEST_F(JsonReport, ExistingFileSurvivesAFailedWrite) {
  const std::string file = path("keep.json");
  writeJsonReport(file, R"({"kept": true})");
  EXPECT_THROW(writeJsonReport(file, "{broken"), Error);
  EXPECT_EQ(nlohmann::json::parse(readJsonReport(file))["kept"], true);
}

}  // namespace
}  // namespace dangermap::io
