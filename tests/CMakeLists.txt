find_package(GTest REQUIRED)
include(GoogleTest)

add_library(dg_test_support STATIC support/test_support.cc)
target_link_libraries(dg_test_support PUBLIC dg_defaults dg::core GTest::gtest)
# PRIVATE: only test_support.cc reads them; absolute paths on every test's command line would
# make each fresh clone (CI) miss ccache for every test file.
target_compile_definitions(dg_test_support PRIVATE DG_SHARED_DATA_DIR="${DG_SHARED_DATA_DIR}"
                                                   DG_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# One executable per module keeps relinks small; files are tests/unit/<module>_*_test.cc.
file(GLOB DG_CORE_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/core_*_test.cc)
file(GLOB DG_IO_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/io_*_test.cc)
file(GLOB DG_MAPPING_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/mapping_*_test.cc)
file(GLOB DG_TRACKING_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/tracking_*_test.cc)
file(GLOB DG_OPTIMIZATION_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/optimization_*_test.cc)
file(GLOB DG_EVAL_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/eval_*_test.cc)
file(GLOB DG_APP_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/unit/app_*_test.cc)

function(dg_add_test_executable name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  if(NOT ARG_SOURCES)
    return()
  endif()
  add_executable(${name} ${ARG_SOURCES})
  if(DG_TSAN)
    # TBB without worker threads under ThreadSanitizer (app/tsan_serial_tbb.cc says why).
    target_sources(${name} PRIVATE ${PROJECT_SOURCE_DIR}/app/tsan_serial_tbb.cc)
  endif()
  target_link_libraries(${name} PRIVATE dg_test_support ${ARG_DEPS} GTest::gtest_main GTest::gmock)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60
                       PROPERTIES ENVIRONMENT "DG_BIN_DIR=${PROJECT_BINARY_DIR}/bin")
endfunction()

dg_add_test_executable(dg_core_tests SOURCES ${DG_CORE_TESTS} DEPS dg::core)
dg_add_test_executable(dg_io_tests SOURCES ${DG_IO_TESTS} DEPS dg::io ${DG_OPENCV_LIBS} opencv_features2d)
dg_add_test_executable(dg_mapping_tests SOURCES ${DG_MAPPING_TESTS} DEPS dg::mapping dg::eval dg::io)
dg_add_test_executable(dg_tracking_tests SOURCES ${DG_TRACKING_TESTS} DEPS dg::tracking dg::eval dg::io Ceres::ceres opencv_imgproc)
dg_add_test_executable(dg_optimization_tests SOURCES ${DG_OPTIMIZATION_TESTS} DEPS dg::optimization Ceres::ceres)
dg_add_test_executable(dg_eval_tests SOURCES ${DG_EVAL_TESTS} DEPS dg::eval dg::io)
dg_add_test_executable(dg_app_tests SOURCES ${DG_APP_TESTS} DEPS dg::pipeline dg::io dg::eval nlohmann_json::nlohmann_json)
