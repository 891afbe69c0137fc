# a config
voxel_size_m: 0.01
integrator: rfusion
mesh:
  min_weight: 2.5
