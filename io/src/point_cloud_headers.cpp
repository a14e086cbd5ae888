#include "point_cloud_headers.hpp"

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include "dangermap/error.hpp"

namespace dangermap::io::detail {
namespace {

bool isDecimal(const std::string& tok) {
  return !tok.empty() && tok.size() <= 12 &&
         tok.find_first_not_of("0123456789") == std::string::npos;
}

// Size and kind of a PLY scalar type name (size 0: unknown).
PlyType plyType(const std::string& type) {
  if (type == "char" || type == "int8") return {1, false, true};
  if (type == "uchar" || type == "uint8") return {1, false, false};
  if (type == "short" || type == "int16") return {2, false, true};
  if (type == "ushort" || type == "uint16") return {2, false, false};
  if (type == "int" || type == "int32") return {4, false, true};
  if (type == "uint" || type == "uint32") return {4, false, false};
  if (type == "float" || type == "float32") return {4, true, true};
  if (type == "double" || type == "float64") return {8, true, true};
  return {};
}

}  // namespace

void precheckPcdHeader(const std::string& path, const char* what) {
  std::ifstream in(path, std::ios::binary);
  std::vector<std::uint64_t> sizes, counts;
  std::uint64_t width = 0, height = 1, points = 0;
  std::string data_kind, line;
  std::uint64_t header_bytes = 0;
  auto corrupt = [&](const std::string& why) {
    return makeError(what, ": '", path, "' is not a valid PCD file: ", why);
  };
  auto numbers = [&](std::istringstream& ls, std::vector<std::uint64_t>& out) {
    for (std::string tok; ls >> tok;) {
      if (!isDecimal(tok)) throw corrupt("bad number '" + tok + "' in line '" + line + "'");
      out.push_back(std::stoull(tok));
    }
  };
  while (data_kind.empty() && std::getline(in, line)) {
    header_bytes += line.size() + 1;
    if (header_bytes > (1u << 20)) throw corrupt("no DATA line in the first MiB");
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    std::vector<std::uint64_t> v;
    if (key == "SIZE") {
      numbers(ls, sizes);
    } else if (key == "COUNT") {
      numbers(ls, counts);
    } else if (key == "WIDTH" || key == "HEIGHT" || key == "POINTS") {
      numbers(ls, v);
      if (v.size() != 1) throw corrupt("'" + line + "' needs one number");
      (key == "WIDTH" ? width : key == "HEIGHT" ? height : points) = v[0];
    } else if (key == "DATA") {
      ls >> data_kind;
      if (data_kind.empty()) throw corrupt("DATA line without a type");
    }
  }
  if (data_kind.empty()) throw corrupt("no DATA line");
  if (sizes.empty()) throw corrupt("no SIZE line");
  if (!counts.empty() && counts.size() != sizes.size()) {
    throw corrupt("SIZE and COUNT list different numbers of fields");
  }
  std::uint64_t point_step = 0, values = 0;
  for (std::size_t i = 0; i < sizes.size(); ++i) {
    const std::uint64_t count = counts.empty() ? 1 : counts[i];
    if (sizes[i] != 1 && sizes[i] != 2 && sizes[i] != 4 && sizes[i] != 8) {
      throw corrupt("field SIZE " + std::to_string(sizes[i]) + " is not 1, 2, 4 or 8");
    }
    if (count == 0 || count > (1u << 20)) throw corrupt("field COUNT out of range");
    point_step += sizes[i] * count;
    values += count;
  }
  if (height != 0 && width > std::numeric_limits<std::uint64_t>::max() / height) {
    throw corrupt("WIDTH × HEIGHT overflows");
  }
  const std::uint64_t file_size = std::filesystem::file_size(path);
  const std::uint64_t body = file_size > header_bytes ? file_size - header_bytes : 0;
  // PCL sizes buffers from both POINTS and WIDTH × HEIGHT.
  const std::uint64_t n = std::max(points, width * height);
  bool fits = true;
  if (data_kind == "binary") {
    fits = n <= body / point_step;
  } else if (data_kind == "binary_compressed") {
    fits = n <= 256 * body / point_step;  // LZF expands less than 256-fold
  } else {
    fits = n <= (body + 1) / (2 * values);  // "v v v\n": at least 2 bytes a value
  }
  if (!fits) {
    throw corrupt("header promises " + std::to_string(n) + " points of " +
                  std::to_string(point_step) + " bytes, more than its " + std::to_string(body) +
                  " bytes of " + data_kind + " data can hold");
  }
}

PlyLayout scanPlyHeader(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  auto corrupt = [&](const std::string& why) {
    return makeError("readPointCloud: '", path, "' is not a valid PLY file: ", why);
  };
  PlyLayout layout;
  std::string line;
  bool ended = false;
  while (!ended && std::getline(in, line)) {
    layout.header_bytes += line.size() + 1;
    if (layout.header_bytes > (1u << 20)) throw corrupt("no end_header in the first MiB");
    if (!line.empty() && line.back() == '\r') line.pop_back();
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    if (key == "format") {
      ls >> layout.format;
    } else if (key == "element") {
      PlyElement e;
      std::string count;
      ls >> e.name >> count;
      if (!isDecimal(count)) throw corrupt("bad element line '" + line + "'");
      e.count = std::stoull(count);
      layout.elements.push_back(std::move(e));
    } else if (key == "property" && !layout.elements.empty()) {
      PlyProperty p;
      std::string type;
      ls >> type;
      if (type == "list") {
        p.is_list = true;
        ls >> type;
        p.count_size = plyType(type).size;
        ls >> type;
      }
      p.type = plyType(type);
      ls >> p.name;
      layout.elements.back().properties.push_back(p);
    } else if (key == "end_header") {
      ended = true;
    }
  }
  if (!ended) throw corrupt("no end_header line");
  const std::uint64_t file_size = std::filesystem::file_size(path);
  const std::uint64_t body = file_size > layout.header_bytes ? file_size - layout.header_bytes : 0;
  const bool ascii = layout.format == "ascii";
  std::uint64_t need = 0;
  for (const PlyElement& e : layout.elements) {
    std::uint64_t bytes = 0;
    for (const PlyProperty& p : e.properties)
      bytes += ascii ? 2 : p.is_list ? p.count_size : p.type.size;
    // An element without properties holds no data, but PCL still loops over its count.
    const std::uint64_t per = std::max<std::uint64_t>(bytes, 1);
    if (e.count > (body + 1) / per) {
      throw corrupt("header promises " + std::to_string(e.count) + " '" + e.name +
                    "' elements, more than its " + std::to_string(body) +
                    " bytes of data can hold");
    }
    need += e.count * bytes;
  }
  if (need > body + 1) {
    throw corrupt("header promises more data than the file's " + std::to_string(body) + " bytes");
  }
  return layout;
}

namespace {

// Reads PLY values one after another, in ASCII or binary (either byte order).
class PlyValueReader {
 public:
  PlyValueReader(std::ifstream& in, const std::string& format)
      : in_(in), ascii_(format == "ascii"), swap_(format == "binary_big_endian") {}

