#pragma once
// Subcommands of the `dualgrid` CLI. Each Run* returns the process exit code; bad input is
// reported by throwing dg::InputError, which main() turns into one line on stderr and exit 2.

#include <optional>
#include <string>

namespace dg::cli {

constexpr int kExitOk = 0;
constexpr int kExitFailure = 1;       ///< runtime failure (e.g. an output could not be written)
constexpr int kExitBadInput = 2;      ///< bad flags, config or input data
constexpr int kExitNotImplemented = 3;  ///< subcommand exists in the CLI but is not built yet

struct InfoArgs {
  std::string data_path;
  std::string format;         ///< empty = detect
  std::string camera_preset;  ///< TUM/ICL folders without camera.txt
  std::string camera;         ///< "fx fy cx cy width height", overrides the preset
  bool json = false;          ///< print JSON instead of text
};

int RunInfo(const InfoArgs& args);

}  // namespace dg::cli
