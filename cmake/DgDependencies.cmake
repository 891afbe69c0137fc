# Every dependency is a Debian 12 package installed by scripts/install-deps.sh.

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 REQUIRED)
find_package(TBB REQUIRED)
find_package(Ceres REQUIRED)
find_package(opengv REQUIRED)

# OpenVDB ships only a Find module on Debian.
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(OpenVDB REQUIRED)
set(BUILD_SHARED_LIBS OFF)  # FindOpenVDB may have switched it on.

find_package(CGAL REQUIRED)

# OpenCV's imported targets have no namespace; collect what we use.
set(DG_OPENCV_LIBS opencv_core opencv_imgproc opencv_imgcodecs)
