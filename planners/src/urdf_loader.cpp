// URDF → RobotModel: parsing through urdfdom, the serial-chain walk and every check that
// gives a load error its element name.

#include <console_bridge/console.h>
#include <tinyxml.h>  // urdfdom's own XML parser (linked through urdfdom_model)
#include <urdf_parser/urdf_parser.h>

#include <cmath>
#include <fstream>
#include <mutex>
#include <sstream>

#include "dangermap/error.hpp"
#include "dangermap/planners/robot_model.hpp"

namespace dangermap::planners {
namespace {

// Collects urdfdom's console_bridge messages so that a parse failure can say why.
class CapturedLog : public console_bridge::OutputHandler {
 public:
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    if (level < console_bridge::CONSOLE_BRIDGE_LOG_WARN) return;
    if (!text_.empty()) text_ += "; ";
    text_ += text;
  }
  const std::string& text() const { return text_; }

 private:
  std::string text_;
};

urdf::ModelInterfaceSharedPtr parseCapturingErrors(const std::string& xml, std::string& log) {
  // console_bridge's output handler is process-global: one parse at a time swaps it.
  static std::mutex mutex;
  std::lock_guard<std::mutex> lock(mutex);
  CapturedLog captured;
  console_bridge::useOutputHandler(&captured);
  urdf::ModelInterfaceSharedPtr model;
  try {
    model = urdf::parseURDF(xml);
  } catch (const std::exception& e) {  // urdfdom throws from some attribute parsers
    model.reset();
    captured.log(e.what(), console_bridge::CONSOLE_BRIDGE_LOG_ERROR, nullptr, 0);
  }
  console_bridge::restorePreviousOutputHandler();
  log = captured.text();
  return model;
}

Eigen::Isometry3d toIsometry(const urdf::Pose& pose) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(pose.position.x, pose.position.y, pose.position.z);
  T.linear() =
      Eigen::Quaterniond(pose.rotation.w, pose.rotation.x, pose.rotation.y, pose.rotation.z)
          .normalized()
          .toRotationMatrix();
  return T;
}

const char* typeName(int type) {
  switch (type) {
    case urdf::Joint::REVOLUTE:
      return "revolute";
    case urdf::Joint::CONTINUOUS:
      return "continuous";
    case urdf::Joint::PRISMATIC:
      return "prismatic";
    case urdf::Joint::FLOATING:
      return "floating";
    case urdf::Joint::PLANAR:
      return "planar";
    case urdf::Joint::FIXED:
      return "fixed";
    default:
      return "unknown";
  }
}

}  // namespace

/// Builds a RobotModel from a parsed urdfdom model (friend of RobotModel).
class RobotModelLoader {
 public:
  static RobotModel load(const std::string& xml, const std::string& source,
                         const RobotModelConfig& config) {
    {
      // urdfdom reports XML syntax errors without a position; TinyXML has it.
      TiXmlDocument doc;
      doc.Parse(xml.c_str());
      if (doc.Error()) {
        throw makeError("cannot load URDF ", source, ": malformed XML at line ", doc.ErrorRow(),
                        ", column ", doc.ErrorCol(), ": ", doc.ErrorDesc());
      }
    }
    std::string log;
    const urdf::ModelInterfaceSharedPtr urdf = parseCapturingErrors(xml, log);
    if (!urdf) {
      throw makeError("cannot load URDF ", source, ": ",
                      log.empty() ? std::string("urdfdom rejected it") : log);
    }
    RobotModel model;
    model.name_ = urdf->getName();
    walkChain(*urdf, source, model);
    model.finishLoad(config);
    return model;
  }

 private:
  static void walkChain(const urdf::ModelInterface& urdf, const std::string& source,
                        RobotModel& model) {
    urdf::LinkConstSharedPtr link = urdf.getRoot();
    if (!link) throw makeError("URDF ", source, ": no root link");
    for (;;) {
      const int link_index = static_cast<int>(model.link_names_.size());
      model.link_names_.push_back(link->name);
      addCollision(*link, link_index, source, model);
      if (link->child_joints.empty()) break;
      if (link->child_joints.size() > 1) {
        std::ostringstream names;
        for (std::size_t i = 0; i < link->child_joints.size(); ++i) {
          names << (i ? ", '" : "'") << link->child_joints[i]->name << "'";
        }
        throw makeError("URDF ", source, ": link '", link->name, "' has ",
                        link->child_joints.size(), " child joints (", names.str(),
                        "); only serial chains are supported");
      }
      const urdf::Joint& joint = *link->child_joints.front();
      model.chain_.push_back(makeJoint(joint, source, model));
      link = urdf.getLink(joint.child_link_name);
      if (!link) {
        throw makeError("URDF ", source, ": joint '", joint.name, "' has a missing child link '",
                        joint.child_link_name, "'");
      }
    }
  }

