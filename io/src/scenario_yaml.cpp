#include "dangermap/io/scenario_yaml.hpp"

#include <yaml-cpp/yaml.h>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "dangermap/error.hpp"
#include "dangermap/hw/sim/depth_camera.hpp"
#include "file_checks.hpp"

namespace dangermap::io {
namespace {

namespace sim = hw::sim;

std::string render(const YAML::Node& node) {
  if (!node.IsDefined() || node.IsNull()) return "null";
  if (node.IsScalar()) return "'" + node.Scalar() + "'";
  YAML::Emitter out;
  out.SetSeqFormat(YAML::Flow);
  out.SetMapFormat(YAML::Flow);
  out << node;
  return out.c_str();
}

std::string joinPath(const std::string& parent, const std::string& key) {
  return parent.empty() ? key : parent + "." + key;
}

std::string indexPath(const std::string& parent, std::size_t i) {
  return parent + "[" + std::to_string(i) + "]";
}

enum class Range { kAny, kPositive, kNonNegative };

// One YAML mapping of the schema: every key read is recorded and finish() rejects the rest,
// so that a typo cannot be silently ignored. `what` prefixes every message.
class Section {
 public:
  Section(const YAML::Node& node, std::string path, const char* what)
      : path_(std::move(path)), what_(what) {
    if (!node.IsDefined() || node.IsNull()) return;
    if (!node.IsMap()) {
      throw makeError(what_, ": '", path_.empty() ? std::string("<top level>") : path_,
                      "' must be a mapping of keys to values, got ", render(node));
    }
    for (auto it = node.begin(); it != node.end(); ++it) {
      if (!it->first.IsScalar()) {
        throw makeError(what_, ": '", path_,
                        "' has a key that is not a plain name: ", render(it->first));
      }
      const std::string key = it->first.Scalar();
      if (!entries_.emplace(key, it->second).second) {
        throw makeError(what_, ": duplicate key '", joinPath(path_, key), "'");
      }
    }
  }

  const std::string& path() const { return path_; }
  const char* what() const { return what_; }
  bool has(const std::string& key) const { return entries_.count(key) != 0; }
  std::size_t size() const { return entries_.size(); }

  YAML::Node take(const std::string& key) {
    known_.push_back(key);
    auto it = entries_.find(key);
    return it == entries_.end() ? YAML::Node(YAML::NodeType::Undefined) : it->second;
  }

  Section child(const std::string& key) { return Section(take(key), joinPath(path_, key), what_); }

  template <typename T>
  bool read(const std::string& key, T& value, Range range = Range::kAny) {
    const YAML::Node node = take(key);
    if (!node.IsDefined()) return false;
    const std::string path = joinPath(path_, key);
    value = scalarAs<T>(node, path);
    if constexpr (std::is_arithmetic_v<T> && !std::is_same_v<T, bool>) {
      const bool ok = range == Range::kAny ? std::isfinite(static_cast<double>(value))
                      : range == Range::kPositive
                          ? value > 0 && std::isfinite(static_cast<double>(value))
                          : value >= 0 && std::isfinite(static_cast<double>(value));
      if (!ok) {
        throw makeError(what_, ": key '", path, "' must be ",
                        range == Range::kAny        ? "finite"
                        : range == Range::kPositive ? "a finite number > 0"
                                                    : "a finite number >= 0",
                        ", got ", render(node));
      }
    }
    return true;
  }

  // A sequence of exactly n finite numbers.
  bool readNumbers(const std::string& key, double* out, int n) {
    const YAML::Node node = take(key);
    if (!node.IsDefined()) return false;
    const std::string path = joinPath(path_, key);
    if (!node.IsSequence() || static_cast<int>(node.size()) != n) {
      throw makeError(what_, ": key '", path, "' must be a sequence of ", n, " numbers, got ",
                      render(node));
    }
    for (int i = 0; i < n; ++i) {
      out[i] = scalarAs<double>(node[i], indexPath(path, i));
      if (!std::isfinite(out[i])) {
        throw makeError(what_, ": key '", indexPath(path, i), "' must be finite, got ",
                        render(node[i]));
      }
    }
    return true;
  }

