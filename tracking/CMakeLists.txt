# dg::tracking (issue 5, docs/tracking.md): features, stereo matching, local map, pose estimation
# (OpenGV RANSAC + Ceres refinement), the Tracker, dense stereo depth. Sources are globbed (as in
# mapping/) so that each component is one .cc file beside its header. OpenGV and Ceres stay
# private: no public header includes them (tracking/stereo_cost.h needs only ceres/rotation.h).
# dg::optimization is public: the motion-only reprojection costs and PinholeParams live in
# optimization/reprojection_cost.h (one definition shared with bundle adjustment, issue 6).
file(GLOB DG_TRACKING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
dg_add_library(tracking
  SOURCES ${DG_TRACKING_SOURCES}
  PUBLIC_DEPS dg::core dg::optimization opencv_core
  PRIVATE_DEPS opencv_imgproc opencv_features2d opencv_calib3d opengv Ceres::ceres)
