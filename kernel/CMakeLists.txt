# The compiled step kernel (step_kernel.cpp), a nanobind module on the pin wheel's own
# libpinocchio. Built by the top-level CMakeLists.txt as a separate project, so that a
# failure here leaves the package pure Python (sim/step_kernel.py falls back).
cmake_minimum_required(VERSION 3.18)
project(harpy_kernel LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.11 COMPONENTS Interpreter Development.Module REQUIRED)
find_package(nanobind CONFIG REQUIRED)
find_package(pinocchio CONFIG REQUIRED)

nanobind_add_module(_harpy_kernel NB_STATIC step_kernel.cpp)
target_link_libraries(_harpy_kernel PRIVATE pinocchio::pinocchio)
# the Python reference rounds every product: no fused multiply-add, no fast-math
target_compile_options(_harpy_kernel PRIVATE -O2 -ffp-contract=off -fno-fast-math)
# at run time libpinocchio is the one `import pinocchio` has loaded (same soname); the
# rpath finds the wheel's copy beside site-packages/sim/ where nothing is loaded yet
set_target_properties(_harpy_kernel PROPERTIES
  INSTALL_RPATH "$ORIGIN/../cmeel.prefix/lib" BUILD_WITH_INSTALL_RPATH ON)
