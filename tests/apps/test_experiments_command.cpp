// `dangermap sim experiments` end to end on its shortest run (one return of the obstacle-free
// experiment), reading its report back; and the flags' errors.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

namespace {

namespace fs = std::filesystem;

int run(const std::string& args) {
  const std::string cmd = std::string(DANGERMAP_APP) + " " + args + " > /dev/null 2>&1";
  return std::system(cmd.c_str());
}

TEST(ExperimentsCommand, WritesTheTableReportAndPicture) {
  const fs::path dir = fs::temp_directory_path() / "dangermap_experiments_command_test";
  fs::remove_all(dir);
  ASSERT_EQ(run("sim experiments --returns 1 --experiments direct --warmup 0.5 --quiet --out " +
                dir.string()),
            0);
  std::ifstream f(dir / "report.json");
  ASSERT_TRUE(f.good());
  const auto j = nlohmann::json::parse(f);
  EXPECT_EQ(j.at("returns").get<int>(), 1);
  EXPECT_EQ(j.at("seed").get<int>(), 1);
  ASSERT_EQ(j.at("experiments").size(), 1u);
  const auto& e = j.at("experiments")[0];
  EXPECT_EQ(e.at("name"), "direct");
  EXPECT_EQ(e.at("returns_completed").get<int>(), 1);
  EXPECT_EQ(e.at("contacts").get<int>(), 0);
  // A→B→A of a base turn of 1.3 rad at half the speed limit takes a few seconds.
  const double exec = e.at("execution_s").at("mean").get<double>();
  EXPECT_GT(exec, 2.0);
  EXPECT_LT(exec, 10.0);
  for (const char* k : {"planning_s", "smoothing_s"}) {
    EXPECT_GE(e.at(k).at("mean").get<double>(), 0.0);
    EXPECT_TRUE(e.at(k).contains("std"));
  }
  EXPECT_TRUE(e.contains("reflex_activations"));
  EXPECT_TRUE(e.contains("reflex_blocked"));
  EXPECT_TRUE(e.contains("reflex_blocked_s"));
  // No obstacle, no separation: null in the JSON, a dash in the Markdown table.
  EXPECT_TRUE(e.at("min_separation_m").is_null());
  std::ifstream md_file(dir / "report.md");
  ASSERT_TRUE(md_file.good());
  std::string row;
  for (std::string line; std::getline(md_file, line);) {
    if (line.rfind("| direct", 0) == 0) row = line;
  }
  ASSERT_FALSE(row.empty());
  EXPECT_EQ(row.find("inf"), std::string::npos) << row;
  const std::string dash_cell = "| — |";  // the last column, min separation
  ASSERT_GE(row.size(), dash_cell.size());
  EXPECT_EQ(row.substr(row.size() - dash_cell.size()), dash_cell) << row;
  EXPECT_GT(fs::file_size(dir / "paths_front.png"), 1000u);
  fs::remove_all(dir);
}

TEST(ExperimentsCommand, BadFlagsFailWithAMessage) {
  EXPECT_NE(run("sim experiments --returns 0"), 0);
  EXPECT_NE(run("sim experiments --experiments exp9"), 0);
  EXPECT_NE(run("sim experiments --no-such-flag"), 0);
  EXPECT_NE(run("sim intrusion --trials -1"), 0);
}

}  // namespace