  template <int N>
  bool readVector(const std::string& key, Eigen::Matrix<double, N, 1>& v) {
    double tmp[N];
    if (!readNumbers(key, tmp, N)) return false;
    for (int i = 0; i < N; ++i) v[i] = tmp[i];
    return true;
  }

  bool readJoints(const std::string& key, hw::Joint6& q) { return readNumbers(key, q.data(), 6); }

  // [min, max] with 0 <= min <= max (0 < min when `positive`).
  void readInterval(const std::string& key, double& lo, double& hi, bool positive) {
    double v[2] = {lo, hi};
    if (!readNumbers(key, v, 2)) return;
    if (v[0] > v[1] || (positive ? !(v[0] > 0) : v[0] < 0)) {
      throw makeError(what_, ": key '", joinPath(path_, key), "' must be [min, max] with ",
                      positive ? "0 < min" : "0 <= min", " <= max, got [", v[0], ", ", v[1], "]");
    }
    lo = v[0];
    hi = v[1];
  }

  // The items of a sequence under `key` (empty when absent).
  std::vector<std::pair<YAML::Node, std::string>> list(const std::string& key) {
    const YAML::Node node = take(key);
    std::vector<std::pair<YAML::Node, std::string>> items;
    if (!node.IsDefined() || node.IsNull()) return items;
    const std::string path = joinPath(path_, key);
    if (!node.IsSequence()) {
      throw makeError(what_, ": key '", path, "' must be a sequence, got ", render(node));
    }
    for (std::size_t i = 0; i < node.size(); ++i) items.emplace_back(node[i], indexPath(path, i));
    return items;
  }

  void finish() const {
    for (const auto& [key, node] : entries_) {
      bool known = false;
      for (const auto& k : known_) known = known || k == key;
      if (known) continue;
      std::string valid;
      for (const auto& k : known_) valid += (valid.empty() ? "" : ", ") + k;
      throw makeError(what_, ": unknown key '", joinPath(path_, key), "' (valid keys",
                      path_.empty() ? std::string() : " in '" + path_ + "'", ": ", valid, ")");
    }
  }

  template <typename T>
  T scalarAs(const YAML::Node& node, const std::string& path) const {
    const char* type = std::is_same_v<T, bool>       ? "a boolean (true or false)"
                       : std::is_integral_v<T>       ? "an integer"
                       : std::is_floating_point_v<T> ? "a number"
                                                     : "a string";
    if (!node.IsScalar())
      throw makeError(what_, ": key '", path, "' must be ", type, ", got ", render(node));
    if constexpr (std::is_same_v<T, std::string>) {
      return node.Scalar();
    } else {
      if (node.Tag() == "!") {
        throw makeError(what_, ": key '", path, "' must be ", type, ", got the quoted string ",
                        render(node));
      }
      try {
        return node.as<T>();
      } catch (const YAML::Exception&) {
        throw makeError(what_, ": key '", path, "' must be ", type, ", got ", render(node));
      }
    }
  }

