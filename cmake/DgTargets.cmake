# Target defaults shared by every dualgrid library and executable.

if(DG_ASAN AND DG_TSAN)
  message(FATAL_ERROR "DG_ASAN and DG_TSAN cannot be combined")
endif()

add_library(dg_defaults INTERFACE)
target_compile_features(dg_defaults INTERFACE cxx_std_17)
target_include_directories(dg_defaults INTERFACE ${PROJECT_SOURCE_DIR})
target_compile_options(dg_defaults INTERFACE -Wall -Wextra -Wpedantic -Wno-unused-parameter)
if(DG_WERROR)
  target_compile_options(dg_defaults INTERFACE -Werror)
endif()
if(DG_ASAN)
  target_compile_options(dg_defaults INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer
                                               -fno-sanitize-recover=undefined)
  target_link_options(dg_defaults INTERFACE -fsanitize=address,undefined)
endif()
if(DG_TSAN)
  target_compile_options(dg_defaults INTERFACE -fsanitize=thread -fno-omit-frame-pointer)
  target_link_options(dg_defaults INTERFACE -fsanitize=thread)
endif()

# dg_add_library(<module> SOURCES ... PUBLIC_DEPS ... PRIVATE_DEPS ...)
# Creates the static library dg_<module> with alias dg::<module>.
function(dg_add_library module)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  # STATIC explicitly: FindOpenVDB switches BUILD_SHARED_LIBS on in our scope.
  add_library(dg_${module} STATIC ${ARG_SOURCES})
  add_library(dg::${module} ALIAS dg_${module})
  target_link_libraries(dg_${module} PUBLIC dg_defaults ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
endfunction()
