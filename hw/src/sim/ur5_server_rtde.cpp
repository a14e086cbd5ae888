// The loopback UR5's RTDE interface: sessions, recipes, registers, data packages.

#include <algorithm>
#include <cmath>
#include <cstdlib>

#include "ur5_server_impl.hpp"

namespace dangermap::hw::sim {
namespace {

using ur::RtdeCommand;
using ur::RtdeType;

std::optional<RtdeType> outputType(const std::string& name) {
  static const std::map<std::string, RtdeType> kFields = {
      {"timestamp", RtdeType::kDouble},
      {"actual_q", RtdeType::kVector6d},
      {"actual_qd", RtdeType::kVector6d},
      {"target_q", RtdeType::kVector6d},
      {"target_qd", RtdeType::kVector6d},
      {"robot_mode", RtdeType::kInt32},
      {"safety_mode", RtdeType::kInt32},
      {"safety_status", RtdeType::kInt32},
      {"runtime_state", RtdeType::kUint32},
      {"speed_scaling", RtdeType::kDouble},
      {"target_speed_fraction", RtdeType::kDouble}};
  const auto it = kFields.find(name);
  if (it == kFields.end()) return std::nullopt;
  return it->second;
}

// "input_double_register_24" → {true, 24}; nullopt for anything else.
std::optional<InputField> inputField(const std::string& name) {
  InputField f;
  std::string number;
  if (name.rfind("input_double_register_", 0) == 0) {
    number = name.substr(22);
  } else if (name.rfind("input_int_register_", 0) == 0) {
    f.is_double = false;
    number = name.substr(19);
  } else {
    return std::nullopt;
  }
  if (number.empty() || number.size() > 2 ||
      !std::all_of(number.begin(), number.end(), [](char c) { return c >= '0' && c <= '9'; }))
    return std::nullopt;
  f.index = std::atoi(number.c_str());
  if (f.index >= kRegisterCount) return std::nullopt;
  return f;
}

std::vector<std::uint8_t> textMessage(const std::string& text, std::uint8_t level) {
  return ur::encodeTextMessage({text, "dangermap-sim", level});
}

}  // namespace

bool RtdeSession::enqueue(const std::vector<std::uint8_t>& bytes, bool droppable,
                          std::size_t max_backlog) {
  std::lock_guard<std::mutex> lock(out_mutex);
  if (broken) return false;
  if (droppable && out.size() > max_backlog) return false;
  out.insert(out.end(), bytes.begin(), bytes.end());
  const long sent = socket.trySend(out.data(), out.size());
  if (sent < 0) {
    broken = true;
    socket.shutdown();
    out.clear();
    return false;
  }
  out.erase(out.begin(), out.begin() + sent);
  return true;
}

void Ur5Server::Impl::rtdeAcceptLoop() {
  while (!stopping) {
    ur::TcpSocket socket = rtde_listener->accept(0.05);
    std::lock_guard<std::mutex> lock(sessions_mutex);
    for (auto it = sessions.begin(); it != sessions.end();) {
      if ((*it)->done) {
        (*it)->thread.join();
        it = sessions.erase(it);
      } else {
        ++it;
      }
    }
    if (!socket.valid() || stopping) continue;
    auto session = std::make_unique<RtdeSession>();
    session->socket = std::move(socket);
    RtdeSession* s = session.get();
    ++rtde_accepted;
    sessions.push_back(std::move(session));
    s->thread = std::thread([this, s] { rtdeSession(*s); });
  }
}

void Ur5Server::Impl::rtdeSession(RtdeSession& s) {
  ur::RtdeFramer framer;
  ur::RtdePackage p;
  std::uint8_t buf[4096];
  while (!stopping) {
    const ur::IoResult r = s.socket.readSome(buf, sizeof buf, 0.1);
    if (r.status == ur::IoStatus::kTimeout) continue;
    if (r.status != ur::IoStatus::kData) break;
    framer.feed(buf, r.bytes);
    ur::FrameStatus f;
    while ((f = framer.next(p)) == ur::FrameStatus::kPackage) handleRtdePackage(s, p);
    if (f == ur::FrameStatus::kError) {
      s.enqueue(textMessage("RTDE framing error, closing: " + framer.error(), 0), false,
                config.max_output_backlog_bytes);
      break;
    }
  }
  {
    std::lock_guard<std::mutex> lock(mutex);
    s.started = false;
    releaseRegisters(s);
  }
  s.socket.shutdown();
  s.done = true;
}

void Ur5Server::Impl::releaseRegisters(const RtdeSession& s) {
  for (int i = 0; i < kRegisterCount; ++i) {
    if (double_owner[i] == &s) double_owner[i] = nullptr;
    if (int_owner[i] == &s) int_owner[i] = nullptr;
  }
}

void Ur5Server::Impl::handleRtdePackage(RtdeSession& s, const ur::RtdePackage& p) {
  const std::size_t backlog = config.max_output_backlog_bytes;
  std::string error;
  switch (static_cast<RtdeCommand>(p.type)) {
    case RtdeCommand::kRequestProtocolVersion: {
      const auto v = ur::decodeProtocolVersionRequest(p, error);
      if (!v) break;
      s.enqueue(
          ur::encodeAccepted(RtdeCommand::kRequestProtocolVersion, *v == ur::kRtdeProtocolVersion),
          false, backlog);
      return;
    }
    case RtdeCommand::kGetUrControlVersion:
      s.enqueue(ur::encodeControllerVersion(config.version), false, backlog);
      return;
    case RtdeCommand::kSetupOutputs: {
      const auto req = ur::decodeSetupOutputsRequest(p, error);
      if (!req) break;
      ur::RtdeSetupReply reply;
      std::lock_guard<std::mutex> lock(mutex);
      const double rate = config.controller.rate_hz;
      if (!(req->frequency_hz > 0 && req->frequency_hz <= rate) || req->names.empty()) {
        error = "output frequency " + std::to_string(req->frequency_hz) + " Hz outside (0, " +
                std::to_string(rate) + "] or no fields";
        break;
      }
      std::vector<RtdeType> types;
      bool all_found = true;
      for (const auto& name : req->names) {
        const auto t = outputType(name);
        reply.types.push_back(t ? ur::toString(*t) : "NOT_FOUND");
        if (t) types.push_back(*t);
        all_found = all_found && t.has_value();
      }
      reply.recipe_id = all_found ? 1 : 0;
      if (all_found) {
        s.output_names = req->names;
        s.output_types = types;
        s.decimation = std::max(1, static_cast<int>(std::lround(rate / req->frequency_hz)));
      }
      s.enqueue(ur::encodeSetupReply(RtdeCommand::kSetupOutputs, reply), false, backlog);
      return;
    }
    case RtdeCommand::kSetupInputs: {
      const auto names = ur::decodeSetupInputsRequest(p, error);
      if (!names) break;
      ur::RtdeSetupReply reply;
      std::vector<InputField> fields;
      bool ok = !names->empty();
      std::lock_guard<std::mutex> lock(mutex);
      for (const auto& name : *names) {
        const auto f = inputField(name);
        const RtdeSession* owner =
            !f ? nullptr : (f->is_double ? double_owner[f->index] : int_owner[f->index]);
        if (!f) {
          reply.types.push_back("NOT_FOUND");
          ok = false;
        } else if (owner && owner != &s) {
          reply.types.push_back("IN_USE");
          ok = false;
        } else {
          reply.types.push_back(f->is_double ? "DOUBLE" : "INT32");
          fields.push_back(*f);
        }
      }
      if (ok && s.next_input_recipe < 255) {
        reply.recipe_id = s.next_input_recipe++;
        for (const InputField& f : fields) (f.is_double ? double_owner : int_owner)[f.index] = &s;
        s.input_recipes[reply.recipe_id] = fields;
      }
      s.enqueue(ur::encodeSetupReply(RtdeCommand::kSetupInputs, reply), false, backlog);
      return;
    }
    case RtdeCommand::kStart: {
      std::lock_guard<std::mutex> lock(mutex);
      s.started = !s.output_types.empty();
      s.enqueue(ur::encodeAccepted(RtdeCommand::kStart, s.started), false, backlog);
      return;
    }
    case RtdeCommand::kPause: {
      std::lock_guard<std::mutex> lock(mutex);
      s.started = false;
      s.enqueue(ur::encodeAccepted(RtdeCommand::kPause, true), false, backlog);
      return;
    }
    case RtdeCommand::kDataPackage: {
      const auto id = ur::dataRecipeId(p, error);
      if (!id) break;
      std::lock_guard<std::mutex> lock(mutex);
      const auto recipe = s.input_recipes.find(*id);
      if (recipe == s.input_recipes.end()) {
        error = "data package for unknown input recipe " + std::to_string(*id);
        break;
      }
      std::vector<RtdeType> types;
      for (const InputField& f : recipe->second)
        types.push_back(f.is_double ? RtdeType::kDouble : RtdeType::kInt32);
      const auto data = ur::decodeData(p, types, error);
      if (!data) break;
      const std::int32_t old_counter = int_registers[ur::kCounterRegister];
      for (std::size_t i = 0; i < types.size(); ++i) {
        const InputField& f = recipe->second[i];
        if (f.is_double)
          double_registers[f.index] = data->values[i].v[0];
        else
          int_registers[f.index] = static_cast<std::int32_t>(data->values[i].v[0]);
      }
      const auto& st = controller.status();
      const bool at_rest =
          std::all_of(st.qd.begin(), st.qd.end(), [](double v) { return v == 0.0; });
      bool wants_motion = false;
      for (int i = 0; i < 6; ++i)
        wants_motion = wants_motion || double_registers[ur::kSpeedRegister0 + i] != 0.0;
      if (!motion_pending && at_rest && wants_motion &&
          int_registers[ur::kCounterRegister] != old_counter &&
          int_registers[ur::kModeRegister] == 1 && runtime == RuntimeState::kPlaying) {
        motion_pending = true;
        motion_command_at = std::chrono::steady_clock::now();
      }
      return;
    }
    case RtdeCommand::kTextMessage:
      return;  // a client's message: nothing to do
    default:
      s.enqueue(textMessage("unknown RTDE package type " + std::to_string(p.type) + ", ignored", 2),
                false, backlog);
      return;
  }
  s.enqueue(
      textMessage(
          "RTDE request '" + std::string(1, static_cast<char>(p.type)) + "' rejected: " + error, 1),
      false, backlog);
}

std::vector<std::uint8_t> Ur5Server::Impl::encodeOutputs(const RtdeSession& s,
                                                         const ServerSample& x) const {
  std::vector<ur::RtdeValue> values(s.output_names.size());
  for (std::size_t i = 0; i < values.size(); ++i) {
    const std::string& n = s.output_names[i];
    ur::RtdeValue& v = values[i];
    v.type = s.output_types[i];
    auto put6 = [&v](const Joint6& j) { std::copy(j.begin(), j.end(), v.v.begin()); };
    if (n == "timestamp")
      v.v[0] = x.t_s;
    else if (n == "actual_q" || n == "target_q")
      put6(x.q);
    else if (n == "actual_qd")
      put6(x.qd);
    else if (n == "target_qd")
      put6(x.target_qd);
    else if (n == "robot_mode")
      v.v[0] = static_cast<double>(x.robot_mode);
    else if (n == "safety_mode" || n == "safety_status")
      v.v[0] = static_cast<double>(x.safety_mode);
    else if (n == "runtime_state")
      v.v[0] = static_cast<double>(x.runtime);
    else if (n == "speed_scaling" || n == "target_speed_fraction")
      v.v[0] = 1.0;
  }
  return ur::encodeData(1, values);
}

}  // namespace dangermap::hw::sim
