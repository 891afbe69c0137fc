# libFuzzer targets (DG_FUZZ=ON, clang only; docs/reliability.md, scripts/fuzz.sh). The top-level
# CMakeLists instruments every library with -fsanitize=fuzzer-no-link,address,undefined; the
# targets here add the libFuzzer main. `cmake --build <dir> --target dg_fuzz` builds them all.
set(DG_FUZZ_TARGETS kitti_calib trajectory sevenscenes_pose posed_manifest config ply checkpoint)
add_custom_target(dg_fuzz)
foreach(target IN LISTS DG_FUZZ_TARGETS)
  add_executable(dg_fuzz_${target} fuzz_${target}.cc)
  target_link_libraries(dg_fuzz_${target} PRIVATE dg_defaults dg::io dg::pipeline)
  target_link_options(dg_fuzz_${target} PRIVATE -fsanitize=fuzzer)
  add_dependencies(dg_fuzz dg_fuzz_${target})
endforeach()
