# Sources are globbed so that each reader / writer is one .cc file beside its header;
# synth/ is the synthetic world generator (issue 3).
file(GLOB DG_IO_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/synth/*.cc)
dg_add_library(io
  SOURCES ${DG_IO_SOURCES}
  PUBLIC_DEPS dg::core nlohmann_json::nlohmann_json
  PRIVATE_DEPS ${DG_OPENCV_LIBS} yaml-cpp TBB::tbb)