  static RobotModel::ChainJoint makeJoint(const urdf::Joint& joint, const std::string& source,
                                          RobotModel& model) {
    RobotModel::ChainJoint cj;
    cj.name = joint.name;
    cj.origin = toIsometry(joint.parent_to_joint_origin_transform);
    const int type = joint.type;
    if (type == urdf::Joint::FIXED) return cj;
    if (type != urdf::Joint::REVOLUTE && type != urdf::Joint::CONTINUOUS &&
        type != urdf::Joint::PRISMATIC) {
      throw makeError("URDF ", source, ": joint '", joint.name, "' has unsupported type ",
                      typeName(type), " (revolute, continuous, prismatic or fixed only)");
    }
    cj.fixed = false;
    cj.type = type == urdf::Joint::REVOLUTE     ? JointType::kRevolute
              : type == urdf::Joint::CONTINUOUS ? JointType::kContinuous
                                                : JointType::kPrismatic;
    const Eigen::Vector3d axis(joint.axis.x, joint.axis.y, joint.axis.z);
    if (!axis.allFinite() || !(axis.norm() > 1e-12)) {
      throw makeError("URDF ", source, ": joint '", joint.name, "' has a zero or invalid <axis> (",
                      axis.transpose(), ")");
    }
    cj.axis = axis.normalized();

    JointLimits limits;
    if (!joint.limits) {
      throw makeError("URDF ", source, ": joint '", joint.name, "' has no <limit>");
    }
    limits.velocity = joint.limits->velocity;
    limits.effort = joint.limits->effort;
    if (cj.type == JointType::kContinuous) {
      limits.position_min = -std::numeric_limits<double>::infinity();
      limits.position_max = std::numeric_limits<double>::infinity();
    } else {
      limits.position_min = joint.limits->lower;
      limits.position_max = joint.limits->upper;
      if (!std::isfinite(limits.position_min) || !std::isfinite(limits.position_max) ||
          !(limits.position_min < limits.position_max)) {
        throw makeError("URDF ", source, ": joint '", joint.name,
                        "' has bad position limits: <limit", " lower=\"", limits.position_min,
                        "\" upper=\"", limits.position_max, "\"> (need finite lower < upper)");
      }
    }
    if (!std::isfinite(limits.velocity) || !(limits.velocity > 0.0)) {
      throw makeError("URDF ", source, ": joint '", joint.name,
                      "' has a bad velocity limit: <limit velocity=\"", limits.velocity,
                      "\"> (need finite > 0)");
    }
    if (!std::isfinite(limits.effort) || limits.effort < 0.0) {
      throw makeError("URDF ", source, ": joint '", joint.name,
                      "' has a bad effort limit: <limit effort=\"", limits.effort,
                      "\"> (need finite >= 0)");
    }
    RobotModel::MovableJoint mj;
    mj.chain_index = static_cast<int>(model.chain_.size());
    mj.type = cj.type;
    model.joints_.push_back(mj);
    model.joint_names_.push_back(joint.name);
    model.limits_.push_back(limits);
    return cj;
  }

  static void addCollision(const urdf::Link& link, int link_index, const std::string& source,
                           RobotModel& model) {
    for (const urdf::CollisionSharedPtr& collision : link.collision_array) {
      if (!collision || !collision->geometry) continue;
      const Eigen::Isometry3d T = toIsometry(collision->origin);
      const urdf::Geometry& g = *collision->geometry;
      Eigen::Vector3d half = Eigen::Vector3d::Zero();  // half segment, in the geometry frame
      double radius = 0.0;
      if (g.type == urdf::Geometry::CYLINDER) {
        const auto& c = static_cast<const urdf::Cylinder&>(g);
        half.z() = 0.5 * c.length;
        radius = c.radius;
      } else if (g.type == urdf::Geometry::SPHERE) {
        radius = static_cast<const urdf::Sphere&>(g).radius;
      } else if (g.type == urdf::Geometry::BOX) {
        const auto& b = static_cast<const urdf::Box&>(g);
        const Eigen::Vector3d dim(b.dim.x, b.dim.y, b.dim.z);
        int longest = 0;
        dim.maxCoeff(&longest);
        half(longest) = 0.5 * dim(longest);
        radius = 0.5 * std::hypot(dim((longest + 1) % 3), dim((longest + 2) % 3));
      } else {
        throw makeError("URDF ", source, ": link '", link.name,
                        "' has a mesh <collision> geometry; the capsule model needs cylinder, "
                        "sphere or box");
      }
      if (!std::isfinite(radius) || !(radius > 0.0) || !half.allFinite() || half.z() < 0.0) {
        throw makeError("URDF ", source, ": link '", link.name,
                        "' has a <collision> geometry with bad dimensions (radius ", radius,
                        ", half length ", half.norm(), ")");
      }
      LinkCapsule lc;
      lc.link = link_index;
      lc.capsule.a = T * (-half);
      lc.capsule.b = T * half;
      lc.capsule.radius = radius;
      model.collision_.push_back(lc);
    }
  }
};

RobotModel RobotModel::fromString(const std::string& urdf_xml, const RobotModelConfig& config) {
  return RobotModelLoader::load(urdf_xml, "string", config);
}

RobotModel RobotModel::fromFile(const std::string& path, const RobotModelConfig& config) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw makeError("cannot read URDF file '", path, "'");
  std::ostringstream text;
  text << in.rdbuf();
  return RobotModelLoader::load(text.str(), "file '" + path + "'", config);
}

}  // namespace dangermap::planners
