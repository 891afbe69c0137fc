#pragma once
// The one logger of dualgrid (spdlog). Libraries log through it, never through std::cout.

#include <spdlog/spdlog.h>

namespace dg {

/// The process-wide logger, named "dualgrid", writing to stderr.
spdlog::logger& Log();

}  // namespace dg
