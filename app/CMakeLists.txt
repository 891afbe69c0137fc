# dg::pipeline: the config loader, the shared mapping setup, queues, the keyframe store and the
# Pipeline that owns the threads of `dualgrid run`. Threads live only here (DESIGN.md).
dg_add_library(pipeline
  SOURCES ba_landmarks.cc config.cc mapping_setup.cc keyframe_store.cc pipeline.cc checkpoint.cc
  PUBLIC_DEPS dg::core dg::io dg::mapping dg::tracking dg::optimization
  PRIVATE_DEPS yaml-cpp opencv_imgcodecs opencv_imgproc)

add_executable(dualgrid main.cc bench_command.cc bench_filters_command.cc bench_tracking_command.cc eval_command.cc experiment_command.cc
                        experiment_convergence.cc experiment_farsighted.cc experiment_noise_room.cc experiment_pose_noise.cc
                        fuse_command.cc info_command.cc plots.cc run_command.cc synth_command.cc track_command.cc vocabulary_command.cc)
target_link_libraries(dualgrid PRIVATE dg_defaults dg::pipeline dg::io dg::tracking dg::mapping dg::eval CLI11::CLI11
                      opencv_imgcodecs nlohmann_json::nlohmann_json TBB::tbb)
target_compile_definitions(dualgrid PRIVATE DG_SCRIPTS_DIR="${PROJECT_SOURCE_DIR}/scripts"
                                           DG_CONFIGS_DIR="${PROJECT_SOURCE_DIR}/configs")
# ThreadSanitizer builds: TBB without worker threads (the file says why).
if(DG_TSAN)
  target_sources(dualgrid PRIVATE tsan_serial_tbb.cc)
endif()
