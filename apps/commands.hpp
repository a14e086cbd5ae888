#pragma once
// Entry points of the dangermap subcommands; each returns the process exit code.

namespace dangermap::apps {

/// `dangermap map`: build a danger map from files or the simulated rig.
int runMap(int argc, char** argv);

}  // namespace dangermap::apps
