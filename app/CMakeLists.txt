# dg::pipeline (options loader, queues, keyframe store, Pipeline) arrives with the system issue.
add_executable(dualgrid main.cc info_command.cc)
target_link_libraries(dualgrid PRIVATE dg_defaults dg::io CLI11::CLI11 nlohmann_json::nlohmann_json)
