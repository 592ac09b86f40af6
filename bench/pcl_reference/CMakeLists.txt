# pcl_describe: PCL's descriptors of one cloud as JSON, the reference of bench/depth_descriptors.py.
# Built by bench/pcl_reference.py into a cache folder outside the repository; PCL from Debian's libpcl-dev.
cmake_minimum_required(VERSION 3.16)
project(pcl_describe C CXX)  # C: VTK, pulled in by PCLConfig, finds MPI::MPI_C

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(PCL 1.13 REQUIRED COMPONENTS common io search kdtree features)

add_executable(pcl_describe pcl_describe.cpp)
target_include_directories(pcl_describe PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(pcl_describe PRIVATE ${PCL_DEFINITIONS})
target_link_libraries(pcl_describe PRIVATE ${PCL_LIBRARIES})
target_compile_options(pcl_describe PRIVATE -Wall -Wextra)
