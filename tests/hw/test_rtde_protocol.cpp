// The RTDE package framer and codecs, byte by byte: partial reads, coalesced packages,
// unknown types, oversized and truncated packages, garbage.

#include <gtest/gtest.h>

#include <cstring>
#include <random>

#include "dangermap/error.hpp"
#include "dangermap/hw/ur/control_script.hpp"
#include "dangermap/hw/ur/rtde_protocol.hpp"

namespace dangermap::hw::ur {
namespace {

std::vector<std::uint8_t> concat(std::initializer_list<std::vector<std::uint8_t>> parts) {
  std::vector<std::uint8_t> out;
  for (const auto& p : parts) out.insert(out.end(), p.begin(), p.end());
  return out;
}

std::vector<RtdePackage> drain(RtdeFramer& f) {
  std::vector<RtdePackage> out;
  RtdePackage p;
  while (f.next(p) == FrameStatus::kPackage) out.push_back(p);
  return out;
}

TEST(RtdeProtocol, HeaderIsBigEndianSizeIncludingHeaderThenType) {
  const auto bytes = encodeProtocolVersionRequest(2);
  ASSERT_EQ(bytes.size(), 5u);
  EXPECT_EQ(bytes[0], 0x00);
  EXPECT_EQ(bytes[1], 0x05);
  EXPECT_EQ(bytes[2], 'V');
  EXPECT_EQ(bytes[3], 0x00);
  EXPECT_EQ(bytes[4], 0x02);
  // A DOUBLE is IEEE 754 big-endian: 1.0 = 3F F0 00 …
  const auto data = encodeData(7, {RtdeValue{RtdeType::kDouble, {1.0}}});
  ASSERT_EQ(data.size(), 3u + 1u + 8u);
  EXPECT_EQ(data[3], 7);
  EXPECT_EQ(data[4], 0x3F);
  EXPECT_EQ(data[5], 0xF0);
}

TEST(RtdeProtocol, FramerGivesTheSamePackagesFedByteByByte) {
  const auto stream =
      concat({encodeProtocolVersionRequest(2), encodeControllerVersion({5, 11, 3, 1234}),
              encodeTextMessage({"hello", "sim", 3}),
              encodeSetupOutputsRequest(500.0, {"timestamp", "actual_q"})});
  RtdeFramer whole;
  whole.feed(stream.data(), stream.size());
  const auto expected = drain(whole);
  ASSERT_EQ(expected.size(), 4u);

  RtdeFramer bytewise;
  std::vector<RtdePackage> got;
  for (std::uint8_t b : stream) {
    bytewise.feed(&b, 1);
    auto more = drain(bytewise);
    got.insert(got.end(), more.begin(), more.end());
  }
  ASSERT_EQ(got.size(), expected.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i].type, expected[i].type);
    EXPECT_EQ(got[i].payload, expected[i].payload);
  }
  EXPECT_EQ(bytewise.buffered(), 0u);
}

TEST(RtdeProtocol, CoalescedPackagesSplitAtEveryOffset) {
  const auto stream = concat({encodeAccepted(RtdeCommand::kStart, true),
                              encodeData(1, {RtdeValue{RtdeType::kInt32, {-5}}}),
                              encodeAccepted(RtdeCommand::kPause, false)});
  for (std::size_t cut = 0; cut <= stream.size(); ++cut) {
    RtdeFramer f;
    f.feed(stream.data(), cut);
    auto got = drain(f);
    f.feed(stream.data() + cut, stream.size() - cut);
    auto rest = drain(f);
    got.insert(got.end(), rest.begin(), rest.end());
    ASSERT_EQ(got.size(), 3u) << "cut at " << cut;
    EXPECT_EQ(got[0].type, 'S');
    EXPECT_EQ(got[1].type, 'U');
    EXPECT_EQ(got[2].type, 'P');
  }
}

TEST(RtdeProtocol, UnknownTypesAreFramedAndLeftToTheCaller) {
  const auto unknown = encodePackage(static_cast<RtdeCommand>('X'), {1, 2, 3});
  const auto stream = concat({unknown, encodeAccepted(RtdeCommand::kStart, true)});
  RtdeFramer f;
  f.feed(stream.data(), stream.size());
  const auto got = drain(f);
  ASSERT_EQ(got.size(), 2u);
  EXPECT_EQ(got[0].type, 'X');
  EXPECT_EQ(got[0].payload.size(), 3u);
  std::string error;
  EXPECT_FALSE(decodeAccepted(got[0], error));  // 3 bytes where 1 is expected
  EXPECT_NE(error.find("expected 1"), std::string::npos) << error;
  EXPECT_TRUE(decodeAccepted(got[1], error).value());
}

