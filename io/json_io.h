#pragma once
// JSON files (reports, manifests, metadata) through nlohmann::json, with file and line in errors.

#include <nlohmann/json.hpp>
#include <string>

#include "core/timing.h"

namespace dg {

/// A stage's timing for report.json: count, mean, p50, p95, p99 (milliseconds).
nlohmann::json TimingJson(const TimingSummary& summary);

/// Writes `j` to `path` atomically (WriteFileAtomically): pretty-printed with a 2-space indent and
/// a trailing newline. Invalid UTF-8 in strings is replaced by U+FFFD rather than thrown on.
/// Throws InputError(path) when the file cannot be written.
void WriteJson(const std::string& path, const nlohmann::json& j);

/// Parses `path` as JSON (comments not allowed). Throws InputError(path, line) for a missing file
/// and for a syntax error, naming the byte position, line and column of the error.
nlohmann::json ReadJson(const std::string& path);

}  // namespace dg
