// dangermap sim experiments: the paper's whole-system experiments (Sec. IV-C, Table II) in the
// simulated workcell; dangermap sim intrusion: sudden intrusions for the reflex alone.

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

#include "commands.hpp"
#include "config_paths.hpp"
#include "dangermap/engine/octomap_mirror.hpp"
#include "dangermap/hw/sim/experiments.hpp"
#include "dangermap/io/config_yaml.hpp"
#include "dangermap/io/json_report.hpp"
#include "dangermap/io/png_image.hpp"
#include "dangermap/io/scenario_yaml.hpp"
#include "flags.hpp"

namespace dangermap::apps {
namespace {

using hw::sim::ExperimentResult;
using hw::sim::MeanStd;

// Table II of the paper (mean, std), seconds.
struct PaperRow {
  const char* name;
  double planning[2], smoothing[2], execution[2];
};
constexpr PaperRow kPaper[] = {
    {"exp1", {0.0183, 0.0099}, {0.0178, 0.0102}, {10.6085, 4.0766}},
    {"exp2", {0.0217, 0.0095}, {0.0130, 0.0089}, {26.6663, 14.7546}},
    {"exp3", {0.0141, 0.0072}, {0.0129, 0.0077}, {8.2952, 4.3454}},
    {"direct", {0.0145, 0.0057}, {0.0006, 0.0002}, {4.994, 0.5421}},
};
const PaperRow* paperRow(const std::string& name) {
  for (const auto& r : kPaper) {
    if (name == r.name) return &r;
  }
  return nullptr;
}

double median(std::vector<float> v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

nlohmann::json meanStd(const std::vector<double>& v) {
  const MeanStd m = MeanStd::of(v);
  return {{"mean", m.mean}, {"std", m.std}, {"n", m.n}};
}

const ExperimentResult* find(const hw::sim::ExperimentsReport& r, const std::string& name) {
  for (const auto& e : r.experiments) {
    if (e.name == name) return &e;
  }
  return nullptr;
}

double meanExecution(const hw::sim::ExperimentsReport& r, const std::string& name) {
  const ExperimentResult* e = find(r, name);
  return e ? MeanStd::of(e->execution_s).mean : std::nan("");
}

nlohmann::json reportJson(const hw::sim::ExperimentsReport& r) {
  nlohmann::json list = nlohmann::json::array();
  for (const auto& e : r.experiments) {
    nlohmann::json j = {
        {"name", e.name},
        {"description", e.description},
        {"planning_s", meanStd(e.planning_s)},
        {"smoothing_s", meanStd(e.smoothing_s)},
        {"execution_s", meanStd(e.execution_s)},
        {"returns_completed", e.returns_completed},
        {"legs_abandoned", e.legs_abandoned},
        {"reflex_activations", e.reflex_activations},
        {"backtracks", e.backtracks},
        {"escapes", e.escapes},
        {"reflex_blocked", e.reflex_blocked},
        {"reflex_blocked_s", e.reflex_blocked_s},
        {"ssm_limited_s", e.ssm_limited_s},
        {"ssm_stopped_s", e.ssm_stopped_s},
        {"replans", e.replans},
        {"plan_failures", e.plan_failures},
        {"contacts", e.contacts},
        {"min_separation_m", std::isfinite(e.min_separation_m) ? nlohmann::json(e.min_separation_m)
                                                               : nlohmann::json(nullptr)},
        {"reflex_check_median_us", median(e.reflex_check_us)},
        {"simulated_s", e.simulated_s},
        {"wall_s", e.wall_s},
        {"frames", e.loop.frames},
        {"maps", e.loop.maps},
        {"render_s", e.loop.render_ms / 1000.0},
        {"integrate_s", e.loop.integrate_ms / 1000.0},
        {"supervisor_s", e.loop.supervisor_ms / 1000.0}};
    if (const PaperRow* p = paperRow(e.name)) {
      j["paper"] = {{"planning_s", {{"mean", p->planning[0]}, {"std", p->planning[1]}}},
                    {"smoothing_s", {{"mean", p->smoothing[0]}, {"std", p->smoothing[1]}}},
                    {"execution_s", {{"mean", p->execution[0]}, {"std", p->execution[1]}}}};
    }
    list.push_back(j);
  }
  const double e1 = meanExecution(r, "exp1"), e2 = meanExecution(r, "exp2"),
               e3 = meanExecution(r, "exp3"), ed = meanExecution(r, "direct");
  const auto num = [](double v) {
    return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr);
  };
  std::uint64_t contacts = 0;
  for (const auto& e : r.experiments) contacts += e.contacts;
  return {{"experiments", list},
          {"returns", r.returns},
          {"seed", r.seed},
          {"a_base", {r.a_base.x(), r.a_base.y(), r.a_base.z()}},
          {"b_base", {r.b_base.x(), r.b_base.y(), r.b_base.z()}},
          {"checks",
           {{"no_contact", contacts == 0},
            {"exp3_lt_exp1_lt_exp2", e3 < e1 && e1 < e2},
            {"exp2_over_exp3", num(e2 / e3)},
            {"exp3_over_direct", num(e3 / ed)},
            {"paper_exp2_over_exp3", 26.6663 / 8.2952},
            {"paper_exp3_over_direct", 8.2952 / 4.994}}}};
}

std::string fmt(const MeanStd& m, int precision) {
  std::ostringstream os;
  os << std::fixed << std::setprecision(precision) << m.mean << " ± " << m.std;
  return os.str();
}

std::string tableMarkdown(const hw::sim::ExperimentsReport& r) {
  std::ostringstream os;
  os << "| experiment | planning s | smoothing s | execution s | paper execution s | reflex | "
        "contacts | min separation m |\n|---|---|---|---|---|---|---|---|\n";
  for (const auto& e : r.experiments) {
    const PaperRow* p = paperRow(e.name);
    os << "| " << e.name << " (" << e.description << ") | " << fmt(MeanStd::of(e.planning_s), 4)
       << " | " << fmt(MeanStd::of(e.smoothing_s), 4) << " | " << fmt(MeanStd::of(e.execution_s), 2)
       << " | ";
    if (p) os << std::fixed << std::setprecision(2) << p->execution[0] << " ± " << p->execution[1];
    os << " | " << e.reflex_activations << " | " << e.contacts << " | ";
    // No obstacle (direct): no separation to report (null in the JSON).
    if (std::isfinite(e.min_separation_m)) {
      os << std::setprecision(3) << e.min_separation_m;
    } else {
      os << "—";
    }
    os << " |\n";
  }
  return os.str();
}

// Front view (looking at the robot from the person's side, +y to the left as the person sees
// it drawn to the right): per experiment the end-effector paths of all returns over the
// highest cost of each (y, z) column of that experiment's final danger map, the paper's Fig. 7.
io::RgbImage frontView(const hw::sim::ExperimentsReport& r, const hw::sim::ExperimentsConfig& cfg) {
  constexpr double kYMin = -0.7, kYMax = 0.7, kZMin = -0.05, kZMax = 0.85;
  constexpr double kScale = 400.0;  // pixels per metre
  const int pw = static_cast<int>((kYMax - kYMin) * kScale);
  const int ph = static_cast<int>((kZMax - kZMin) * kScale);
  const int n = static_cast<int>(r.experiments.size());
  io::RgbImage img(std::max(1, n) * (pw + 10) + 10, ph + 60);
  for (int e = 0; e < n; ++e) {
    const ExperimentResult& ex = r.experiments[static_cast<std::size_t>(e)];
    const int ox = 10 + e * (pw + 10), oy = 10;
    img.fillRect(ox, oy, ox + pw, oy + ph, 250, 250, 250);
    const auto toPx = [&](double y, double z) {
      return Eigen::Vector2i(ox + static_cast<int>((kYMax - y) * kScale),
                             oy + static_cast<int>((kZMax - z) * kScale));
    };
    // Danger map: the highest cost along x of every (y, z) voxel column.
    const double res = ex.resolution_m;
    std::map<std::pair<int, int>, float> column;
    for (const auto& [k, c] : ex.danger) {
      const Eigen::Vector3d p = kernels::keyToPoint(k, res);
      if (p.z() <= 0.05 || p.x() < 0.1 || p.x() > 0.9) continue;
      float& v = column[{k.y, k.z}];
      v = std::max(v, c);
    }
    for (const auto& [yz, c] : column) {
      const Eigen::Vector3d p = kernels::keyToPoint(kernels::VoxelKey{0, yz.first, yz.second}, res);
      const Eigen::Vector2i a = toPx(p.y() + 0.5 * res, p.z() + 0.5 * res);
      const Eigen::Vector2i b = toPx(p.y() - 0.5 * res, p.z() - 0.5 * res);
      const engine::RiskColour col = engine::riskColour(c);
      img.fillRect(std::max(a.x(), ox), std::max(a.y(), oy), std::min(b.x(), ox + pw),
                   std::min(b.y(), oy + ph), col.r, col.g, col.b);
    }
    // Table top and, in exp1, the static box.
    const Eigen::Vector2i t0 = toPx(kYMax, 0.0), t1 = toPx(kYMin, 0.0);
    img.fillRect(t0.x(), t0.y(), t1.x(), t1.y() + 3, 120, 100, 80);
    if (ex.name == "exp1") {
      const auto& b = cfg.static_obstacle;
      const Eigen::Vector3d c = b.T_base_box.translation();
      const Eigen::Vector2i a = toPx(c.y() + 0.5 * b.size_m.y(), c.z() + 0.5 * b.size_m.z());
      const Eigen::Vector2i d = toPx(c.y() - 0.5 * b.size_m.y(), c.z() - 0.5 * b.size_m.z());
      img.fillRect(a.x(), a.y(), d.x(), d.y(), 110, 110, 110);
    }
    // Paths.
    for (std::size_t i = 1; i < ex.tool_path.size(); ++i) {
      const Eigen::Vector3d& p = ex.tool_path[i - 1];
      const Eigen::Vector3d& q = ex.tool_path[i];
      const int steps = 1 + static_cast<int>((q - p).norm() * kScale);
      for (int s = 0; s <= steps; ++s) {
        const Eigen::Vector3d x = p + (q - p) * (static_cast<double>(s) / steps);
        const Eigen::Vector2i px = toPx(x.y(), x.z());
        if (px.x() > ox && px.x() < ox + pw && px.y() > oy && px.y() < oy + ph) {
          img.fillRect(px.x(), px.y(), px.x() + 2, px.y() + 2, 20, 60, 200);
        }
      }
    }
    for (const Eigen::Vector3d& m : {r.a_base, r.b_base}) {
      const Eigen::Vector2i px = toPx(m.y(), m.z());
      img.fillRect(px.x() - 6, px.y() - 6, px.x() + 6, px.y() + 6, 0, 0, 0);
    }
  }
  // Legend: the cost scale 0 → 1.
  for (int x = 10; x < img.width - 10; ++x) {
    const engine::RiskColour col =
        engine::riskColour(static_cast<float>(x - 10) / static_cast<float>(img.width - 21));
    img.fillRect(x, ph + 25, x + 1, ph + 45, col.r, col.g, col.b);
  }
  return img;
}

struct CommonInputs {
  std::string workcell_path, config_path, out_dir, report_path;
  int threads = -1;
  bool quiet = false;
  std::uint64_t seed = 1;
  double round_corners_rad = 0.0;  // TimeParameterizationConfig::blend_deviation_rad
  bool remove_waypoints = false;   // PlannerConfig::remove_waypoints
  bool ssm = false;                // SupervisorConfig::speed_separation.enabled
};

// The flags both commands take, after their own; `in.out_dir` holds the default output
// directory.
void addCommonFlags(Flags& flags, CommonInputs& in) {
  flags.option("--round-corners", "RAD",
               "round the paths' corners within RAD of the path (default 0: stop at them)",
               [&](const std::string& v) { in.round_corners_rad = std::stod(v); });
  flags.toggle("--remove-waypoints",
               "drop the planned paths' inner waypoints that buy no lower cost (default: keep)",
               [&] { in.remove_waypoints = true; });
  flags.toggle("--ssm",
               "limit the paths' speed by ISO/TS 15066 speed and separation monitoring "
               "(default: off, the reflex alone)",
               [&] { in.ssm = true; });
  flags.option("--workcell", "FILE", "workcell YAML (default config/workcells/paper.yaml)",
               [&](const std::string& v) { in.workcell_path = v; });
  flags.option("--threads", "N", "engine worker threads (default: all cores)",
               [&](const std::string& v) { in.threads = std::stoi(v); });
  flags.option("--out", "DIR", "output directory (default " + in.out_dir + ")",
               [&](const std::string& v) { in.out_dir = v; });
  flags.option("--report", "FILE", "JSON report path (default DIR/report.json)",
               [&](const std::string& v) { in.report_path = v; });
  flags.toggle("--quiet", "no progress on stderr", [&] { in.quiet = true; });
}

// --report, else report.json in the output directory.
std::string reportPath(const CommonInputs& in) {
  return in.report_path.empty() ? (std::filesystem::path(in.out_dir) / "report.json").string()
                                : in.report_path;
}

hw::sim::WorkcellConfig loadWorkcell(const CommonInputs& in) {
  const std::string path =
      in.workcell_path.empty() ? shippedConfig("workcells/paper.yaml") : in.workcell_path;
  return io::loadWorkcellConfig(path);
}

}  // namespace

int runSimExperiments(int argc, char** argv) {
  CommonInputs in;
  in.out_dir = "out/experiments";
  hw::sim::ExperimentsConfig cfg;
  std::vector<std::string> names;
  Flags flags("sim experiments",
              "The paper's whole-system experiments (Sec. IV-C, Table II) in the simulated\n"
              "workcell: A->B->A returns between two points in front of the robot with a\n"
              "blocking region between them. exp1: reactive planner, static box on the direct\n"
              "path; exp2: reactive planner, a person reaching into the region at seeded times;\n"
              "exp3: predictive planning + reflex with the identical person; direct: no\n"
              "obstacle. Prints Table II beside the paper's figures and writes report.json,\n"
              "report.md, paths_front.png (the paper's Fig. 7), exp3_danger.ot to --out.");
  flags.option("--returns", "N", "A->B->A returns per experiment (default 15, as the paper)",
               [&](const std::string& v) { cfg.returns = std::stoi(v); });
  flags.list("--experiments", "NAME", "which to run (default: exp1 exp2 exp3 direct)",
             [&](const std::string& v) { names.push_back(v); });
  flags.option("--seed", "N", "person, planner and camera noise seed (default 1)",
               [&](const std::string& v) { in.seed = std::stoull(v); });
  flags.option("--warmup", "S", "simulated seconds of mapping before the first motion (default 30)",
               [&](const std::string& v) { cfg.warmup_s = std::stod(v); });
  flags.option("--leg-timeout", "S",
               "simulated seconds after which a leg is abandoned (default 120)",
               [&](const std::string& v) { cfg.leg_timeout_s = std::stod(v); });
  flags.option("--config", "FILE", "engine YAML (default: built-in = config/dangermap.yaml)",
               [&](const std::string& v) { in.config_path = v; });
  addCommonFlags(flags, in);
  if (!flags.parse(argc, argv, 3)) return 0;
  if (!names.empty()) cfg.experiments = names;
  cfg.seed = in.seed;
  cfg.loop.supervisor.timing.blend_deviation_rad = in.round_corners_rad;
  cfg.loop.supervisor.planning.remove_waypoints = in.remove_waypoints;
  cfg.loop.supervisor.speed_separation.enabled = in.ssm;
  if (!in.config_path.empty()) cfg.loop.integrator = io::loadIntegratorConfig(in.config_path);
  if (in.threads >= 0) cfg.loop.integrator.num_threads = in.threads;
  cfg.loop.caution.keep_away_m = 0.10;
  cfg.validate();
  const hw::sim::WorkcellConfig workcell = loadWorkcell(in);
  std::filesystem::create_directories(in.out_dir);
  const std::filesystem::path out(in.out_dir);
  const std::string report_path = reportPath(in);

  const bool tty = isatty(STDERR_FILENO) != 0;
  const auto t0 = std::chrono::steady_clock::now();
  const auto progress = [&](const std::string& name, int done, int total) {
    if (in.quiet) return;
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::cerr << (tty ? "\r" : "") << "[experiments] " << name << ": " << done << " / " << total
              << " returns, " << std::fixed << std::setprecision(0) << wall << " s wall"
              << (tty ? "   " : "\n") << std::flush;
    if (tty && done == total) std::cerr << "\n";
  };
  const hw::sim::ExperimentsReport r = hw::sim::runExperiments(workcell, cfg, progress);

  const std::string png = (out / "paths_front.png").string();
  io::writePng(png, frontView(r, cfg));
  std::string ot;
  if (const ExperimentResult* e3 = find(r, "exp3")) {
    ot = (out / "exp3_danger.ot").string();
    engine::writeColorOt(e3->danger, e3->resolution_m, ot);
  }
  // The supervisor's state changes of each experiment, for reading a run back.
  for (const auto& e : r.experiments) {
    std::ostringstream csv;
    csv << "t_s,from,to,what\n";
    for (const auto& ev : e.events) {
      csv << std::fixed << std::setprecision(3) << ev.t_s << "," << planners::toString(ev.from)
          << "," << planners::toString(ev.to) << ",\"" << ev.what << "\"\n";
    }
    io::writeFileAtomically((out / (e.name + "_events.csv")).string(), csv.str());
  }
  nlohmann::json j = reportJson(r);
  j["files"] = {{"picture", png}, {"danger_map", ot}};
  const std::string table = tableMarkdown(r);
  std::ostringstream md;
  md << "# dangermap sim experiments\n\n"
     << r.returns << " A→B→A returns per experiment, seed " << r.seed
     << ". Planning and smoothing: wall seconds per planner query; execution: "
     << "simulated seconds per return.\n\n"
     << table << "\n![front view](paths_front.png)\n";
  io::writeFileAtomically((out / "report.md").string(), md.str());
  io::writeJsonReport(report_path, j.dump());

  std::cout << table << "\nchecks: " << j["checks"].dump() << "\n\nwrote " << report_path << ", "
            << (out / "report.md").string() << ", " << png << (ot.empty() ? "" : ", " + ot) << "\n";
  return 0;
}

int runSimIntrusion(int argc, char** argv) {
  CommonInputs in;
  in.out_dir = "out/intrusion";
  hw::sim::IntrusionConfig cfg;
  Flags flags("sim intrusion",
              "Sudden intrusions for the reflex alone: while the arm moves A->B a hand appears\n"
              "from below the table top (hidden from every camera) near the arm at a seeded\n"
              "time and moves straight at the tool. Reports per trial the reflex reaction\n"
              "(first frame showing the hand -> first reflex command), contacts and the\n"
              "minimum separation.");
  flags.option("--trials", "N", "seeded trials (default 20)",
               [&](const std::string& v) { cfg.trials = std::stoi(v); });
  flags.option("--seed", "N", "seed (default 1)",
               [&](const std::string& v) { in.seed = std::stoull(v); });
  addCommonFlags(flags, in);
  if (!flags.parse(argc, argv, 3)) return 0;
  cfg.seed = in.seed;
  cfg.experiment.loop.supervisor.timing.blend_deviation_rad = in.round_corners_rad;
  cfg.experiment.loop.supervisor.planning.remove_waypoints = in.remove_waypoints;
  cfg.experiment.loop.supervisor.speed_separation.enabled = in.ssm;
  if (in.threads >= 0) cfg.experiment.loop.integrator.num_threads = in.threads;
  const hw::sim::WorkcellConfig workcell = loadWorkcell(in);
  std::filesystem::create_directories(in.out_dir);
  const std::string report_path = reportPath(in);
  const auto progress = [&](const std::string&, int done, int total) {
    if (!in.quiet) std::cerr << "[intrusion] " << done << " / " << total << " trials\n";
  };
  const hw::sim::IntrusionReport r = hw::sim::runIntrusion(workcell, cfg, progress);

  nlohmann::json trials = nlohmann::json::array();
  std::uint64_t contacts = 0;
  double min_sep = 1e9, worst_reaction = 0.0;
  int reacted = 0;
  std::map<std::string, int> by_rule, by_move;
  std::cout << "trial  appear s  clearance m  reaction ms  contacts  min separation m  reflex\n";
  for (std::size_t i = 0; i < r.trials.size(); ++i) {
    const auto& t = r.trials[i];
    contacts += t.contacts;
    min_sep = std::min(min_sep, t.min_separation_m);
    if (t.reaction_s >= 0.0) {
      ++reacted;
      worst_reaction = std::max(worst_reaction, t.reaction_s);
    }
    trials.push_back({{"appear_s", t.appear_s},
                      {"appear_clearance_m", t.appear_clearance_m},
                      {"first_frame_s", t.first_frame_s},
                      {"first_reflex_s", t.first_reflex_s},
                      {"reaction_s", t.reaction_s},
                      {"reflex_rule", t.reflex_rule},
                      {"reflex_move", t.reflex_move},
                      {"contacts", t.contacts},
                      {"min_separation_m", t.min_separation_m}});
    if (!t.reflex_rule.empty()) ++by_rule[t.reflex_rule];
    if (!t.reflex_move.empty()) ++by_move[t.reflex_move];
    std::cout << std::setw(5) << i << std::fixed << std::setprecision(3) << std::setw(10)
              << t.appear_s << std::setw(13) << t.appear_clearance_m << std::setw(13)
              << std::setprecision(1) << t.reaction_s * 1000.0 << std::setw(10) << t.contacts
              << std::setw(18) << std::setprecision(3) << t.min_separation_m << "  "
              << (t.reflex_rule.empty() ? "-" : t.reflex_rule + ", " + t.reflex_move) << "\n";
  }
  const nlohmann::json j = {{"trials", trials},
                            {"contacts", contacts},
                            {"reflex_fired", reacted},
                            {"min_separation_m", min_sep},
                            {"max_reaction_s", worst_reaction},
                            {"camera_period_s", r.camera_period_s},
                            {"reaction_bar_s", r.camera_period_s + 0.005},
                            {"reflex_check_median_us", median(r.reflex_check_us)},
                            {"reflex_rules", by_rule},
                            {"reflex_moves", by_move}};
  io::writeJsonReport(report_path, j.dump());
  std::cout << "\n"
            << reacted << " / " << r.trials.size() << " trials reacted, " << contacts
            << " contacts, min separation " << std::setprecision(3) << min_sep
            << " m, slowest reaction " << std::setprecision(1) << worst_reaction * 1000.0
            << " ms (bar: one camera period + 5 ms = " << (r.camera_period_s + 0.005) * 1000.0
            << " ms)\nfirst reflex by rule:";
  for (const auto& [rule, n] : by_rule) std::cout << " " << rule << " " << n;
  std::cout << "; first move:";
  for (const auto& [move, n] : by_move) std::cout << " " << move << " " << n;
  std::cout << "\nwrote " << report_path << "\n";
  return 0;
}

}  // namespace dangermap::apps