TEST(RtdeProtocol, OversizedAndUndersizedHeadersAreClearErrorsThatStick) {
  {
    RtdeFramer f;                                     // 4096 bytes max
    const std::uint8_t header[] = {0x20, 0x00, 'U'};  // 8192 bytes declared
    f.feed(header, sizeof header);
    RtdePackage p;
    EXPECT_EQ(f.next(p), FrameStatus::kError);
    EXPECT_NE(f.error().find("8192"), std::string::npos) << f.error();
    EXPECT_NE(f.error().find("exceeds"), std::string::npos) << f.error();
    EXPECT_EQ(f.next(p), FrameStatus::kError);  // desynchronised until reset
    f.reset();
    const auto ok = encodeAccepted(RtdeCommand::kStart, true);
    f.feed(ok.data(), ok.size());
    EXPECT_EQ(f.next(p), FrameStatus::kPackage);
  }
  {
    RtdeFramer f;
    const std::uint8_t header[] = {0x00, 0x02, 'V', 0, 0};
    f.feed(header, sizeof header);
    RtdePackage p;
    EXPECT_EQ(f.next(p), FrameStatus::kError);
    EXPECT_NE(f.error().find("less than the 3-byte header"), std::string::npos) << f.error();
  }
  EXPECT_THROW(RtdeFramer(2), Error);
  EXPECT_THROW(encodePackage(RtdeCommand::kDataPackage, std::vector<std::uint8_t>(70000)), Error);
}

TEST(RtdeProtocol, TruncatedStreamStaysBufferedAndBounded) {
  const auto pkg = encodeSetupOutputsRequest(125.0, {"timestamp", "actual_q", "actual_qd"});
  RtdeFramer f;
  f.feed(pkg.data(), pkg.size() - 1);
  RtdePackage p;
  EXPECT_EQ(f.next(p), FrameStatus::kNeedMore);
  EXPECT_EQ(f.buffered(), pkg.size() - 1);  // the caller reports a truncated package at EOF

  // A long stream in 4 KB chunks never holds more than one partial package plus a chunk.
  RtdeFramer g;
  std::vector<std::uint8_t> stream;
  for (int i = 0; i < 5000; ++i) {
    const auto d = encodeData(1, {RtdeValue{RtdeType::kVector6d, {1, 2, 3, 4, 5, double(i)}}});
    stream.insert(stream.end(), d.begin(), d.end());
  }
  std::size_t packages = 0, max_buffered = 0;
  for (std::size_t off = 0; off < stream.size(); off += 4096) {
    const std::size_t n = std::min<std::size_t>(4096, stream.size() - off);
    g.feed(stream.data() + off, n);
    max_buffered = std::max(max_buffered, g.buffered());
    packages += drain(g).size();
  }
  EXPECT_EQ(packages, 5000u);
  EXPECT_LE(max_buffered, 4096u + kRtdeDefaultMaxPackageBytes);
}

TEST(RtdeProtocol, DataPackagesRoundTripEveryTypeAndRejectWrongLengths) {
  const std::vector<RtdeType> recipe = {
      RtdeType::kBool,         RtdeType::kUint8,        RtdeType::kUint32,   RtdeType::kUint64,
      RtdeType::kInt32,        RtdeType::kDouble,       RtdeType::kVector3d, RtdeType::kVector6d,
      RtdeType::kVector6Int32, RtdeType::kVector6Uint32};
  std::vector<RtdeValue> values;
  for (RtdeType t : recipe) {
    RtdeValue v{t, {}};
    for (int c = 0; c < componentCount(t); ++c) {
      switch (t) {
        case RtdeType::kBool:
          v.v[c] = 1;
          break;
        case RtdeType::kUint8:
          v.v[c] = 200;
          break;
        case RtdeType::kUint32:
        case RtdeType::kVector6Uint32:
          v.v[c] = 4000000000.0 - c;
          break;
        case RtdeType::kUint64:
          v.v[c] = 1e15 + c;
          break;
        case RtdeType::kInt32:
        case RtdeType::kVector6Int32:
          v.v[c] = -100 - c;
          break;
        default:
          v.v[c] = 0.5 + 1.25 * c;
      }
    }
    values.push_back(v);
  }
  const auto bytes = encodeData(3, values);
  RtdeFramer f;
  f.feed(bytes.data(), bytes.size());
  RtdePackage p;
  ASSERT_EQ(f.next(p), FrameStatus::kPackage);
  std::string error;
  const auto data = decodeData(p, recipe, error);
  ASSERT_TRUE(data) << error;
  EXPECT_EQ(data->recipe_id, 3);
  for (std::size_t i = 0; i < recipe.size(); ++i)
    for (int c = 0; c < componentCount(recipe[i]); ++c)
      EXPECT_EQ(data->values[i].v[c], values[i].v[c]) << toString(recipe[i]) << "[" << c << "]";

  RtdePackage shorter = p;
  shorter.payload.pop_back();
  EXPECT_FALSE(decodeData(shorter, recipe, error));
  EXPECT_NE(error.find("truncated"), std::string::npos) << error;
  RtdePackage longer = p;
  longer.payload.push_back(0);
  EXPECT_FALSE(decodeData(longer, recipe, error));
  EXPECT_NE(error.find("oversized"), std::string::npos) << error;
  RtdePackage empty{'U', {}};
  EXPECT_FALSE(decodeData(empty, recipe, error));
}

