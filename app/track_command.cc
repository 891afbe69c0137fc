// `dualgrid track`: the visual odometry front end alone (issue 5).

#include <cstdio>

#include "app/commands.h"

namespace dg::cli {

void AddTrackCommand(CLI::App* app, TrackArgs* args) {
  args->command = app->add_subcommand(
      "track", "Run the visual odometry front end alone [not implemented yet: issue 5]");
  args->command->allow_extras();
}

int RunTrack(const TrackArgs& /*args*/) {
  std::fprintf(stderr, "dualgrid track: not implemented yet (issue 5)\n");
  return kExitNotImplemented;
}

}  // namespace dg::cli
