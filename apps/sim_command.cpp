// `dangermap sim <subcommand>`: the simulated workcell's entry points. Each subcommand is
// one line in the table below.

#include <cstring>
#include <iostream>
#include <string>

#include "commands.hpp"

namespace dangermap::apps {
namespace {

struct SimSubcommand {
  const char* name;
  const char* summary;
  int (*run)(int argc, char** argv);  // argv[2] is the subcommand; its flags follow
};

const SimSubcommand kSubcommands[] = {
    {"danger-map-test", "the paper's danger-map construction test (Sec. IV-B), JSON + PNG + .ot",
     runSimDangerMapTest},
    {"experiments", "the paper's whole-system experiments (Sec. IV-C, Table II), JSON + MD + PNG",
     runSimExperiments},
    {"intrusion", "sudden intrusions near the moving arm, for the reflex alone", runSimIntrusion},
    {"robot-server", "a simulated UR5 on loopback (RTDE 30004, URScript 30002, dashboard 29999)",
     runSimRobotServer},
};

void simUsage(std::ostream& os) {
  os << "usage: dangermap sim <subcommand> [flags]\n\nsubcommands:\n";
  for (const auto& s : kSubcommands) {
    std::string name = "  " + std::string(s.name);
    if (name.size() < 22) name.resize(22, ' ');
    os << name << " " << s.summary << "\n";
  }
  os << "\nRun 'dangermap sim <subcommand> --help' for its flags.\n";
}

}  // namespace

int runSim(int argc, char** argv) {
  if (argc < 3 || !std::strcmp(argv[2], "--help") || !std::strcmp(argv[2], "-h")) {
    simUsage(argc < 3 ? std::cerr : std::cout);
    return argc < 3 ? 2 : 0;
  }
  for (const auto& s : kSubcommands)
    if (argv[2] == std::string(s.name)) return s.run(argc, argv);
  std::cerr << "dangermap sim: unknown subcommand '" << argv[2] << "'\n\n";
  simUsage(std::cerr);
  return 2;
}

}  // namespace dangermap::apps
