// dangermap sim danger-map-test: the paper's danger-map construction test (Sec. IV-B) in the
// simulated workcell, through cameras, self-filter and engine; writes the averaged map, a
// picture of it and a JSON report.

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "config_paths.hpp"
#include "dangermap/engine/octomap_mirror.hpp"
#include "dangermap/hw/sim/danger_map_test.hpp"
#include "dangermap/io/config_yaml.hpp"
#include "dangermap/io/json_report.hpp"
#include "dangermap/io/png_image.hpp"
#include "dangermap/io/scenario_yaml.hpp"
#include "flags.hpp"

namespace dangermap::apps {
namespace {

// Top view of the averaged map: each (x, y) column shows its highest averaged cost in the
// paper's colours (green → orange → red), the three paths as grey circles, the base black.
io::RgbImage topView(const hw::sim::DangerMapTestResult& r, const hw::sim::DangerMapTestConfig& c) {
  constexpr double kHalf = 0.8;  // metres shown around the base
  constexpr int kPx = 12;        // pixels per voxel
  const double res = r.resolution_m;
  const int cells = static_cast<int>(std::ceil(2 * kHalf / res));
  io::RgbImage img(cells * kPx, cells * kPx + 40);
  std::vector<float> top(static_cast<std::size_t>(cells) * cells, 0.0f);
  for (const auto& [k, avg] : r.averaged) {
    const Eigen::Vector3d p = kernels::keyToPoint(k, res);
    if (p.z() <= c.min_z_m) continue;
    const int ix = static_cast<int>(std::floor((p.x() + kHalf) / res));
    const int iy = static_cast<int>(std::floor((kHalf - p.y()) / res));  // +y up in the picture
    if (ix < 0 || iy < 0 || ix >= cells || iy >= cells) continue;
    float& t = top[static_cast<std::size_t>(iy) * cells + ix];
    t = std::max(t, avg);
  }
  for (int iy = 0; iy < cells; ++iy) {
    for (int ix = 0; ix < cells; ++ix) {
      const float v = top[static_cast<std::size_t>(iy) * cells + ix];
      if (v <= 0.0f) continue;
      const engine::RiskColour col = engine::riskColour(v);
      img.fillRect(ix * kPx + 1, iy * kPx + 1, (ix + 1) * kPx - 1, (iy + 1) * kPx - 1, col.r, col.g,
                   col.b);
    }
  }
  const double scale = kPx / res;
  auto toPx = [&](double x, double y) {
    return Eigen::Vector2i(static_cast<int>((x + kHalf) * scale),
                           static_cast<int>((kHalf - y) * scale));
  };
  for (const double radius : c.ring_radii_m) {
    for (int a = 0; a < 2000; ++a) {
      const double th = 2 * M_PI * a / 2000;
      const Eigen::Vector2i q = toPx(c.ring_centre_xy.x() + radius * std::cos(th),
                                     c.ring_centre_xy.y() + radius * std::sin(th));
      img.set(q.x(), q.y(), 90, 90, 90);
    }
  }
  const Eigen::Vector2i base = toPx(0, 0);
  img.fillRect(base.x() - 4, base.y() - 4, base.x() + 4, base.y() + 4, 0, 0, 0);
  // Legend: the colour scale from 0 to 1 along the bottom.
  for (int x = 0; x < img.width; ++x) {
    const engine::RiskColour col = engine::riskColour(static_cast<float>(x) / (img.width - 1));
    img.fillRect(x, cells * kPx + 12, x + 1, cells * kPx + 32, col.r, col.g, col.b);
  }
  return img;
}

nlohmann::json ringJson(const hw::sim::RingSummary& ring) {
  return {{"name", ring.name},
          {"radius_m", ring.radius_m},
          {"voxels", ring.voxels},
          {"mean_cost", ring.mean_cost},
          {"band_share",
           {{"0-0.2", ring.band_share[0]},
            {"0.2-0.5", ring.band_share[1]},
            {"0.5-1.0", ring.band_share[2]}}}};
}

nlohmann::json report(const hw::sim::DangerMapTestResult& r,
                      const hw::sim::DangerMapTestConfig& c) {
  const bool swept = c.membership == hw::sim::RingMembership::kSweptFootprint;
  nlohmann::json rings = nlohmann::json::array();
  for (const auto& ring : r.rings) rings.push_back(ringJson(ring));
  nlohmann::json nearest = nlohmann::json::array();
  for (const auto& ring : r.rings_nearest_radius) nearest.push_back(ringJson(ring));
  const bool ordered = r.rings.size() == 3 && r.rings[0].mean_cost > r.rings[1].mean_cost &&
                       r.rings[1].mean_cost > r.rings[2].mean_cost;
  return {{"rings", rings},
          {"ring_membership", swept ? "swept_footprint" : "nearest_radius"},
          {"rings_ordered_inner_middle_outer", ordered},
          {"shared", ringJson(r.shared)},
          {"off_path", ringJson(r.off_path)},
          {"rings_nearest_radius", nearest},
          {"paper_bands", {{"inner", "0.5-1.0"}, {"middle", "0.2-0.5"}, {"outer", "0-0.2"}}},
          {"repetitions", r.repetitions},
          {"simulated_s", r.simulated_s},
          {"wall_s", r.wall_s},
          {"realtime_factor", r.wall_s > 0 ? r.simulated_s / r.wall_s : 0.0},
          {"frames", r.frames},
          {"frames_empty", r.frames_empty},
          {"frames_integrated", r.frames_integrated},
          {"points_self_filtered", r.points_self_filtered},
          {"cost_samples", r.samples},
          {"averaged_voxels", r.averaged.size()},
          {"integrate_s", r.integrate_ms / 1000.0},
          {"simulate_and_render_s", r.render_ms / 1000.0}};
}

}  // namespace

int runSimDangerMapTest(int argc, char** argv) {
  std::string scenario_path, config_path, report_path, out_dir = "out/danger_map_test";
  int repetitions = 20;
  double max_seconds = 0.0;
  int threads = -1;
  bool quiet = false;
  Flags flags("sim danger-map-test",
              "The paper's danger-map construction test (Sec. IV-B) in the simulated workcell:\n"
              "a 10 cm x 20 cm object on the end effector runs three near-circular paths\n"
              "(radius 0.20, 0.32, 0.46 m; 9.1, 14.69, 21.06 s) one after another, seen by the\n"
              "four cameras, self-filtered and mapped with alpha = 0.3. Every voxel's cost is\n"
              "averaged over the run and summarised per ring in the paper's bands. Writes\n"
              "averaged_danger.ot (ColorOcTree), averaged_danger.png (top view) and\n"
              "report.json to --out.");
  flags.option("--repetitions", "N", "times the three paths run (default 20, as the paper)",
               [&](const std::string& v) { repetitions = std::stoi(v); });
  flags.option("--seconds", "S", "stop after S simulated seconds (default: the whole run)",
               [&](const std::string& v) { max_seconds = std::stod(v); });
  flags.option("--scenario", "FILE",
               "scenario YAML (default config/scenarios/danger_map_test.yaml)",
               [&](const std::string& v) { scenario_path = v; });
  flags.option("--config", "FILE", "engine YAML (default: built-in = config/dangermap.yaml)",
               [&](const std::string& v) { config_path = v; });
  flags.option("--threads", "N", "worker threads (default: all cores)",
               [&](const std::string& v) { threads = std::stoi(v); });
  flags.option("--out", "DIR", "output directory (default out/danger_map_test)",
               [&](const std::string& v) { out_dir = v; });
  flags.option("--report", "FILE", "JSON report path (default DIR/report.json)",
               [&](const std::string& v) { report_path = v; });
  flags.toggle("--quiet", "no progress on stderr", [&] { quiet = true; });
  if (!flags.parse(argc, argv, 3)) return 0;
  if (repetitions < 1) throw makeError("--repetitions must be >= 1, got ", repetitions);
  if (max_seconds < 0.0) throw makeError("--seconds must be >= 0, got ", max_seconds);

  if (scenario_path.empty()) scenario_path = shippedConfig("scenarios/danger_map_test.yaml");
  const hw::sim::Scenario scenario = io::loadScenario(scenario_path);
  if (scenario.workcell_path.empty()) {
    throw makeError("scenario '", scenario_path, "' names no workcell");
  }
  const hw::sim::WorkcellConfig workcell = io::loadWorkcellConfig(scenario.workcell_path);
  hw::sim::DangerMapTestConfig cfg;
  if (!config_path.empty()) cfg.integrator = io::loadIntegratorConfig(config_path);
  if (threads >= 0) cfg.integrator.num_threads = threads;
  std::filesystem::create_directories(out_dir);
  if (report_path.empty()) report_path = (std::filesystem::path(out_dir) / "report.json").string();

  const bool tty = isatty(STDERR_FILENO) != 0;
  const auto t0 = std::chrono::steady_clock::now();
  const auto progress = [&](double done, double total) {
    if (quiet) return;
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::cerr << (tty ? "\r" : "") << "[danger-map-test] " << std::fixed << std::setprecision(1)
              << done << " / " << total << " simulated s, " << wall << " s wall ("
              << std::setprecision(2) << (wall > 0 ? done / wall : 0.0) << "x real time)"
              << (tty ? "" : "\n") << std::flush;
  };
  const hw::sim::DangerMapTestResult r =
      hw::sim::runDangerMapTest(workcell, scenario, cfg, repetitions, max_seconds, progress);
  if (!quiet && tty) std::cerr << "\n";

  const std::string ot = (std::filesystem::path(out_dir) / "averaged_danger.ot").string();
  const std::string png = (std::filesystem::path(out_dir) / "averaged_danger.png").string();
  engine::writeColorOt(r.averaged, r.resolution_m, ot);
  io::writePng(png, topView(r, cfg));
  nlohmann::json j = report(r, cfg);
  j["files"] = {{"map", ot}, {"picture", png}, {"scenario", scenario_path}};
  io::writeJsonReport(report_path, j.dump());

  std::cout << "danger-map test: " << r.repetitions << " repetitions, " << std::fixed
            << std::setprecision(1) << r.simulated_s << " simulated s in " << r.wall_s
            << " s wall (" << std::setprecision(2) << r.simulated_s / r.wall_s << "x real time), "
            << r.frames_integrated << " frames integrated (" << r.frames_empty
            << " without a valid pixel)\n\n"
            << "ring    radius  voxels  mean cost   0-0.2  0.2-0.5  0.5-1.0   paper band\n";
  const char* paper[3] = {"0.5-1.0", "0.2-0.5", "0-0.2"};
  for (std::size_t i = 0; i < r.rings.size(); ++i) {
    const auto& g = r.rings[i];
    std::cout << std::left << std::setw(8) << g.name << std::right << std::setw(6)
              << std::setprecision(2) << g.radius_m << std::setw(8) << g.voxels << std::setw(11)
              << std::setprecision(3) << g.mean_cost << std::setw(8) << g.band_share[0]
              << std::setw(9) << g.band_share[1] << std::setw(9) << g.band_share[2] << "   "
              << paper[i] << "\n";
  }
  if (cfg.membership == hw::sim::RingMembership::kSweptFootprint) {
    std::cout << "(rings: voxels the object swept on that circle only; swept by several motions:\n"
              << " " << r.shared.voxels << " voxels, mean " << std::setprecision(3)
              << r.shared.mean_cost << "; never swept: " << r.off_path.voxels << " voxels, mean "
              << r.off_path.mean_cost << ". By nearest radius:";
    for (const auto& g : r.rings_nearest_radius) {
      std::cout << " " << g.name << " " << g.mean_cost;
    }
    std::cout << ")\n";
  }
  std::cout << "\nwrote " << ot << ", " << png << ", " << report_path << "\n";
  return 0;
}

}  // namespace dangermap::apps
