dg_add_library(core
  SOURCES camera.cc error.cc file_sync.cc log.cc pose.cc timing.cc trajectory.cc
  PUBLIC_DEPS Eigen3::Eigen opencv_core spdlog::spdlog)
