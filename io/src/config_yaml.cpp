#include "dangermap/io/config_yaml.hpp"

#include <yaml-cpp/yaml.h>

#include <charconv>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "dangermap/error.hpp"

namespace dangermap::io {
namespace {

// A node rendered on one line for an error message.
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

// One YAML mapping of the schema. Every key the code asks for is recorded; finish()
// rejects the keys nobody asked for, so that a typo cannot be silently ignored.
class Section {
 public:
  Section(const YAML::Node& node, std::string path) : path_(std::move(path)) {
    if (!node.IsDefined() || node.IsNull()) return;  // an empty section: all defaults
    if (!node.IsMap()) {
      throw makeError("config: '", path_.empty() ? std::string("<top level>") : path_,
                      "' must be a mapping of keys to values, got ", render(node));
    }
    for (auto it = node.begin(); it != node.end(); ++it) {
      if (!it->first.IsScalar()) {
        throw makeError("config: '", path_,
                        "' has a key that is not a plain name: ", render(it->first));
      }
      const std::string key = it->first.Scalar();
      if (!entries_.emplace(key, it->second).second) {
        throw makeError("config: duplicate key '", joinPath(path_, key), "'");
      }
    }
  }

  // The value of `key`, or an undefined node when it is absent.
  YAML::Node take(const std::string& key) {
    known_.push_back(key);
    auto it = entries_.find(key);
    return it == entries_.end() ? YAML::Node(YAML::NodeType::Undefined) : it->second;
  }

  Section child(const std::string& key) { return Section(take(key), joinPath(path_, key)); }

  template <typename T>
  void read(const std::string& key, T& value) {
    const YAML::Node node = take(key);
    if (node.IsDefined()) value = scalarAs<T>(node, joinPath(path_, key));
  }

  void readVector(const std::string& key, Eigen::Vector3f& value) {
    const YAML::Node node = take(key);
    if (!node.IsDefined()) return;
    const std::string path = joinPath(path_, key);
    if (!node.IsSequence() || node.size() != 3) {
      throw makeError("config: key '", path, "' must be a sequence of 3 numbers [x, y, z], got ",
                      render(node));
    }
    Eigen::Vector3f v;
    for (int i = 0; i < 3; ++i) v[i] = scalarAs<float>(node[i], path);
    value = v;
  }

  template <typename Enum, typename Parse>
  void readEnum(const std::string& key, Enum& value, Parse parse) {
    const YAML::Node node = take(key);
    if (!node.IsDefined()) return;
    const std::string path = joinPath(path_, key);
    const std::string name = scalarAs<std::string>(node, path);
    try {
      value = parse(name);
    } catch (const Error& e) {
      throw makeError("config: key '", path, "': ", e.what());
    }
  }

  void finish() const {
    for (const auto& [key, node] : entries_) {
      bool known = false;
      for (const auto& k : known_) known = known || k == key;
      if (known) continue;
      std::string valid;
      for (const auto& k : known_) valid += (valid.empty() ? "" : ", ") + k;
      throw makeError("config: unknown key '", joinPath(path_, key), "' (valid keys",
                      path_.empty() ? std::string() : " in '" + path_ + "'", ": ", valid, ")");
    }
  }

 private:
  template <typename T>
  static const char* typeName() {
    if constexpr (std::is_same_v<T, bool>) {
      return "a boolean (true or false)";
    } else if constexpr (std::is_integral_v<T>) {
      return "an integer";
    } else if constexpr (std::is_floating_point_v<T>) {
      return "a number";
    } else {
      return "a string";
    }
  }

  template <typename T>
  static T scalarAs(const YAML::Node& node, const std::string& path) {
    if (!node.IsScalar()) {
      throw makeError("config: key '", path, "' must be ", typeName<T>(), ", got ", render(node));
    }
    if constexpr (std::is_same_v<T, std::string>) {
      return node.Scalar();
    } else {
      // A quoted scalar ("0.5") is a string in YAML, not a number.
      if (node.Tag() == "!") {
        throw makeError("config: key '", path, "' must be ", typeName<T>(),
                        ", got the quoted string ", render(node));
      }
      try {
        return node.as<T>();
      } catch (const YAML::Exception&) {
        throw makeError("config: key '", path, "' must be ", typeName<T>(), ", got ", render(node));
      }
    }
  }

