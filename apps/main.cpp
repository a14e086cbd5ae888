// The dangermap command: a thin front end that parses flags, fills configs and calls the
// libraries.

#include <cstring>
#include <exception>
#include <iostream>

#include "commands.hpp"
#include "dangermap/error.hpp"

namespace {

void usage(std::ostream& os) {
  os << "usage: dangermap <command> [flags]\n\n"
        "commands:\n"
        "  map    integrate PCD/PLY files or the built-in simulated camera rig into a danger\n"
        "         map; writes OctoMap files (.ot, .bt) and a JSON summary\n"
        "  robot  drive a UR5 over RTDE + URScript: live state, jog a joint, run a trajectory\n"
        "  sim    simulated workcell ('sim robot-server': a simulated UR5 on loopback)\n\n"
        "Run 'dangermap <command> --help' for the flags of a command.\n";
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h")) {
    usage(argc < 2 ? std::cerr : std::cout);
    return argc < 2 ? 2 : 0;
  }
  const std::string command = argv[1];
  try {
    if (command == "map") return dangermap::apps::runMap(argc, argv);
    if (command == "robot") return dangermap::apps::runRobot(argc, argv);
    if (command == "sim") return dangermap::apps::runSim(argc, argv);
    std::cerr << "dangermap: unknown command '" << command << "'\n\n";
    usage(std::cerr);
    return 2;
  } catch (const dangermap::Error& e) {
    std::cerr << "dangermap " << command << ": " << e.what() << "\n";
    return 1;
  } catch (const std::exception& e) {
    std::cerr << "dangermap " << command << ": unexpected error: " << e.what() << "\n";
    return 1;
  }
}
