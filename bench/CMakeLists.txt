# Benchmarks and peer comparisons (DG_BENCH=ON). Optional peers (Open3D, PCL, CloudCompare) come
# from `scripts/install-deps.sh --bench`.

# Perturbs a mesh's vertices: the reconstruction side of the CloudCompare cross-check.
add_executable(dg_perturb_mesh perturb_mesh.cc)
target_link_libraries(dg_perturb_mesh PRIVATE dg_defaults dg::io)
