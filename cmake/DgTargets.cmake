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
# ThreadSanitizer (docs/reliability.md "Sanitizer builds"): -g for file:line in the reports; -O2
# in place of Release's -O3 (TSan's documented range is -O1..-O2: deeper inlining blurs the
# stacks). Debug keeps -O0; RelWithDebInfo already is -O2 -g. -fdebug-prefix-map keeps absolute
# paths out of the debug info, so ccache (CCACHE_BASEDIR) also hits from a fresh clone elsewhere.
if(DG_TSAN)
  target_compile_options(dg_defaults INTERFACE -fsanitize=thread -g -fno-omit-frame-pointer
                                               -fdebug-prefix-map=${PROJECT_SOURCE_DIR}=.
                                               $<$<CONFIG:Release>:-O2>)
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
