// dangermap map: integrates a sequence of PCD/PLY files, or the built-in simulated rig, and
// writes the danger map as OctoMap files plus a JSON summary.

#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>

#include "commands.hpp"
#include "dangermap/engine/integrator.hpp"
#include "dangermap/engine/octomap_mirror.hpp"
#include "dangermap/hw/sim/rig.hpp"
#include "dangermap/io/config_yaml.hpp"
#include "dangermap/io/json_report.hpp"
#include "dangermap/io/point_cloud_files.hpp"
#include "flags.hpp"

namespace dangermap::apps {
namespace {

using Clock = std::chrono::steady_clock;

struct MapOptions {
  std::vector<std::string> files;
  double sim_seconds = 10.0;
  double file_period_s = 1.0 / 15.0;
  std::string config_path;
  std::string out_dir = "out/map";
  std::uint64_t seed = 0;
  int threads = -1;
  std::string mode, backend;
  bool quiet = false;
};

struct CameraTotals {
  std::size_t frames = 0;
  std::size_t points = 0;
  double ms = 0.0;
  std::vector<double> ms_list;
};

}  // namespace

int runMap(int argc, char** argv) {
  MapOptions o;
  Flags flags(
      "map",
      "Integrates depth frames into a danger map (paper Sec. III-C to III-F): crop,\n"
      "outlier removal, downsampling, occupied and free space, Eq. 1 decay. Input is a\n"
      "sequence of PCD/PLY files (one camera, stamps spaced by --period) or, by default,\n"
      "the built-in simulated rig of the paper (two Kinect V2, a Kinect V1, an F200) for\n"
      "--sim-seconds. Output in --out: danger.ot (ColorOcTree coloured by risk, for\n"
      "octovis), danger_full.ot (OcTree, occupancy = cost), occupied_now.bt, summary.json.");
  flags.list("--pcd", "FILE", "PCD or PLY files to integrate, in order (VIEWPOINT = camera pose)",
             [&](const std::string& v) { o.files.push_back(v); });
  flags.option("--period", "S", "seconds between consecutive files (default 1/15)",
               [&](const std::string& v) { o.file_period_s = std::stod(v); });
  flags.option("--sim-seconds", "S", "simulated seconds of the built-in rig (default 10)",
               [&](const std::string& v) { o.sim_seconds = std::stod(v); });
  flags.option("--seed", "N", "seed of the simulated rig's noise (default 0)",
               [&](const std::string& v) { o.seed = std::stoull(v); });
  flags.option("--config", "FILE",
               "YAML configuration (default: built-in, = config/dangermap.yaml)",
               [&](const std::string& v) { o.config_path = v; });
  flags.option("--threads", "N", "worker threads (default: the config's, 0 = all cores)",
               [&](const std::string& v) { o.threads = std::stoi(v); });
  flags.option("--mode", "M", "ray mode: exact or discretized (overrides the config)",
               [&](const std::string& v) { o.mode = v; });
  flags.option("--backend", "B", "free space: auto, dda, embree, projective (overrides config)",
               [&](const std::string& v) { o.backend = v; });
  flags.option("--out", "DIR", "output directory (default out/map)",
               [&](const std::string& v) { o.out_dir = v; });
  flags.toggle("--quiet", "no progress on stderr", [&] { o.quiet = true; });
  if (!flags.parse(argc, argv, 2)) return 0;
  if (!(o.sim_seconds > 0.0)) throw makeError("--sim-seconds must be > 0, got ", o.sim_seconds);
  if (!(o.file_period_s > 0.0)) throw makeError("--period must be > 0, got ", o.file_period_s);

  engine::IntegratorConfig cfg;
  if (!o.config_path.empty()) cfg = io::loadIntegratorConfig(o.config_path);
  if (o.threads >= 0) cfg.num_threads = o.threads;
  if (!o.mode.empty()) cfg.ray_mode = engine::parseRayMode(o.mode);
  if (!o.backend.empty()) cfg.backend = engine::parseBackend(o.backend);
  cfg.validate();

  std::filesystem::create_directories(o.out_dir);
  engine::Integrator integ(cfg);
  engine::OctomapMirror mirror(integ.map());
  std::map<int, CameraTotals> cams;
  std::map<std::string, std::size_t> statuses;
  const auto t_start = Clock::now();
  double simulated_s = 0.0;
  std::size_t frames_total = 0;

  auto account = [&](const kernels::Frame& f, const engine::FrameStats& st) {
    auto& c = cams[f.camera_id];
    ++c.frames;
    c.points += f.points.size();
    c.ms += st.total_ms;
    c.ms_list.push_back(st.total_ms);
    ++statuses[engine::toString(st.status)];
    ++frames_total;
  };
  // Progress: a rewritten line on a terminal, one line per second of input otherwise.
  const bool tty = isatty(STDERR_FILENO) != 0;
  double last_line = -1.0;
  auto progress = [&](double t, double total) {
    if (o.quiet) return;
    if (!tty && t - last_line < 1.0 && t < total) return;
    last_line = t;
    const double wall = std::chrono::duration<double>(Clock::now() - t_start).count();
    std::cerr << (tty ? "\r" : "") << "[map] " << std::fixed << std::setprecision(1) << t << " / "
              << total << " s, " << frames_total << " frames, " << integ.map().costedCount()
              << " costed voxels, " << std::setprecision(2) << wall << " s wall"
              << (tty ? "" : "\n") << std::flush;
  };

  if (!o.files.empty()) {
    for (std::size_t i = 0; i < o.files.size(); ++i) {
      kernels::Frame f = io::readPointCloud(o.files[i]);
      f.camera_id = 0;
      f.stamp_s = static_cast<double>(i) * o.file_period_s;
      account(f, integ.integrate(f));
      mirror.sync();
      simulated_s = f.stamp_s;
      progress(static_cast<double>(i + 1), static_cast<double>(o.files.size()));
    }
  } else {
    auto rig = hw::sim::SimulatedRig::paper(o.seed);
    std::vector<kernels::Frame> frames;
    const double step = 0.1;
    for (double t = 0.0; t < o.sim_seconds + 1e-9; t += step) {
      rig.framesUntil(std::min(t, o.sim_seconds), frames);
      for (const auto& f : frames) account(f, integ.integrate(f));
      mirror.sync();
      simulated_s = std::min(t, o.sim_seconds);
      progress(simulated_s, o.sim_seconds);
    }
  }
  if (!o.quiet && tty) std::cerr << "\n";
  const double wall_s = std::chrono::duration<double>(Clock::now() - t_start).count();

  const std::string ot = o.out_dir + "/danger.ot";
  const std::string full = o.out_dir + "/danger_full.ot";
  const std::string bt = o.out_dir + "/occupied_now.bt";
  mirror.writeColorOt(ot);
  mirror.writeDangerOt(full);
  mirror.writeOccupiedNowBt(bt);

  nlohmann::json j;
  j["input"] = o.files.empty() ? "simulated_rig" : "files";
  j["simulated_s"] = simulated_s;
  j["wall_s"] = wall_s;
  j["frames"] = frames_total;
  j["frame_status"] = statuses;
  j["costed_voxels"] = integ.map().costedCount();
  j["occupied_now_voxels"] = integ.map().occupiedNowKeys().size();
  j["blocks"] = integ.map().blockCount();
  j["map_bytes"] = integ.map().memoryBytes();
  j["resolution_m"] = cfg.map.resolution_m;
  j["ray_mode"] = engine::toString(cfg.ray_mode);
  j["backend"] = engine::toString(cfg.backend);
  const auto& cnt = integ.counters();
  j["points"] = {{"in", cnt.points_in},
                 {"non_finite", cnt.points_non_finite},
                 {"out_of_range", cnt.points_out_of_range}};
  nlohmann::json cj = nlohmann::json::array();
  for (auto& [id, c] : cams) {
    std::sort(c.ms_list.begin(), c.ms_list.end());
    cj.push_back({{"camera_id", id},
                  {"frames", c.frames},
                  {"points", c.points},
                  {"mean_ms", c.frames ? c.ms / c.frames : 0.0},
                  {"median_ms", c.ms_list.empty() ? 0.0 : c.ms_list[c.ms_list.size() / 2]}});
  }
  j["cameras"] = cj;
  j["files"] = {{"color_ot", ot}, {"danger_ot", full}, {"occupied_now_bt", bt}};
  io::writeJsonReport(o.out_dir + "/summary.json", j.dump());

  std::cout << "dangermap map: " << frames_total << " frames over " << simulated_s << " s in "
            << std::setprecision(3) << wall_s << " s wall; " << integ.map().costedCount()
            << " costed voxels\n"
            << "  wrote " << ot << ", " << full << ", " << bt << ", " << o.out_dir
            << "/summary.json\n";
  return 0;
}

}  // namespace dangermap::apps