  std::string path_;
  std::map<std::string, YAML::Node> entries_;
  std::vector<std::string> known_;
};

void readMap(Section s, engine::MapConfig& c) {
  s.read("resolution_m", c.resolution_m);
  s.read("alpha", c.alpha);
  s.read("occupied_cost", c.occupied_cost);
  s.read("cost_floor", c.cost_floor);
  s.read("hold_gap_s", c.hold_gap_s);
  s.read("decay_unobserved", c.decay_unobserved);
  s.read("occupied_now_window_s", c.occupied_now_window_s);
  s.finish();
}

void readCrop(Section s, kernels::CropParams& c) {
  s.readVector("center", c.center_base);
  s.read("radius_m", c.radius_m);
  s.read("use_box", c.use_box);
  s.readVector("box_min", c.box_min);
  s.readVector("box_max", c.box_max);
  s.read("min_range_m", c.min_range_m);
  s.read("max_range_m", c.max_range_m);
  s.finish();
}

void readOutliers(Section s, kernels::OutlierRemovalParams& c) {
  s.read("mean_k", c.mean_k);
  s.read("stddev_mul", c.stddev_mul);
  s.finish();
}

void readPreprocess(Section s, engine::PreprocessConfig& c) {
  readCrop(s.child("crop"), c.crop);
  s.read("downsample", c.downsample);
  s.read("downsample_leaf_m", c.downsample_leaf_m);
  s.readEnum("outlier_stage", c.outlier_stage, engine::parseOutlierStage);
  readOutliers(s.child("outliers"), c.outliers);
  s.read("cropped_points_clear_space", c.cropped_points_clear_space);
  s.read("flying_pixel_filter", c.flying_pixel_filter);
  s.read("flying_pixel_filter_all_sensors", c.flying_pixel_filter_all_sensors);
  s.read("flying_pixel_min_jump_m", c.flying_pixel_min_jump_m);
  s.read("flying_pixel_relative_jump", c.flying_pixel_relative_jump);
  s.finish();
}

void readIntegrator(Section s, engine::IntegratorConfig& c) {
  s.readEnum("ray_mode", c.ray_mode, engine::parseRayMode);
  s.readEnum("backend", c.backend, engine::parseBackend);
  s.read("max_range_m", c.max_range_m);
  s.read("num_threads", c.num_threads);
  s.read("split_single_frames", c.split_single_frames);
  s.read("max_cameras", c.max_cameras);
  s.readEnum("self_filter", c.self_filter, engine::parseSelfFilterMode);
  s.read("self_filter_tolerance_m", c.self_filter_tolerance_m);
  s.finish();
}

// Shortest decimal text that reads back to exactly `v`, in YAML's spelling of inf/nan.
template <typename T>
std::string number(T v) {
  if (std::isnan(v)) return ".nan";
  if (std::isinf(v)) return v > 0 ? ".inf" : "-.inf";
  char buf[64];
  const auto res = std::to_chars(buf, buf + sizeof(buf), v);
  std::string s(buf, res.ptr);
  if (s.find_first_of(".e") == std::string::npos) s += ".0";
  return s;
}

std::string vector3(const Eigen::Vector3f& v) {
  return "[" + number(v.x()) + ", " + number(v.y()) + ", " + number(v.z()) + "]";
}

std::string boolean(bool b) { return b ? "true" : "false"; }

// Appends "<indent>key: value" padded to a comment column, then "# comment".
void line(std::ostringstream& os, int indent, const std::string& key, const std::string& value,
          const std::string& comment) {
  std::string text = std::string(static_cast<std::size_t>(indent), ' ') + key + ": " + value;
  constexpr std::size_t kCommentColumn = 36;
  if (text.size() < kCommentColumn) text.resize(kCommentColumn, ' ');
  os << text << " # " << comment << '\n';
}

}  // namespace

engine::IntegratorConfig integratorConfigFromYaml(const std::string& yaml_text) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw makeError("config: not valid YAML at line ", e.mark.line + 1, ", column ",
                    e.mark.column + 1, ": ", e.msg);
  }
  engine::IntegratorConfig config;
  Section top(root, "");
  readMap(top.child("map"), config.map);
  readPreprocess(top.child("preprocess"), config.preprocess);
  readIntegrator(top.child("integrator"), config);
  top.finish();
  try {
    config.validate();
  } catch (const Error& e) {
    throw makeError("config: invalid value: ", e.what());
  }
  return config;
}

engine::IntegratorConfig loadIntegratorConfig(const std::string& yaml_path) {
  std::ifstream in(yaml_path, std::ios::binary);
  if (!in) throw makeError("config file '", yaml_path, "': cannot open (missing or unreadable)");
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw makeError("config file '", yaml_path, "': read error");
  try {
    return integratorConfigFromYaml(text.str());
  } catch (const Error& e) {
    throw makeError("config file '", yaml_path, "': ", e.what());
  }
}

