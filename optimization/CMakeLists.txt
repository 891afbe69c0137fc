# dg::optimization (issue 6, docs/optimization.md): reprojection cost functors, the SE(3) pose
# manifold, bundle adjustment (local window / global, SPARSE_SCHUR, Huber, covariances) and
# pose-graph optimisation. Sources are globbed (as in mapping/) so that each component is one .cc
# file beside its header. Ceres stays private: public headers include only ceres/rotation.h
# (header-only templates); ceres.h is included by optimization/*.cc alone.
file(GLOB DG_OPTIMIZATION_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
dg_add_library(optimization
  SOURCES ${DG_OPTIMIZATION_SOURCES}
  PUBLIC_DEPS dg::core
  PRIVATE_DEPS Ceres::ceres)