TEST(RtdeProtocol, ControlRepliesRoundTrip) {
  std::string error;
  RtdeFramer f;
  const auto stream =
      concat({encodeControllerVersion({3, 15, 7, 106}), encodeTextMessage({"msg", "src", 1}),
              encodeSetupReply(RtdeCommand::kSetupOutputs, {1, {"DOUBLE", "VECTOR6D"}}),
              encodeSetupReply(RtdeCommand::kSetupInputs, {2, {"IN_USE", "NOT_FOUND"}}),
              encodeSetupInputsRequest({"input_int_register_24"})});
  f.feed(stream.data(), stream.size());
  const auto got = drain(f);
  ASSERT_EQ(got.size(), 5u);
  const auto v = decodeControllerVersion(got[0], error);
  ASSERT_TRUE(v);
  EXPECT_EQ(v->major, 3u);
  EXPECT_EQ(v->build, 106u);
  const auto m = decodeTextMessage(got[1], error);
  ASSERT_TRUE(m);
  EXPECT_EQ(m->message, "msg");
  EXPECT_EQ(m->source, "src");
  EXPECT_EQ(m->level, 1);
  const auto o = decodeSetupReply(got[2], error);
  ASSERT_TRUE(o);
  EXPECT_EQ(o->recipe_id, 1);
  EXPECT_EQ(o->types, (std::vector<std::string>{"DOUBLE", "VECTOR6D"}));
  EXPECT_EQ(parseRtdeType(o->types[1]), RtdeType::kVector6d);
  const auto i = decodeSetupReply(got[3], error);
  ASSERT_TRUE(i);
  EXPECT_FALSE(parseRtdeType(i->types[0]));
  const auto names = decodeSetupInputsRequest(got[4], error);
  ASSERT_TRUE(names);
  EXPECT_EQ(names->size(), 1u);

  // Truncated text message: length byte says more than there is.
  RtdePackage bad{'M', {10, 'a', 'b'}};
  EXPECT_FALSE(decodeTextMessage(bad, error));
  EXPECT_NE(error.find("truncated"), std::string::npos);
  EXPECT_FALSE(decodeControllerVersion(RtdePackage{'v', {0, 0, 1}}, error));
  EXPECT_FALSE(decodeSetupOutputsRequest(RtdePackage{'O', {1, 2}}, error));
  EXPECT_FALSE(decodeAccepted(RtdePackage{'S', {}}, error));
}

TEST(RtdeProtocol, SeededGarbageNeverCrashesAndAlwaysEndsInPackagesOrAClearError) {
  std::mt19937 rng(1234);
  const std::vector<RtdeType> recipe = {RtdeType::kDouble, RtdeType::kVector6d, RtdeType::kInt32,
                                        RtdeType::kUint32};
  for (int round = 0; round < 2000; ++round) {
    std::vector<std::uint8_t> bytes(rng() % 300);
    for (auto& b : bytes) b = static_cast<std::uint8_t>(rng());
    if (!bytes.empty() && round % 2) bytes[0] = 0;  // plausible sizes half of the time
    RtdeFramer f(512);
    std::size_t off = 0;
    while (off < bytes.size()) {
      const std::size_t n = std::min<std::size_t>(1 + rng() % 17, bytes.size() - off);
      f.feed(bytes.data() + off, n);
      off += n;
      RtdePackage p;
      FrameStatus s;
      while ((s = f.next(p)) == FrameStatus::kPackage) {
        std::string error;
        decodeData(p, recipe, error);
        decodeTextMessage(p, error);
        decodeSetupReply(p, error);
        decodeControllerVersion(p, error);
        decodeSetupOutputsRequest(p, error);
        EXPECT_LE(p.payload.size() + 3, 512u);
      }
      if (s == FrameStatus::kError) {
        EXPECT_FALSE(f.error().empty());
        break;
      }
    }
    EXPECT_LE(f.buffered(), 512u + 17u);
  }
}

TEST(ControlScript, RecognisedWithItsParametersAndNothingElse) {
  ControlScriptConfig c;
  c.watchdog_s = 0.25;
  c.stop_decel_rad_s2 = 3.5;
  const std::string program = controlScript(c);
  EXPECT_NE(program.find("speedj("), std::string::npos);
  EXPECT_NE(program.find("stopj("), std::string::npos);
  EXPECT_NE(program.find("read_input_float_register(24)"), std::string::npos);
  EXPECT_NE(program.find("read_input_integer_register(25)"), std::string::npos);
  const auto parsed = parseControlScript(program);
  ASSERT_TRUE(parsed);
  EXPECT_DOUBLE_EQ(parsed->watchdog_s, 0.25);
  EXPECT_DOUBLE_EQ(parsed->stop_decel_rad_s2, 3.5);
  EXPECT_FALSE(parseControlScript("def prog():\n  movej([0,0,0,0,0,0])\nend\n"));
  EXPECT_FALSE(parseControlScript(""));
  EXPECT_EQ(controlInputRecipe().size(), 9u);
  c.watchdog_s = 0;
  EXPECT_THROW(controlScript(c), Error);
}

}  // namespace
}  // namespace dangermap::hw::ur
