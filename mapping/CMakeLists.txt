# dg::mapping (issue 4, docs/mapping.md): TsdfGrid, integrators, mesh extraction, depth filters.
# Sources are globbed (as in io/) so that each component is one .cc file beside its header.
# OpenVDB stays private: the public headers hide it behind a pimpl; mapping/vdb_types.h is
# included only by mapping/*.cc.
file(GLOB DG_MAPPING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
dg_add_library(mapping
  SOURCES ${DG_MAPPING_SOURCES}
  PUBLIC_DEPS dg::core opencv_core
  PRIVATE_DEPS OpenVDB::openvdb TBB::tbb)
