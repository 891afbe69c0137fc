# Benchmarks and peer comparisons (DG_BENCH=ON). Optional peers (Open3D, PCL, CloudCompare) come
# from `scripts/install-deps.sh --bench`.

# Perturbs a mesh's vertices: the reconstruction side of the CloudCompare cross-check.
add_executable(dg_perturb_mesh perturb_mesh.cc)
target_link_libraries(dg_perturb_mesh PRIVATE dg_defaults dg::io)

# Peers of `dualgrid bench mapping` (app/bench_command.cc runs them from bin/ when present). Each
# links only its peer library and reads the files of bench/bench_files.h. Both are optional.
find_package(Open3D QUIET)
if(Open3D_FOUND)
  add_executable(dg_bench_open3d open3d_tsdf.cc)
  target_link_libraries(dg_bench_open3d PRIVATE dg_defaults Open3D::Open3D)
  message(STATUS "dualgrid bench: Open3D ${Open3D_VERSION} found, building dg_bench_open3d")
else()
  message(STATUS "dualgrid bench: Open3D not found, dg_bench_open3d skipped "
                 "(scripts/install-deps.sh --bench installs libopen3d-dev)")
endif()

# Only common and filters: the io component drags in VTK/MPI configuration errors on Debian 12.
find_package(PCL 1.10 QUIET COMPONENTS common filters)
if(PCL_FOUND)
  add_executable(dg_bench_pcl_sor pcl_sor.cc)
  target_include_directories(dg_bench_pcl_sor SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
  target_compile_definitions(dg_bench_pcl_sor PRIVATE ${PCL_DEFINITIONS})
  target_link_libraries(dg_bench_pcl_sor PRIVATE dg_defaults ${PCL_LIBRARIES})
  message(STATUS "dualgrid bench: PCL ${PCL_VERSION} found, building dg_bench_pcl_sor")
else()
  message(STATUS "dualgrid bench: PCL (common, filters) not found, dg_bench_pcl_sor skipped "
                 "(scripts/install-deps.sh --bench installs libpcl-dev)")
endif()
