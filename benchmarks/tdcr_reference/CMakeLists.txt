# A driver for the TDCR benchmark's reference implementation (SvenLilge/tdcr-modeling), built
# beside a checkout of it; that code is not part of continuumkit. Debian: cmake, g++,
# libeigen3-dev, libgsl-dev.
#   cmake -S benchmarks/tdcr_reference -B /tmp/tdcr-build -DTDCR_MODELING_DIR=/path/to/tdcr-modeling
#   cmake --build /tmp/tdcr-build
#   CONTINUUMKIT_TDCR_REFERENCE=/tmp/tdcr-build/tdcr-driver continuumkit bench --only tdcr
# It reads load cases "t1 .. t6 fx fy fz lx ly lz" from stdin and prints, per model, a line
# "model success x y z seconds".
cmake_minimum_required(VERSION 3.2)
project(tdcr-driver CXX)
set(CMAKE_BUILD_TYPE Release)
set(TDCR_MODELING_DIR "" CACHE PATH "a checkout of SvenLilge/tdcr-modeling")
if(NOT TDCR_MODELING_DIR)
  message(FATAL_ERROR "give -DTDCR_MODELING_DIR=/path/to/tdcr-modeling")
endif()
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(GSL REQUIRED)
include_directories(${TDCR_MODELING_DIR}/c++/include)
file(GLOB CPP_FILES ${TDCR_MODELING_DIR}/c++/src/*.cpp)
add_executable(tdcr-driver driver.cpp ${CPP_FILES})
target_link_libraries(tdcr-driver Eigen3::Eigen GSL::gsl)
