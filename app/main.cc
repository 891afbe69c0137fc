// dualgrid: the command-line entry point. Bad input ends with one line on stderr and a non-zero
// exit code (commands.h); nothing here prints a stack trace.

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdio>
#include <exception>
#include <functional>
#include <string>
#include <vector>

#include "app/bench_tracking_command.h"
#include "app/commands.h"
#include "core/error.h"

int main(int argc, char** argv) {
  CLI::App app{"dualgrid: regularised TSDF mapping with drift correction by re-fusion"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "dualgrid 0.1.0");

  dg::cli::InfoArgs info_args;
  CLI::App* info = app.add_subcommand("info", "Detect a dataset and print its facts");
  info->add_option("--data", info_args.data_path, "Dataset folder (or posed-depth manifest .yaml)")
      ->required();
  info->add_option("--format", info_args.format,
                   "Dataset layout: kitti | tum | 7scenes | posed_depth (default: detect)");
  info->add_option("--camera-preset", info_args.camera_preset,
                   "Intrinsics for TUM/ICL folders without camera.txt: tum_fr1 | tum_fr2 | "
                   "tum_fr3 | icl_nuim");
  info->add_option("--camera", info_args.camera,
                   "Intrinsics 'fx fy cx cy width height' (overrides --camera-preset)");
  info->add_flag("--json", info_args.json, "Print the facts as JSON");

  dg::cli::SynthArgs synth_args;
  dg::cli::AddSynthCommand(&app, &synth_args);
  dg::cli::EvalArgs eval_args;
  dg::cli::AddEvalCommand(&app, &eval_args);
  dg::cli::FuseArgs fuse_args;
  dg::cli::AddFuseCommand(&app, &fuse_args);
  dg::cli::BenchArgs bench_args;
  dg::cli::AddBenchCommand(&app, &bench_args);
  dg::cli::BenchFiltersArgs bench_filters_args;
  dg::cli::AddBenchFiltersCommand(&app, &bench_filters_args);
  dg::cli::BenchTrackingArgs bench_tracking_args;
  dg::cli::AddBenchTrackingCommand(&app, &bench_tracking_args);
  dg::cli::ExperimentArgs experiment_args;
  dg::cli::AddExperimentCommand(&app, &experiment_args);
  dg::cli::TrackArgs track_args;
  dg::cli::AddTrackCommand(&app, &track_args);
  dg::cli::VocabularyArgs vocabulary_args;
  dg::cli::AddVocabularyCommand(&app, &vocabulary_args);

  dg::cli::RunArgs run_args;
  dg::cli::AddRunCommand(&app, &run_args);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : dg::cli::kExitBadInput;
  }

  try {
    if (info->parsed()) return dg::cli::RunInfo(info_args);
    if (synth_args.command->parsed()) return dg::cli::RunSynth(synth_args);
    if (fuse_args.command->parsed()) return dg::cli::RunFuse(fuse_args);
    if (experiment_args.command->parsed()) return dg::cli::RunExperiment(experiment_args);
    if (track_args.command->parsed()) return dg::cli::RunTrack(track_args);
    if (run_args.command->parsed()) return dg::cli::RunRun(run_args);
    if (vocabulary_args.command->parsed()) return dg::cli::RunVocabulary(vocabulary_args);
    if (eval_args.surface->parsed() || eval_args.traj->parsed()) return dg::cli::RunEval(eval_args);
    if (bench_filters_args.command->parsed()) return dg::cli::RunBenchFilters(bench_filters_args);
    if (bench_tracking_args.command->parsed())
      return dg::cli::RunBenchTracking(bench_tracking_args);
    if (bench_args.render->parsed() || bench_args.sorf->parsed() ||
        bench_args.integrate->parsed() ||
        std::any_of(bench_args.stubs.begin(), bench_args.stubs.end(),
                    [](CLI::App* s) { return s->parsed(); })) {
      return dg::cli::RunBench(bench_args);
    }
  } catch (const dg::InputError& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return dg::cli::kExitBadInput;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return dg::cli::kExitFailure;
  }
  return dg::cli::kExitOk;
}
