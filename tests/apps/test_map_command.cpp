// `dangermap map` end to end: run the command on the simulated rig and read its files back
// with OctoMap's own readers.
#include <gtest/gtest.h>
#include <octomap/AbstractOcTree.h>
#include <octomap/ColorOcTree.h>
#include <octomap/OcTree.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

namespace {

namespace fs = std::filesystem;

int run(const std::string& args) {
  const std::string cmd = std::string(DANGERMAP_APP) + " " + args + " > /dev/null 2>&1";
  return std::system(cmd.c_str());
}

TEST(MapCommand, WritesOctomapFilesThatOctomapReadsBack) {
  const fs::path dir = fs::temp_directory_path() / "dangermap_map_command_test";
  fs::remove_all(dir);
  ASSERT_EQ(run("map --sim-seconds 0.6 --quiet --out " + dir.string()), 0);
  std::ifstream summary_file(dir / "summary.json");
  ASSERT_TRUE(summary_file.good());
  const auto summary = nlohmann::json::parse(summary_file);
  const std::size_t costed = summary.at("costed_voxels").get<std::size_t>();
  EXPECT_GT(costed, 1000u);
  EXPECT_GT(summary.at("frames").get<std::size_t>(), 30u);

  std::unique_ptr<octomap::AbstractOcTree> tree(
      octomap::AbstractOcTree::read((dir / "danger.ot").string()));
  ASSERT_TRUE(tree);
  auto* color = dynamic_cast<octomap::ColorOcTree*>(tree.get());
  ASSERT_NE(color, nullptr);
  std::size_t leaves = 0;
  for (auto it = color->begin_leafs(); it != color->end_leafs(); ++it) {
    ++leaves;
    EXPECT_GT(it->getOccupancy(), 0.5);  // every costed voxel is shown
  }
  EXPECT_EQ(leaves, costed);

  std::unique_ptr<octomap::AbstractOcTree> full(
      octomap::AbstractOcTree::read((dir / "danger_full.ot").string()));
  ASSERT_TRUE(full);
  EXPECT_EQ(dynamic_cast<octomap::OcTree*>(full.get())->getNumLeafNodes(), costed);

  octomap::OcTree now(0.05);
  EXPECT_TRUE(now.readBinary((dir / "occupied_now.bt").string()));
  EXPECT_GT(now.getNumLeafNodes(), 0u);
  fs::remove_all(dir);
}

TEST(MapCommand, BadFlagsAndValuesFailWithAMessage) {
  EXPECT_NE(run("map --no-such-flag"), 0);
  EXPECT_NE(run("map --sim-seconds -1"), 0);
  EXPECT_NE(run("map --sim-seconds abc"), 0);
  EXPECT_NE(run("map --pcd /nonexistent/file.pcd --quiet"), 0);
  EXPECT_NE(run("map --config /nonexistent/config.yaml"), 0);
  EXPECT_NE(run("no-such-command"), 0);
  EXPECT_EQ(run("map --help"), 0);
}

}  // namespace