  // One value of a scalar type.
  bool read(const PlyType& type, double& out) {
    const std::uint32_t size = type.size;
    const bool as_float = type.is_float, as_signed = type.is_signed;
    if (ascii_) {
      // strtod, unlike operator>>, reads the "nan" PCL writes for invalid points.
      std::string tok;
      if (!(in_ >> tok)) return false;
      char* end = nullptr;
      out = std::strtod(tok.c_str(), &end);
      return end != tok.c_str() && *end == '\0';
    }
    unsigned char b[8] = {};
    if (size == 0 || size > 8 || !in_.read(reinterpret_cast<char*>(b), size)) return false;
    if (swap_) std::reverse(b, b + size);
    if (as_float && size == 4) {
      float f;
      std::memcpy(&f, b, 4);
      out = f;
    } else if (as_float && size == 8) {
      std::memcpy(&out, b, 8);
    } else {
      std::uint64_t u = 0;
      std::memcpy(&u, b, size);  // little-endian host
      if (as_signed && size < 8 && (u >> (8 * size - 1)) != 0) u |= ~0ull << (8 * size);
      out = as_signed ? static_cast<double>(static_cast<std::int64_t>(u)) : static_cast<double>(u);
    }
    return true;
  }

  // Skips one instance of an element.
  bool skip(const PlyElement& e) {
    for (const PlyProperty& p : e.properties) {
      double v = 0.0;
      if (p.is_list) {
        if (!read(PlyType{p.count_size, false, false}, v) || v < 0) return false;
        for (std::uint64_t k = 0; k < static_cast<std::uint64_t>(v); ++k) {
          double ignored;
          if (!read(p.type, ignored)) return false;
        }
      } else if (!read(p.type, v)) {
        return false;
      }
    }
    return true;
  }

