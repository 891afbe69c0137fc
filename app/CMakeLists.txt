# dg::pipeline (options loader, queues, keyframe store, Pipeline) arrives with the system issue.
add_executable(dualgrid main.cc bench_command.cc eval_command.cc info_command.cc plots.cc synth_command.cc)
target_link_libraries(dualgrid PRIVATE dg_defaults dg::io dg::eval CLI11::CLI11 opencv_imgcodecs
                      nlohmann_json::nlohmann_json)
target_compile_definitions(dualgrid PRIVATE DG_SCRIPTS_DIR="${PROJECT_SOURCE_DIR}/scripts")
