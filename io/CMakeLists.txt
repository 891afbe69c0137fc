# Sources are globbed so that each reader / writer is one .cc file beside its header;
# synth/ is the synthetic world generator (issue 3).
file(GLOB DG_IO_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/synth/*.cc)
dg_add_library(io
  SOURCES ${DG_IO_SOURCES}
  PUBLIC_DEPS dg::core nlohmann_json::nlohmann_json
  PRIVATE_DEPS ${DG_OPENCV_LIBS} yaml-cpp TBB::tbb)
# ThreadSanitizer builds: the synthetic world generator is not instrumented (docs/reliability.md
# "Sanitizer builds"). It is the tests' data source and runs on one thread before any pipeline
# thread starts (TBB is serial in that build, app/tsan_serial_tbb.cc), so TSan has nothing to
# check in it, and its ray casting under TSan made up most of the stage's time (a 20-frame room:
# 130 s under load).
if(DG_TSAN)
  file(GLOB DG_IO_SYNTH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/synth/*.cc)
  set_source_files_properties(${DG_IO_SYNTH_SOURCES} PROPERTIES COMPILE_OPTIONS -fno-sanitize=thread)
endif()
