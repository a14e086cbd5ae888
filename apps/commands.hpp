#pragma once
// Entry points of the dangermap subcommands; each returns the process exit code.

namespace dangermap::apps {

/// `dangermap map`: build a danger map from files or the simulated rig.
int runMap(int argc, char** argv);

/// `dangermap sim <subcommand>`: dispatches on argv[2] (see sim_command.cpp).
int runSim(int argc, char** argv);

/// `dangermap sim robot-server`: a simulated UR5 on loopback (RTDE, URScript, dashboard).
int runSimRobotServer(int argc, char** argv);

/// `dangermap sim danger-map-test`: the paper's danger-map construction test.
int runSimDangerMapTest(int argc, char** argv);

/// `dangermap sim experiments`: the paper's whole-system experiments (Table II).
int runSimExperiments(int argc, char** argv);
/// `dangermap sim intrusion`: sudden intrusions for the reflex alone.
int runSimIntrusion(int argc, char** argv);
/// `dangermap robot`: live state, jog, joint trajectories over RTDE + URScript.
int runRobot(int argc, char** argv);

}  // namespace dangermap::apps
