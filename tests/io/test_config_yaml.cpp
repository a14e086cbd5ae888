#include <gtest/gtest.h>

#include <fstream>
#include <functional>
#include <limits>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "dangermap/error.hpp"
#include "dangermap/io/config_yaml.hpp"
#include "io_test_support.hpp"

namespace dangermap::io {
namespace {

using engine::IntegratorConfig;

// Every field, compared exactly (a round trip must be exact).
void expectEqualConfigs(const IntegratorConfig& a, const IntegratorConfig& b) {
  EXPECT_EQ(a.map.resolution_m, b.map.resolution_m);
  EXPECT_EQ(a.map.alpha, b.map.alpha);
  EXPECT_EQ(a.map.occupied_cost, b.map.occupied_cost);
  EXPECT_EQ(a.map.cost_floor, b.map.cost_floor);
  EXPECT_EQ(a.map.hold_gap_s, b.map.hold_gap_s);
  EXPECT_EQ(a.map.decay_unobserved, b.map.decay_unobserved);
  EXPECT_EQ(a.map.occupied_now_window_s, b.map.occupied_now_window_s);
  const auto &pa = a.preprocess, &pb = b.preprocess;
  EXPECT_EQ(pa.crop.center_base, pb.crop.center_base);
  EXPECT_EQ(pa.crop.radius_m, pb.crop.radius_m);
  EXPECT_EQ(pa.crop.use_box, pb.crop.use_box);
  EXPECT_EQ(pa.crop.box_min, pb.crop.box_min);
  EXPECT_EQ(pa.crop.box_max, pb.crop.box_max);
  EXPECT_EQ(pa.crop.min_range_m, pb.crop.min_range_m);
  EXPECT_EQ(pa.crop.max_range_m, pb.crop.max_range_m);
  EXPECT_EQ(pa.downsample, pb.downsample);
  EXPECT_EQ(pa.downsample_leaf_m, pb.downsample_leaf_m);
  EXPECT_EQ(pa.outlier_stage, pb.outlier_stage);
  EXPECT_EQ(pa.outliers.mean_k, pb.outliers.mean_k);
  EXPECT_EQ(pa.outliers.stddev_mul, pb.outliers.stddev_mul);
  EXPECT_EQ(pa.cropped_points_clear_space, pb.cropped_points_clear_space);
  EXPECT_EQ(a.ray_mode, b.ray_mode);
  EXPECT_EQ(a.backend, b.backend);
  EXPECT_EQ(a.max_range_m, b.max_range_m);
  EXPECT_EQ(a.num_threads, b.num_threads);
  EXPECT_EQ(a.split_single_frames, b.split_single_frames);
  EXPECT_EQ(a.max_cameras, b.max_cameras);
  EXPECT_EQ(a.self_filter, b.self_filter);
  EXPECT_EQ(a.preprocess.flying_pixel_filter, b.preprocess.flying_pixel_filter);
  EXPECT_EQ(a.preprocess.flying_pixel_filter_all_sensors,
            b.preprocess.flying_pixel_filter_all_sensors);
  EXPECT_EQ(a.preprocess.flying_pixel_min_jump_m, b.preprocess.flying_pixel_min_jump_m);
  EXPECT_EQ(a.preprocess.flying_pixel_relative_jump, b.preprocess.flying_pixel_relative_jump);
  EXPECT_EQ(a.self_filter_tolerance_m, b.self_filter_tolerance_m);
}

// Every field different from its default (and valid).
IntegratorConfig nonDefaultConfig() {
  IntegratorConfig c;
  c.map.resolution_m = 0.02;
  c.map.alpha = 0.7f;
  c.map.occupied_cost = 0.95f;
  c.map.cost_floor = 0.001f;
  c.map.hold_gap_s = 1.25;
  c.map.decay_unobserved = true;
  c.map.occupied_now_window_s = 0.1;
  c.preprocess.crop.center_base = Eigen::Vector3f(0.1f, -0.2f, 0.3f);
  c.preprocess.crop.radius_m = 2.5f;
  c.preprocess.crop.use_box = true;
  c.preprocess.crop.box_min = Eigen::Vector3f(-1.0f, -2.0f, 0.0f);
  c.preprocess.crop.box_max = Eigen::Vector3f(1.0f, 2.0f, 1.7f);
  c.preprocess.crop.min_range_m = 0.2f;
  c.preprocess.crop.max_range_m = 4.0f;
  c.preprocess.downsample = false;
  c.preprocess.downsample_leaf_m = 0.03f;
  c.preprocess.outlier_stage = engine::OutlierStage::kBeforeDownsample;
  c.preprocess.outliers.mean_k = 12;
  c.preprocess.outliers.stddev_mul = 1.5;
  c.preprocess.cropped_points_clear_space = false;
  c.preprocess.flying_pixel_filter = false;
  c.preprocess.flying_pixel_filter_all_sensors = true;
  c.preprocess.flying_pixel_min_jump_m = 0.06f;
  c.preprocess.flying_pixel_relative_jump = 0.01f;
  c.ray_mode = engine::RayMode::kExact;
  c.backend = engine::FreeSpaceBackend::kEmbree;
  c.max_range_m = 3.5;
  c.num_threads = 2;
  c.split_single_frames = false;
  c.max_cameras = 4;
  c.self_filter = engine::SelfFilterMode::kRayMask;
  c.self_filter_tolerance_m = 0.035;
  return c;
}

std::string errorOf(const std::string& yaml) {
  try {
    integratorConfigFromYaml(yaml);
  } catch (const Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected dangermap::Error for:\n" << yaml;
  return {};
}

#define EXPECT_CONTAINS(haystack, needle)                          \
  EXPECT_NE(std::string(haystack).find(needle), std::string::npos) \
      << "'" << (needle) << "' not in: " << (haystack)

TEST(ConfigYaml, EmptyDocumentsGiveDefaults) {
  for (const std::string yaml : {"", "\n", "# only a comment\n", "{}", "map:\npreprocess:\n",
                                 "preprocess:\n  crop: {}\n  outliers:\nintegrator: {}\n"}) {
    SCOPED_TRACE(yaml);
    expectEqualConfigs(integratorConfigFromYaml(yaml), IntegratorConfig{});
  }
}

TEST(ConfigYaml, EveryFieldParsed) {
  const IntegratorConfig c = integratorConfigFromYaml(R"(
map:
  resolution_m: 0.02
  alpha: 0.7
  occupied_cost: 0.95
  cost_floor: 0.001
  hold_gap_s: 1.25
  decay_unobserved: true
  occupied_now_window_s: 0.1
preprocess:
  crop:
    center: [0.1, -0.2, 0.3]
    radius_m: 2.5
    use_box: yes
    box_min: [-1, -2, 0]
    box_max:
      - 1
      - 2
      - 1.7
    min_range_m: 0.2
    max_range_m: 4
  downsample: false
  downsample_leaf_m: 0.03
  outlier_stage: before_downsample
  outliers: {mean_k: 12, stddev_mul: 1.5}
  cropped_points_clear_space: false
  flying_pixel_filter: false
  flying_pixel_filter_all_sensors: true
  flying_pixel_min_jump_m: 0.06
  flying_pixel_relative_jump: 0.01
integrator:
  ray_mode: exact
  backend: embree
  max_range_m: 3.5
  num_threads: 2
  split_single_frames: false
  max_cameras: 4
  self_filter: ray_mask
  self_filter_tolerance_m: 0.035
)");
  expectEqualConfigs(c, nonDefaultConfig());
}

TEST(ConfigYaml, PartialSectionsKeepOtherDefaults) {
  const IntegratorConfig c = integratorConfigFromYaml("map:\n  alpha: 0.5\n");
  IntegratorConfig expected;
  expected.map.alpha = 0.5f;
  expectEqualConfigs(c, expected);
}

TEST(ConfigYaml, UnknownKeysRejectedWithTheirPath) {
  EXPECT_CONTAINS(errorOf("map:\n  resolution: 0.1\n"), "map.resolution");
  EXPECT_CONTAINS(errorOf("map:\n  resolution: 0.1\n"), "resolution_m");  // the valid keys
  EXPECT_CONTAINS(errorOf("preprocess:\n  crop:\n    raduis_m: 1\n"), "preprocess.crop.raduis_m");
  EXPECT_CONTAINS(errorOf("preprocess:\n  outliers:\n    k: 3\n"), "preprocess.outliers.k");
  EXPECT_CONTAINS(errorOf("integratr:\n  num_threads: 1\n"), "'integratr'");
  EXPECT_CONTAINS(errorOf("integrator:\n  threads: 1\n"), "integrator.threads");
  EXPECT_CONTAINS(errorOf("map:\n  alpha: 0.3\n  alpha: 0.4\n"), "duplicate key 'map.alpha'");
}

TEST(ConfigYaml, WrongTypesRejectedWithKeyAndValue) {
  std::string msg = errorOf("map:\n  alpha: fast\n");
  EXPECT_CONTAINS(msg, "map.alpha");
  EXPECT_CONTAINS(msg, "fast");
  msg = errorOf("integrator:\n  num_threads: 2.5\n");
  EXPECT_CONTAINS(msg, "integrator.num_threads");
  EXPECT_CONTAINS(msg, "2.5");
  msg = errorOf("preprocess:\n  downsample: maybe\n");
  EXPECT_CONTAINS(msg, "preprocess.downsample");
  EXPECT_CONTAINS(msg, "maybe");
  msg = errorOf("preprocess:\n  crop:\n    center: [1, 2]\n");
  EXPECT_CONTAINS(msg, "preprocess.crop.center");
  EXPECT_CONTAINS(msg, "[1, 2]");
  EXPECT_CONTAINS(errorOf("preprocess:\n  crop:\n    box_min: [1, x, 2]\n"), "'x'");
  EXPECT_CONTAINS(errorOf("map:\n  resolution_m: \"0.1\"\n"), "quoted");
  EXPECT_CONTAINS(errorOf("map:\n  resolution_m:\n"), "map.resolution_m");  // null
  EXPECT_CONTAINS(errorOf("map:\n  resolution_m: [0.1]\n"), "map.resolution_m");
  EXPECT_CONTAINS(errorOf("map: 0.05\n"), "'map' must be a mapping");
  EXPECT_CONTAINS(errorOf("- 1\n- 2\n"), "top level");
  msg = errorOf("integrator:\n  backend: gpu\n");
  EXPECT_CONTAINS(msg, "integrator.backend");
  EXPECT_CONTAINS(msg, "gpu");
  EXPECT_CONTAINS(errorOf("integrator:\n  ray_mode: 1\n"), "integrator.ray_mode");
  EXPECT_CONTAINS(errorOf("preprocess:\n  outlier_stage: early\n"), "early");
  msg = errorOf("integrator:\n  split_single_frames: sometimes\n");
  EXPECT_CONTAINS(msg, "integrator.split_single_frames");
  EXPECT_CONTAINS(msg, "sometimes");
}

TEST(ConfigYaml, InvalidValuesRejectedByValidate) {
  std::string msg = errorOf("map:\n  resolution_m: -1\n");
  EXPECT_CONTAINS(msg, "resolution_m");
  EXPECT_CONTAINS(msg, "-1");
  EXPECT_CONTAINS(errorOf("integrator:\n  max_cameras: 40\n"), "40");
  EXPECT_CONTAINS(errorOf("integrator:\n  self_filter: mesh\n"), "mesh");
  EXPECT_CONTAINS(errorOf("integrator:\n  self_filter_tolerance_m: -1\n"), "-1");
  EXPECT_CONTAINS(errorOf("preprocess:\n  downsample: false\n"), "after_downsample");
}

TEST(ConfigYaml, MalformedYamlRejectedWithLine) {
  EXPECT_CONTAINS(errorOf("map:\n  alpha: [0.3\n"), "line");
}

TEST(ConfigYaml, RoundTripIsExact) {
  for (const IntegratorConfig& c : {IntegratorConfig{}, nonDefaultConfig()}) {
    const std::string yaml = integratorConfigToYaml(c);
    SCOPED_TRACE(yaml);
    expectEqualConfigs(integratorConfigFromYaml(yaml), c);
  }
  // Awkward values: infinity, tiny and long decimals.
  IntegratorConfig c = nonDefaultConfig();
  c.preprocess.crop.max_range_m = std::numeric_limits<float>::infinity();
  c.max_range_m = -std::numeric_limits<double>::infinity();
  c.map.resolution_m = 0.1 + 0.2;  // 0.30000000000000004
  c.map.alpha = 1.0f / 3.0f;
  c.preprocess.crop.center_base = Eigen::Vector3f(1e-30f, -7.0f, 123456.789f);
  expectEqualConfigs(integratorConfigFromYaml(integratorConfigToYaml(c)), c);
}

// Key paths of a YAML file in the block style toYaml and config/dangermap.yaml use.
std::set<std::string> keyPaths(const std::string& yaml) {
  std::set<std::string> paths;
  std::vector<std::string> stack;
  std::istringstream in(yaml);
  for (std::string line; std::getline(in, line);) {
    const std::size_t indent = line.find_first_not_of(' ');
    if (indent == std::string::npos || line[indent] == '#') continue;
    const std::size_t colon = line.find(':', indent);
    if (colon == std::string::npos) continue;
    stack.resize(indent / 2);
    stack.push_back(line.substr(indent, colon - indent));
    std::string p;
    for (const auto& k : stack) p += (p.empty() ? "" : ".") + k;
    paths.insert(p);
  }
  return paths;
}

TEST(ConfigYaml, ShippedDefaultFileEqualsTheDefaults) {
  const std::string file = (test::sourceDir() / "config" / "dangermap.yaml").string();
  expectEqualConfigs(loadIntegratorConfig(file), IntegratorConfig{});
  // It documents every field: the same keys as the writer emits.
  std::ifstream in(file);
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_EQ(keyPaths(text.str()), keyPaths(integratorConfigToYaml(IntegratorConfig{})));
  EXPECT_EQ(keyPaths(text.str()).size(), 37u);  // 32 fields + 5 sections
}

TEST(ConfigYaml, LoadNamesTheFile) {
  const std::string missing = "/nonexistent/dangermap.yaml";
  try {
    loadIntegratorConfig(missing);
    FAIL() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_CONTAINS(e.what(), missing);
  }
}

}  // namespace
}  // namespace dangermap::io
