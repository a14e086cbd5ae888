// `dangermap robot` and `dangermap sim robot-server` end to end, against a simulated UR5
// on loopback ports chosen by the kernel.

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "dangermap/hw/sim/ur5_server.hpp"

namespace dangermap {
namespace {

struct AppRun {
  int code = -1;
  std::string out;
};

AppRun run(const std::string& args, const std::string& stdin_text = "") {
  const std::string cmd =
      (stdin_text.empty() ? std::string("") : "printf '" + stdin_text + "' | ") + DANGERMAP_APP +
      std::string(" ") + args + " 2>&1" + (stdin_text.empty() ? " < /dev/null" : "");
  AppRun r;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return r;
  std::array<char, 512> buf;
  while (fgets(buf.data(), buf.size(), p)) r.out += buf.data();
  const int status = pclose(p);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

hw::sim::Ur5ServerConfig serverConfig() {
  hw::sim::Ur5ServerConfig c;
  c.rtde_port = c.script_port = c.dashboard_port = 0;
  return c;
}

// The loopback peer and the app share a 2-core machine with the rest of the test run: the
// state timeout is raised from 0.1 s so that a busy machine does not stop the motions
// (the stop on stale state is tested in test_ur_loopback).
std::string ports(const hw::sim::Ur5Server& s) {
  return "--host 127.0.0.1 --rtde-port " + std::to_string(s.rtdePort()) + " --script-port " +
         std::to_string(s.scriptPort()) + " --dashboard-port " + std::to_string(s.dashboardPort()) +
         " --state-timeout 0.3";
}

bool atRest(const hw::Joint6& qd) {
  for (double v : qd)
    if (v != 0.0) return false;
  return true;
}

TEST(RobotCommand, JogsOneJointAfterConfirmationAndStops) {
  hw::sim::Ur5Server server(serverConfig());
  const double q0 = server.status().q[0];
  const AppRun r =
      run("robot " + ports(server) + " --jog 1 --speed 0.1 --duration 0.5 --yes --watch 0");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("connected to 127.0.0.1"), std::string::npos) << r.out;
  const auto st = server.status();
  EXPECT_GT(st.q[0] - q0, 0.01) << r.out;  // ~0.05 rad: 0.1 rad/s for 0.5 s, ramps
  EXPECT_LT(st.q[0] - q0, 0.1) << r.out;
  EXPECT_TRUE(atRest(st.qd));
  for (int j = 1; j < 6; ++j) EXPECT_EQ(st.q[j], hw::sim::Ur5ControllerConfig{}.q_initial_rad[j]);
}

TEST(RobotCommand, WithoutTypedConfirmationNothingMoves) {
  hw::sim::Ur5Server server(serverConfig());
  const auto before = server.status().q;
  const AppRun r = run("robot " + ports(server) + " --jog 2 --speed 0.1 --watch 0", "no\\n");
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("nothing moved"), std::string::npos) << r.out;
  EXPECT_EQ(server.status().q, before);
  EXPECT_NE(run("robot " + ports(server) + " --jog 2 --speed 2.0 --yes").code, 0);  // too fast
}

TEST(RobotCommand, RunsAJointTrajectoryFile) {
  hw::sim::Ur5Server server(serverConfig());
  const auto q = server.status().q;
  const auto path = std::filesystem::temp_directory_path() /
                    ("dangermap_traj_" + std::to_string(server.rtdePort()) + ".csv");
  {
    std::ofstream f(path);
    f << "# t,q1..q6\nt,q1,q2,q3,q4,q5,q6\n";
    for (int k = 0; k <= 10; ++k) {
      const double t = 0.15 * k;
      f << t;
      for (int j = 0; j < 6; ++j) f << "," << q[j] + (j == 2 ? 0.1 * std::min(1.0, t / 1.2) : 0);
      f << "\n";
    }
  }
  const AppRun r =
      run("robot " + ports(server) + " --trajectory " + path.string() + " --yes --watch 0");
  std::filesystem::remove(path);
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("trajectory done"), std::string::npos) << r.out;
  const auto st = server.status();
  EXPECT_NEAR(st.q[2], q[2] + 0.1, 0.005) << r.out;
  EXPECT_NEAR(st.q[0], q[0], 0.005);
  EXPECT_TRUE(atRest(st.qd));
}

TEST(RobotCommand, RejectsAStateTimeoutOutsideItsRange) {
  hw::sim::Ur5Server server(serverConfig());
  const auto before = server.status().q;
  for (const char* bad : {"0", "-0.1", "2"}) {  // 2 s: above the 1 s connection timeout
    const AppRun r = run("robot " + ports(server) + " --state-timeout " + bad +
                         " --jog 1 --speed 0.1 --duration 0.5 --yes --watch 0");
    EXPECT_NE(r.code, 0) << bad << "\n" << r.out;
    EXPECT_NE(r.out.find("state_timeout_s"), std::string::npos) << bad << "\n" << r.out;
  }
  EXPECT_EQ(server.status().q, before);
}

TEST(RobotCommand, RefusesATrajectoryThatStartsElsewhere) {
  hw::sim::Ur5Server server(serverConfig());
  const auto path = std::filesystem::temp_directory_path() /
                    ("dangermap_far_" + std::to_string(server.rtdePort()) + ".csv");
  {
    std::ofstream f(path);
    f << "0,1,1,1,1,1,1\n1,1,1,1,1,1,1.1\n";
  }
  const AppRun r = run("robot " + ports(server) + " --trajectory " + path.string() + " --yes");
  std::filesystem::remove(path);
  EXPECT_EQ(r.code, 1) << r.out;
  EXPECT_NE(r.out.find("first waypoint"), std::string::npos) << r.out;
}

TEST(SimCommand, RobotServerServesAndExits) {
  const AppRun r = run(
      "sim robot-server --rtde-port 0 --script-port 0 --dashboard-port 0 --duration 0.5 --quiet");
  ASSERT_EQ(r.code, 0) << r.out;
  EXPECT_NE(r.out.find("simulated UR5 on 127.0.0.1"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("control loop:"), std::string::npos) << r.out;
  EXPECT_EQ(run("sim no-such-subcommand").code, 2);
  EXPECT_EQ(run("sim --help").code, 0);
}

}  // namespace
}  // namespace dangermap
