#pragma once
// Internal to the `dualgrid experiment` command (app/experiment_*.cc, docs/experiments.md):
// helpers shared by the three experiments and their entry points.

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "app/commands.h"

namespace dg::cli::experiment {

/// "a,b,c" -> {"a", "b", "c"} (spaces trimmed). Throws InputError(key) for an empty list or item.
std::vector<std::string> SplitList(const std::string& text, const std::string& key);
/// A list of positive integers; throws InputError(key) naming the bad item.
std::vector<int> ParsePositiveInts(const std::string& text, const std::string& key);
/// Each item must be one of `allowed`; throws InputError(key) listing them.
void CheckItems(const std::vector<std::string>& items, const std::vector<std::string>& allowed,
                const std::string& key);

/// Writes `content` to `path` atomically (io/atomic_file.h).
void WriteText(const std::string& path, const std::string& content);
/// Sets key `experiment` of <out_dir>/experiment.json to `summary` (other experiments' entries in
/// the same folder are kept), written atomically.
void UpdateSummary(const std::string& out_dir, const std::string& experiment,
                   const nlohmann::json& summary);
/// Runs `/usr/bin/python3 scripts/plot_experiment.py <kind> <dir>`; false (with a warning that
/// names what is missing) when python3 or matplotlib is not there. CSV and JSON stay valid.
bool RunPlot(const std::string& kind, const std::string& dir);

/// printf-style formatting into a std::string.
std::string Format(const char* format, ...) __attribute__((format(printf, 1, 2)));

/// The p-th percentile (0..100, nearest rank) of `values`; 0 when empty.
double Percentile(std::vector<double> values, double p);

int RunConvergence(const ConvergenceArgs& args);
int RunFarsighted(const FarsightedArgs& args);
int RunNoiseRoom(const NoiseRoomArgs& args);

}  // namespace dg::cli::experiment