 private:
  std::string path_;
  const char* what_;
  std::map<std::string, YAML::Node> entries_;
  std::vector<std::string> known_;
};

YAML::Node parse(const std::string& text, const char* what) {
  try {
    return YAML::Load(text);
  } catch (const YAML::ParserException& e) {
    throw makeError(what, ": not valid YAML at line ", e.mark.line + 1, ", column ",
                    e.mark.column + 1, ": ", e.msg);
  }
}

std::string resolve(const std::string& path, const std::string& base_dir) {
  const std::filesystem::path p(path);
  if (p.is_absolute() || base_dir.empty()) return path;
  return (std::filesystem::path(base_dir) / p).lexically_normal().string();
}

std::string readFile(const std::string& path, const char* what) {
  detail::requireReadableFile(path, what);
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// URDF rpy: R = Rz(yaw) · Ry(pitch) · Rx(roll).
Eigen::Matrix3d rpyRotation(const Eigen::Vector3d& rpy) {
  return (Eigen::AngleAxisd(rpy.z(), Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(rpy.y(), Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(rpy.x(), Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

// POSE: {xyz, rpy} or, with `allow_look_at`, {eye, target, up}.
Eigen::Isometry3d readPose(Section s, bool allow_look_at) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  if (allow_look_at && (s.has("eye") || s.has("target"))) {
    Eigen::Vector3d eye;
    Eigen::Vector3d target;
    Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
    if (!s.readVector<3>("eye", eye) || !s.readVector<3>("target", target)) {
      throw makeError(s.what(), ": '", s.path(), "' needs both eye and target");
    }
    s.readVector<3>("up", up);
    s.finish();
    try {
      return sim::lookAt(eye, target, up);
    } catch (const Error& e) {
      throw makeError(s.what(), ": '", s.path(), "': ", e.what());
    }
  }
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  Eigen::Vector3d rpy = Eigen::Vector3d::Zero();
  s.readVector<3>("xyz", xyz);
  s.readVector<3>("rpy", rpy);
  s.finish();
  T.translation() = xyz;
  T.linear() = rpyRotation(rpy);
  return T;
}

void requireNonEmpty(Section& s, const std::string& key, const std::string& value) {
  if (value.empty()) {
    throw makeError(s.what(), ": key '", joinPath(s.path(), key), "' must not be empty");
  }
}

sim::StaticBox readStaticBox(Section s, bool allow_look_at) {
  sim::StaticBox b;
  s.read("name", b.name);
  if (!s.readVector<3>("size_m", b.size_m)) {
    throw makeError(s.what(), ": '", s.path(), "' needs size_m: [x, y, z]");
  }
  if (!(b.size_m.minCoeff() > 0.0)) {
    throw makeError(s.what(), ": key '", joinPath(s.path(), "size_m"),
                    "' must have three positive edge lengths, got [", b.size_m.transpose(), "]");
  }
  b.T_base_box = readPose(s.child("pose"), allow_look_at);
  s.finish();
  return b;
}

sim::DepthCameraModel cameraModel(Section& s, const std::string& name) {
  if (name == "kinect_v2") return sim::kinectV2();
  if (name == "kinect_v1") return sim::kinectV1();
  if (name == "intel_f200") return sim::intelF200();
  throw makeError(s.what(), ": key '", joinPath(s.path(), "model"), "' must be one of kinect_v2, ",
                  "kinect_v1, intel_f200, got '", name, "'");
}

sim::WorkcellCamera readCamera(Section s) {
  sim::WorkcellCamera c;
  if (!s.read("id", c.id)) throw makeError(s.what(), ": '", s.path(), "' needs an id");
  s.read("name", c.name);
  std::string model;
  if (!s.read("model", model)) throw makeError(s.what(), ": '", s.path(), "' needs a model");
  c.model = cameraModel(s, model);
  s.read("noise", c.model.noise_enabled);
  s.read("rate_hz", c.model.rate_hz, Range::kPositive);
  s.read("phase_s", c.phase_s, Range::kNonNegative);
  const bool fixed = s.has("pose");
  const bool mounted = s.has("mount");
  if (fixed == mounted) {
    throw makeError(s.what(), ": '", s.path(), "' needs exactly one of pose (fixed) and mount");
  }
  if (fixed) c.T_base_cam = readPose(s.child("pose"), true);
  if (mounted) {
    Section m = s.child("mount");
    if (!m.read("link", c.mount_link) || c.mount_link.empty()) {
      throw makeError(s.what(), ": '", m.path(), "' needs a link");
    }
    Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
    Eigen::Vector3d rpy = Eigen::Vector3d::Zero();
    m.readVector<3>("xyz", xyz);
    m.readVector<3>("rpy", rpy);
    m.finish();
    c.T_link_cam.translation() = xyz;
    c.T_link_cam.linear() = rpyRotation(rpy);
  }
  s.finish();
  return c;
}

void readController(Section s, hw::sim::Ur5ControllerConfig& c) {
  s.read("rate_hz", c.rate_hz, Range::kPositive);
  s.read("command_latency_s", c.command_latency_s, Range::kNonNegative);
  s.read("watchdog_timeout_s", c.watchdog_timeout_s, Range::kNonNegative);
  s.read("contact_distance_m", c.contact_distance_m);
  s.read("protective_stop_on_contact", c.protective_stop_on_contact);
  s.readJoints("q_initial_rad", c.q_initial_rad);
  s.finish();
}

sim::WorkcellConfig readWorkcell(Section s, const std::string& base_dir) {
  sim::WorkcellConfig c;
  s.read("name", c.name);
  {
    Section robot = s.child("robot");
    if (!robot.read("urdf", c.urdf_path) || c.urdf_path.empty()) {
      throw makeError(s.what(), ": key 'robot.urdf' must name the robot's URDF file");
    }
    robot.finish();
    c.urdf_path = resolve(c.urdf_path, base_dir);
  }
  s.read("seed", c.seed);
  {
    Section t = s.child("table");
    t.readVector<2>("min_xy", c.table_min_xy);
    t.readVector<2>("max_xy", c.table_max_xy);
    t.read("height_m", c.table_height_m, Range::kPositive);
    t.finish();
    if (!((c.table_max_xy - c.table_min_xy).minCoeff() > 0.0)) {
      throw makeError(s.what(), ": key 'table' needs min_xy < max_xy, got [",
                      c.table_min_xy.transpose(), "] and [", c.table_max_xy.transpose(), "]");
    }
  }
  s.read("floor", c.floor);
  {
    Section w = s.child("back_wall");
    w.read("enabled", c.back_wall);
    w.read("x_m", c.back_wall_x_m);
    w.finish();
  }
  s.read("joint_history_s", c.joint_history_s, Range::kPositive);
  for (const auto& [node, path] : s.list("fixtures")) {
    c.fixtures.push_back(readStaticBox(Section(node, path, s.what()), true));
  }
  readController(s.child("controller"), c.controller);
  for (const auto& [node, path] : s.list("cameras")) {
    c.cameras.push_back(readCamera(Section(node, path, s.what())));
  }
  s.finish();
  return c;
}

sim::HumanArm readHuman(Section s) {
  sim::HumanArm h;
  s.read("name", h.name);
  s.read("forearm_radius_m", h.forearm_radius_m, Range::kPositive);
  s.read("forearm_length_m", h.forearm_length_m, Range::kPositive);
  s.read("hand_radius_m", h.hand_radius_m, Range::kPositive);
  s.read("wrist_offset_m", h.wrist_offset_m, Range::kNonNegative);
  if (s.readVector<3>("elbow_direction", h.elbow_direction_base) &&
      !(h.elbow_direction_base.norm() > 1e-9)) {
    throw makeError(s.what(), ": key '", joinPath(s.path(), "elbow_direction"),
                    "' must be a non-zero vector");
  }
  s.read("loop", h.loop);
  double last_t = -1.0;
  for (const auto& [node, path] : s.list("waypoints")) {
    Section w(node, path, s.what());
    sim::HandWaypoint p;
    if (!w.read("t_s", p.t_s, Range::kNonNegative) || !w.readVector<3>("hand", p.hand_base)) {
      throw makeError(s.what(), ": '", path, "' needs t_s and hand: [x, y, z]");
    }
    if (!(p.t_s > last_t)) {
      throw makeError(s.what(), ": key '", path, ".t_s' must be later than the previous ",
                      "waypoint's ", last_t, ", got ", p.t_s);
    }
    last_t = p.t_s;
    w.finish();
    h.waypoints.push_back(p);
  }
  if (s.has("random_reach")) {
    Section r = s.child("random_reach");
    sim::RandomReach rr;
    r.read("seed", rr.seed);
    r.readVector<3>("rest", rr.rest_base);
    r.readVector<3>("target_min", rr.target_min_base);
    r.readVector<3>("target_max", rr.target_max_base);
    r.readInterval("reach_s", rr.reach_s_min, rr.reach_s_max, true);
    r.readInterval("hold_s", rr.hold_s_min, rr.hold_s_max, false);
    r.readInterval("pause_s", rr.pause_s_min, rr.pause_s_max, false);
    r.finish();
    if ((rr.target_max_base - rr.target_min_base).minCoeff() < 0.0) {
      throw makeError(s.what(), ": key '", r.path(), "' needs target_min <= target_max, got [",
                      rr.target_min_base.transpose(), "] and [", rr.target_max_base.transpose(),
                      "]");
    }
    if (!h.waypoints.empty()) {
      throw makeError(s.what(), ": '", s.path(), "' has both waypoints and random_reach");
    }
    h.random_reach = rr;
  } else if (h.waypoints.empty()) {
    throw makeError(s.what(), ": '", s.path(), "' needs waypoints or random_reach");
  }
  s.finish();
  return h;
}

sim::MotionSegment readSegment(Section s) {
  if (s.size() != 1) {
    throw makeError(s.what(), ": '", s.path(), "' must have exactly one key (hold, joint, ",
                    "cartesian or circle), got ", s.size());
  }
  sim::MotionSegment seg;
  if (s.has("hold")) {
    seg.kind = sim::MotionKind::kHold;
    Section b = s.child("hold");
    b.read("duration_s", seg.duration_s, Range::kPositive);
    b.finish();
  } else if (s.has("joint")) {
    seg.kind = sim::MotionKind::kJoint;
    Section b = s.child("joint");
    if (!b.readJoints("q_rad", seg.q_rad))
      throw makeError(s.what(), ": '", b.path(), "' needs q_rad");
    b.read("duration_s", seg.duration_s, Range::kPositive);
    b.finish();
  } else if (s.has("cartesian")) {
    seg.kind = sim::MotionKind::kCartesian;
    Section b = s.child("cartesian");
    if (!b.has("pose")) throw makeError(s.what(), ": '", b.path(), "' needs a pose");
    seg.T_base_tool = readPose(b.child("pose"), false);
    b.read("duration_s", seg.duration_s, Range::kPositive);
    b.finish();
  } else if (s.has("circle")) {
    seg.kind = sim::MotionKind::kCircle;
    Section b = s.child("circle");
    b.readVector<3>("centre", seg.centre_base);
    if (!b.read("radius_m", seg.radius_m, Range::kPositive)) {
      throw makeError(s.what(), ": '", b.path(), "' needs radius_m");
    }
    if (b.readVector<3>("normal", seg.normal_base) && !(seg.normal_base.norm() > 1e-9)) {
      throw makeError(s.what(), ": key '", joinPath(b.path(), "normal"), "' must be non-zero");
    }
    if (!b.read("period_s", seg.period_s, Range::kPositive)) {
      throw makeError(s.what(), ": '", b.path(), "' needs period_s");
    }
    b.read("turns", seg.turns, Range::kPositive);
    b.read("start_angle_rad", seg.start_angle_rad);
    b.read("approach_s", seg.approach_s, Range::kNonNegative);
    if (b.read("direction", seg.direction) && (seg.direction < -1 || seg.direction > 1)) {
      throw makeError(s.what(), ": key '", joinPath(b.path(), "direction"),
                      "' must be -1 (clockwise), 0 (either) or 1 (counter-clockwise), got ",
                      seg.direction);
    }
    b.finish();
  } else {
    s.finish();  // names the unknown key
  }
  return seg;
}

sim::Scenario readScenario(Section s, const std::string& base_dir) {
  sim::Scenario sc;
  s.read("name", sc.name);
  if (s.read("workcell", sc.workcell_path)) {
    requireNonEmpty(s, "workcell", sc.workcell_path);
    sc.workcell_path = resolve(sc.workcell_path, base_dir);
  }
  s.read("duration_s", sc.duration_s, Range::kNonNegative);
  {
    const YAML::Node cams = s.take("cameras");
    if (cams.IsDefined() && !cams.IsNull()) {
      if (!cams.IsSequence()) {
        throw makeError(s.what(), ": key 'cameras' must be a sequence of camera ids, got ",
                        render(cams));
      }
      for (std::size_t i = 0; i < cams.size(); ++i) {
        sc.active_cameras.push_back(s.scalarAs<int>(cams[i], indexPath("cameras", i)));
      }
    }
  }
  {
    Section o = s.child("obstacles");
    for (const auto& [node, path] : o.list("attached_boxes")) {
      Section b(node, path, s.what());
      sim::AttachedBox a;
      b.read("name", a.name);
      if (!b.read("link", a.link) || a.link.empty()) {
        throw makeError(s.what(), ": '", path, "' needs the link it hangs from");
      }
      if (!b.readVector<3>("size_m", a.size_m))
        throw makeError(s.what(), ": '", path, "' needs size_m");
      if (!(a.size_m.minCoeff() > 0.0)) {
        throw makeError(s.what(), ": key '", path,
                        ".size_m' must have three positive edge lengths, got [",
                        a.size_m.transpose(), "]");
      }
      a.T_link_box = readPose(b.child("pose"), false);
      b.finish();
      sc.attached_boxes.push_back(a);
    }
    for (const auto& [node, path] : o.list("static_boxes")) {
      sc.static_boxes.push_back(readStaticBox(Section(node, path, s.what()), true));
    }
    for (const auto& [node, path] : o.list("humans")) {
      sc.humans.push_back(readHuman(Section(node, path, s.what())));
    }
    o.finish();
  }
  {
    Section m = s.child("motion");
    sim::MotionScript& ms = sc.motion;
    if (m.read("repetitions", ms.repetitions) && ms.repetitions < 1) {
      throw makeError(s.what(), ": key 'motion.repetitions' must be >= 1, got ", ms.repetitions);
    }
    if (m.read("speed_fraction", ms.speed_fraction, Range::kPositive) && ms.speed_fraction > 1.0) {
      throw makeError(s.what(), ": key 'motion.speed_fraction' must be in (0, 1], got ",
                      ms.speed_fraction);
    }
    if (m.read("accel_fraction", ms.accel_fraction, Range::kPositive) && ms.accel_fraction > 1.0) {
      throw makeError(s.what(), ": key 'motion.accel_fraction' must be in (0, 1], got ",
                      ms.accel_fraction);
    }
    m.read("position_gain_per_s", ms.position_gain_per_s, Range::kNonNegative);
    m.read("sample_period_s", ms.sample_period_s, Range::kPositive);
    for (const auto& [node, path] : m.list("segments")) {
      ms.segments.push_back(readSegment(Section(node, path, s.what())));
    }
    m.finish();
  }
  s.finish();
  return sc;
}

std::string directoryOf(const std::string& path) {
  const std::filesystem::path parent = std::filesystem::path(path).parent_path();
  return parent.empty() ? std::string(".") : parent.string();
}

}  // namespace

hw::sim::WorkcellConfig workcellConfigFromYaml(const std::string& yaml_text,
                                               const std::string& base_dir) {
  const YAML::Node root = parse(yaml_text, "workcell");
  sim::WorkcellConfig c = readWorkcell(Section(root, "", "workcell"), base_dir);
  try {
    c.validate();
  } catch (const Error& e) {
    throw makeError("workcell: ", e.what());
  }
  return c;
}

hw::sim::WorkcellConfig loadWorkcellConfig(const std::string& yaml_path) {
  const std::string text = readFile(yaml_path, "workcell");
  try {
    return workcellConfigFromYaml(text, directoryOf(yaml_path));
  } catch (const Error& e) {
    throw makeError("'", yaml_path, "': ", e.what());
  }
}

hw::sim::Scenario scenarioFromYaml(const std::string& yaml_text, const std::string& base_dir) {
  const YAML::Node root = parse(yaml_text, "scenario");
  sim::Scenario sc = readScenario(Section(root, "", "scenario"), base_dir);
  try {
    sc.validate();
  } catch (const Error& e) {
    throw makeError("scenario: ", e.what());
  }
  return sc;
}

hw::sim::Scenario loadScenario(const std::string& yaml_path) {
  const std::string text = readFile(yaml_path, "scenario");
  try {
    return scenarioFromYaml(text, directoryOf(yaml_path));
  } catch (const Error& e) {
    throw makeError("'", yaml_path, "': ", e.what());
  }
}

}  // namespace dangermap::io