  // Skips `count` instances of a fixed-size element in one seek (binary only).
  bool seekPast(const PlyElement& e) {
    std::uint64_t bytes = 0;
    for (const PlyProperty& p : e.properties) {
      if (p.is_list) return false;
      bytes += p.type.size;
    }
    in_.seekg(static_cast<std::streamoff>(bytes * e.count), std::ios::cur);
    return static_cast<bool>(in_);
  }

  bool ascii() const { return ascii_; }

 private:
  std::ifstream& in_;
  bool ascii_;
  bool swap_;
};

}  // namespace

std::optional<Eigen::Isometry3d> readPlyCameraPose(const std::string& path,
                                                   const PlyLayout& layout) {
  auto camera = std::find_if(layout.elements.begin(), layout.elements.end(),
                             [](const PlyElement& e) { return e.name == "camera"; });
  if (camera == layout.elements.end() || camera->count == 0) return std::nullopt;
  auto fail = [&](const std::string& why) {
    return makeError("readPointCloud: '", path, "': cannot read the PLY camera pose: ", why);
  };
  std::ifstream in(path, std::ios::binary);
  in.seekg(static_cast<std::streamoff>(layout.header_bytes));
  PlyValueReader reader(in, layout.format);
  for (auto e = layout.elements.begin(); e != camera; ++e) {
    if (!reader.ascii() && reader.seekPast(*e)) continue;
    for (std::uint64_t i = 0; i < e->count; ++i) {
      if (!reader.skip(*e)) throw fail("element '" + e->name + "' is truncated");
    }
  }
  const char* names[12] = {"view_px", "view_py", "view_pz", "x_axisx", "x_axisy", "x_axisz",
                           "y_axisx", "y_axisy", "y_axisz", "z_axisx", "z_axisy", "z_axisz"};
  double values[12];
  bool found[12] = {};
  for (const PlyProperty& p : camera->properties) {
    double v = 0.0;
    if (p.is_list) throw fail("list property '" + p.name + "' in the camera element");
    if (!reader.read(p.type, v)) throw fail("the camera element is truncated");
    for (int k = 0; k < 12; ++k) {
      if (p.name == names[k]) {
        values[k] = v;
        found[k] = true;
      }
    }
  }
  if (!std::all_of(found, found + 12, [](bool f) { return f; })) {
    return std::nullopt;  // some other kind of camera element
  }
  Eigen::Matrix3d R;
  R << values[3], values[4], values[5], values[6], values[7], values[8], values[9], values[10],
      values[11];
  const Eigen::Vector3d t(values[0], values[1], values[2]);
  if (!R.allFinite() || !t.allFinite() ||
      !(R * R.transpose()).isApprox(Eigen::Matrix3d::Identity(), 1e-3)) {
    throw fail("the camera axes are not a rotation");
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond(R).normalized().toRotationMatrix();
  T.translation() = t;
  return T;
}

}  // namespace dangermap::io::detail
