#include "dangermap/io/octomap_scans.hpp"

#include <bzlib.h>
#include <octomap/ScanGraph.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>

#include "dangermap/error.hpp"
#include "file_checks.hpp"

namespace dangermap::io {
namespace {

using detail::requireReadableFile;

std::string readWholeFile(const std::string& path, const char* what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw makeError(what, ": cannot open '", path, "'");
  std::ostringstream buf;
  buf << in.rdbuf();
  if (in.bad()) throw makeError(what, ": read error on '", path, "'");
  return buf.str();
}

Eigen::Isometry3d toIsometry(const octomath::Pose6D& pose) {
  const octomath::Quaternion& q = pose.rot();
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond(q.u(), q.x(), q.y(), q.z()).normalized().toRotationMatrix();
  T.translation() = Eigen::Vector3d(pose.trans().x(), pose.trans().y(), pose.trans().z());
  return T;
}

std::vector<kernels::Frame> graphToFrames(const octomap::ScanGraph& graph) {
  std::vector<kernels::Frame> frames;
  frames.reserve(graph.size());
  for (const octomap::ScanNode* node : graph) {
    kernels::Frame f;
    f.camera_id = 0;
    f.stamp_s = static_cast<double>(frames.size());
    f.organised = false;
    f.camera.max_range_m = std::numeric_limits<double>::infinity();
    f.T_base_cam = toIsometry(node->pose);
    if (node->scan != nullptr) {
      f.points.reserve(node->scan->size());
      for (const octomap::point3d& p : *node->scan) f.points.push_back(p.x(), p.y(), p.z());
    }
    frames.push_back(std::move(f));
  }
  return frames;
}

}  // namespace

std::string defaultOctomapScanPath(const std::string& name) {
  return std::string(kOctomapExampleDataDir) + "/" + name;
}

std::string bzip2Decompress(const std::string& compressed, const std::string& what) {
  std::string out;
  std::size_t consumed = 0;
  char chunk[1 << 16];
  // A .bz2 file may hold several concatenated streams (pbzip2, cat a.bz2 b.bz2).
  while (consumed < compressed.size()) {
    bz_stream strm;
    std::memset(&strm, 0, sizeof(strm));
    if (BZ2_bzDecompressInit(&strm, 0, 0) != BZ_OK) {
      throw makeError("bzip2: cannot initialise the decompressor for ", what);
    }
    strm.next_in = const_cast<char*>(compressed.data() + consumed);
    const std::size_t remaining = compressed.size() - consumed;
    // bz_stream counts in unsigned int; feed at most 1 GiB at a time.
    std::size_t fed = std::min<std::size_t>(remaining, 1u << 30);
    strm.avail_in = static_cast<unsigned int>(fed);
    int rc = BZ_OK;
    while (rc == BZ_OK) {
      if (strm.avail_in == 0 && fed < remaining) {
        const std::size_t more = std::min<std::size_t>(remaining - fed, 1u << 30);
        strm.next_in = const_cast<char*>(compressed.data() + consumed + fed);
        strm.avail_in = static_cast<unsigned int>(more);
        fed += more;
      }
      strm.next_out = chunk;
      strm.avail_out = sizeof(chunk);
      rc = BZ2_bzDecompress(&strm);
      out.append(chunk, sizeof(chunk) - strm.avail_out);
      if (rc == BZ_OK && strm.avail_in == 0 && fed == remaining &&
          strm.avail_out == sizeof(chunk)) {
        rc = BZ_UNEXPECTED_EOF;  // input exhausted before the end-of-stream marker
      }
    }
    const std::size_t used = fed - strm.avail_in;
    BZ2_bzDecompressEnd(&strm);
    if (rc != BZ_STREAM_END) {
      const char* reason = rc == BZ_UNEXPECTED_EOF     ? "truncated"
                           : rc == BZ_DATA_ERROR_MAGIC ? "not bzip2 data"
                           : rc == BZ_DATA_ERROR       ? "corrupt data"
                           : rc == BZ_MEM_ERROR        ? "out of memory"
                                                       : "decompression error";
      throw makeError("bzip2: cannot decompress ", what, ": ", reason, " (libbz2 code ", rc,
                      ", at compressed byte ", consumed + used, ")");
    }
    consumed += used;
  }
  return out;
}

std::vector<kernels::Frame> readScanGraph(const std::string& path) {
  requireReadableFile(path, "readScanGraph");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw makeError("readScanGraph: cannot open '", path, "'");
  // A ScanGraph binary starts with its node count; check it against the file size before
  // octomap allocates for it, so that a corrupt count cannot exhaust memory.
  const auto file_size = std::filesystem::file_size(path);
  unsigned int num_nodes = 0;
  in.read(reinterpret_cast<char*>(&num_nodes), sizeof(num_nodes));
  if (!in || num_nodes == 0 || num_nodes > file_size / sizeof(num_nodes)) {
    throw makeError("readScanGraph: '", path, "' is not an octomap ScanGraph binary (header ",
                    num_nodes, " nodes, file ", file_size, " bytes)");
  }
  in.seekg(0);
  octomap::ScanGraph graph;
  try {
    graph.readBinary(in);
  } catch (const std::exception& e) {
    throw makeError("readScanGraph: cannot parse '", path, "': ", e.what());
  }
  if (in.bad() || graph.size() != num_nodes) {
    throw makeError("readScanGraph: '", path, "' is corrupt or truncated: read ", graph.size(),
                    " of ", num_nodes, " scan nodes");
  }
  return graphToFrames(graph);
}

std::vector<kernels::Frame> readScanLog(const std::string& path) {
  requireReadableFile(path, "readScanLog");
  std::string text = readWholeFile(path, "readScanLog");
  if (text.size() >= 3 && text.compare(0, 3, "BZh") == 0) {
    text = bzip2Decompress(text, "'" + path + "'");
  }
  const bool has_nodes =
      text.compare(0, 4, "NODE") == 0 || text.find("\nNODE") != std::string::npos;
  octomap::ScanGraph graph;
  if (has_nodes) {
    // readPlainASCII drops a last line without a newline; make sure there is one.
    if (text.back() != '\n') text.push_back('\n');
    std::istringstream in(std::move(text));
    graph.readPlainASCII(in);
    if (graph.size() == 0) {
      throw makeError("readScanLog: '", path,
                      "': no scan node OctoMap could parse (points "
                      "before the first NODE line?)");
    }
  } else {
    // A bare point list (like scan.dat): one scan taken at the origin, as octovis opens it.
    std::istringstream in(std::move(text));
    auto* cloud = new octomap::Pointcloud();
    graph.addNode(cloud, octomath::Pose6D());  // the graph owns the cloud from here
    cloud->read(in);
    if (!in.eof()) {
      throw makeError("readScanLog: '", path, "' is not an OctoMap scan log: unparseable text ",
                      "after point ", cloud->size(), " (expected 'x y z' lines, or 'NODE x y z ",
                      "roll pitch yaw' lines each followed by points)");
    }
    if (cloud->size() == 0) throw makeError("readScanLog: '", path, "' holds no points");
  }
  return graphToFrames(graph);
}

std::vector<kernels::Frame> readOctomapScans(const std::string& path) {
  if (std::filesystem::path(path).extension() == ".graph") return readScanGraph(path);
  return readScanLog(path);
}

}  // namespace dangermap::io
