dg_add_library(eval
  SOURCES distance_stats.cc reports.cc surface_eval.cc trajectory_eval.cc
  PUBLIC_DEPS dg::core dg::io nlohmann_json::nlohmann_json
  PRIVATE_DEPS CGAL::CGAL TBB::tbb)
