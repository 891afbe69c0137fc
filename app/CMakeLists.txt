# dg::pipeline: the config loader now; queues, keyframe store and Pipeline arrive with the system
# issue. Threads live only here (DESIGN.md).
dg_add_library(pipeline
  SOURCES config.cc keyframe_store.cc
  PUBLIC_DEPS dg::core dg::tracking dg::optimization
  PRIVATE_DEPS yaml-cpp dg::io opencv_imgcodecs)

add_executable(dualgrid main.cc bench_command.cc bench_filters_command.cc bench_tracking_command.cc eval_command.cc experiment_command.cc
                        experiment_convergence.cc experiment_farsighted.cc experiment_noise_room.cc
                        fuse_command.cc info_command.cc plots.cc synth_command.cc track_command.cc)
target_link_libraries(dualgrid PRIVATE dg_defaults dg::pipeline dg::io dg::tracking dg::mapping dg::eval CLI11::CLI11
                      opencv_imgcodecs nlohmann_json::nlohmann_json)
target_compile_definitions(dualgrid PRIVATE DG_SCRIPTS_DIR="${PROJECT_SOURCE_DIR}/scripts")
