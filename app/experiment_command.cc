// `dualgrid experiment ...`: the thesis experiments of ALGORITHMS.md §9 (issue 4).

#include <cstdio>

#include "app/commands.h"

namespace dg::cli {

void AddExperimentCommand(CLI::App* app, ExperimentArgs* args) {
  args->command = app->add_subcommand(
      "experiment",
      "Reproduce the thesis experiments (convergence, farsighted, noise-room) [not implemented yet]");
  args->command->allow_extras();
}

int RunExperiment(const ExperimentArgs& /*args*/) {
  std::fprintf(stderr, "dualgrid experiment: not implemented yet (issue 4)\n");
  return kExitNotImplemented;
}

}  // namespace dg::cli
