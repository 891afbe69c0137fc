#pragma once
// The tracker's config keys, shared by `dualgrid track` (no prefix) and `dualgrid run`
// ("tracker." prefix): one binding of each key to a TrackerOptions field (app/track_command.cc).

#include <string>
#include <vector>

#include "app/config.h"
#include "tracking/tracker.h"

namespace dg::cli {

/// Every TrackerOptions field as a key `prefix + name`, with the struct's default.
std::vector<ConfigKey> TrackerConfigSchema(const std::string& prefix);
/// The options from the keys of TrackerConfigSchema(prefix).
tracking::TrackerOptions TrackerOptionsFrom(const Config& config, const std::string& prefix);

}  // namespace dg::cli
