integrator: "weighted"
voxel_size_m: 2e-2