std::string integratorConfigToYaml(const engine::IntegratorConfig& c) {
  std::ostringstream os;
  const engine::MapConfig& m = c.map;
  const engine::PreprocessConfig& p = c.preprocess;
  os << "# dangermap integrator configuration (engine::IntegratorConfig).\n"
     << "# Every key is optional; a missing key keeps its default, an unknown key is an error.\n"
     << "map:\n";
  line(os, 2, "resolution_m", number(m.resolution_m), "voxel edge, m (Table I: 5 cm)");
  line(os, 2, "alpha", number(m.alpha), "Eq. 1 decay rate alpha, 1/s (Table I)");
  line(os, 2, "occupied_cost", number(m.occupied_cost), "cost of a voxel seen occupied, (0, 1)");
  line(os, 2, "cost_floor", number(m.cost_floor), "decayed cost below this becomes 0");
  line(os, 2, "hold_gap_s", number(m.hold_gap_s), "one update decays by at most this long, s");
  line(os, 2, "decay_unobserved", boolean(m.decay_unobserved), "also decay voxels no ray observed");
  line(os, 2, "occupied_now_window_s", number(m.occupied_now_window_s),
       "occupied voxels count as \"now\" this long, s");
  os << "preprocess:\n  crop:\n";
  line(os, 4, "center", vector3(p.crop.center_base), "sphere centre [x, y, z], m, base frame");
  line(os, 4, "radius_m", number(p.crop.radius_m),
       "keep points this close to the centre; <= 0 off");
  line(os, 4, "use_box", boolean(p.crop.use_box), "also keep only points inside the box");
  line(os, 4, "box_min", vector3(p.crop.box_min), "box corner [x, y, z], m, base frame");
  line(os, 4, "box_max", vector3(p.crop.box_max), "box corner [x, y, z], m, base frame");
  line(os, 4, "min_range_m", number(p.crop.min_range_m), "nearest valid distance from the sensor");
  line(os, 4, "max_range_m", number(p.crop.max_range_m), "farthest valid distance from the sensor");
  line(os, 2, "downsample", boolean(p.downsample), "voxel-grid downsample to leaf centroids");
  line(os, 2, "downsample_leaf_m", number(p.downsample_leaf_m), "leaf edge, m");
  line(os, 2, "outlier_stage", engine::toString(p.outlier_stage),
       "off | before_downsample | after_downsample");
  os << "  outliers:\n";
  line(os, 4, "mean_k", std::to_string(p.outliers.mean_k), "neighbours per point, >= 1");
  line(os, 4, "stddev_mul", number(p.outliers.stddev_mul), "threshold: mean + stddev_mul * sigma");
  line(os, 2, "cropped_points_clear_space", boolean(p.cropped_points_clear_space),
       "rays to cropped points still clear free space");
  line(os, 2, "flying_pixel_filter", boolean(p.flying_pixel_filter),
       "organised frames: drop mixed-depth (flying) pixels at edges");
  line(os, 2, "flying_pixel_filter_all_sensors", boolean(p.flying_pixel_filter_all_sensors),
       "also structured-light and stereo frames (else ToF and unknown)");
  line(os, 2, "flying_pixel_min_jump_m", number(p.flying_pixel_min_jump_m),
       "flying pixels: least depth jump to a neighbour, m");
  line(os, 2, "flying_pixel_relative_jump", number(p.flying_pixel_relative_jump),
       "or this fraction of the depth if larger");
  os << "integrator:\n";
  line(os, 2, "ray_mode", engine::toString(c.ray_mode), "exact | discretized");
  line(os, 2, "backend", engine::toString(c.backend), "auto | dda | embree | projective");
  line(os, 2, "max_range_m", number(c.max_range_m), "longer rays are cut, no endpoint; < 0 off");
  line(os, 2, "num_threads", std::to_string(c.num_threads), "TBB arena size; 0 = all cores");
  line(os, 2, "split_single_frames", boolean(c.split_single_frames),
       "a frame on its own over the threads (false: on one)");
  line(os, 2, "max_cameras", std::to_string(c.max_cameras),
       "camera ids in [0, max_cameras), <= 16");
  line(os, 2, "self_filter", engine::toString(c.self_filter),
       "capsules | ray_mask (robot points: inside a link, or on a ray that meets one)");
  line(os, 2, "self_filter_tolerance_m", number(c.self_filter_tolerance_m),
       "ray_mask: how far behind the body a point may lie");
  return os.str();
}

}  // namespace dangermap::io
