# The compiled kernels, nanobind modules built by the top-level CMakeLists.txt as a separate
# project, so that a failure here leaves the package pure Python:
#
# - _harpy_kernel (step_kernel.cpp), the simulation's steps on the pin wheel's own
#   libpinocchio (sim/physics/step_kernel.py falls back);
# - _harpy_ik (leg_ik.cpp), the legs' IK on the same libpinocchio
#   (harpy_control/robot/leg_ik.py falls back);
# - _harpy_mpc (mpc_kernel.cpp), the flight MPC's tick on ProxQP's header-only dense solver
#   and Eigen, no Pinocchio (harpy_control/flight/mpc.py falls back);
# - _harpy_erg (erg_kernel.cpp), the ERG's update on Eigen
#   (harpy_control/erg/governor.py falls back).
#
# Each is configured only where what it needs is found, and built as its own target.
cmake_minimum_required(VERSION 3.18)
project(harpy_kernel LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.11 COMPONENTS Interpreter Development.Module REQUIRED)
find_package(nanobind CONFIG REQUIRED)

find_package(pinocchio CONFIG QUIET)
if(pinocchio_FOUND)
  nanobind_add_module(_harpy_kernel NB_STATIC step/step_kernel.cpp)
  target_link_libraries(_harpy_kernel PRIVATE pinocchio::pinocchio)
  # the Python reference rounds every product: no fused multiply-add, no fast-math
  target_compile_options(_harpy_kernel PRIVATE -O2 -ffp-contract=off -fno-fast-math)
  # at run time libpinocchio is the one `import pinocchio` has loaded (same soname); the
  # rpath finds the wheel's copy beside site-packages/sim/ where nothing is loaded yet
  set_target_properties(_harpy_kernel PROPERTIES
    INSTALL_RPATH "$ORIGIN/../../cmeel.prefix/lib" BUILD_WITH_INSTALL_RPATH ON)
  nanobind_add_module(_harpy_ik NB_STATIC ik/leg_ik.cpp)
  target_link_libraries(_harpy_ik PRIVATE pinocchio::pinocchio)
  target_compile_options(_harpy_ik PRIVATE -O2 -ffp-contract=off -fno-fast-math)
  set_target_properties(_harpy_ik PROPERTIES
    INSTALL_RPATH "$ORIGIN/../../cmeel.prefix/lib" BUILD_WITH_INSTALL_RPATH ON)
else()
  message(WARNING "harpy: Pinocchio's CMake config is missing or incomplete; the step kernel "
                  "and the leg IK are not configured")
endif()

# the MPC: ProxQP's headers (the proxsuite wheel's cmeel prefix) and Eigen's (cmeel-eigen);
# the headers only, not proxsuite's CMake target (it asks for cereal, which the tick does
# not use)
find_package(Eigen3 CONFIG QUIET)
find_path(PROXSUITE_INCLUDE_DIR proxsuite/proxqp/dense/dense.hpp)
if(Eigen3_FOUND AND PROXSUITE_INCLUDE_DIR)
  nanobind_add_module(_harpy_mpc NB_STATIC mpc/mpc_kernel.cpp)
  target_include_directories(_harpy_mpc PRIVATE "${PROXSUITE_INCLUDE_DIR}")
  target_link_libraries(_harpy_mpc PRIVATE Eigen3::Eigen)
  # matched to the Python tick to rounding, not bit for bit (tests/twins/test_mpc_kernel.py)
  target_compile_options(_harpy_mpc PRIVATE -O2 -fno-fast-math)
  # numpy's headers (numpy is in every environment pin is): the tick reads its arrays'
  # fields and makes its results with numpy's C API; without them, it takes its arrays
  # through the buffer protocol and nanobind exports its results
  execute_process(
    COMMAND "${Python_EXECUTABLE}" -c "import numpy; print(numpy.get_include())"
    OUTPUT_VARIABLE NUMPY_INCLUDE_DIR OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE rc_numpy)
  if(rc_numpy EQUAL 0 AND EXISTS "${NUMPY_INCLUDE_DIR}/numpy/ndarraytypes.h")
    target_include_directories(_harpy_mpc PRIVATE "${NUMPY_INCLUDE_DIR}")
    target_compile_definitions(_harpy_mpc PRIVATE HARPY_NUMPY_HEADERS)
  else()
    message(STATUS "harpy: numpy's headers not found; the MPC tick takes its arrays through "
                   "the buffer protocol")
  endif()
else()
  message(WARNING "harpy: Eigen3 (${Eigen3_FOUND}) or ProxQP's headers "
                  "(${PROXSUITE_INCLUDE_DIR}) not found; the MPC kernel is not configured")
endif()

# the ERG's update: Eigen alone, matched to the Python to rounding (tests/twins/test_erg_kernel.py)
if(Eigen3_FOUND)
  nanobind_add_module(_harpy_erg NB_STATIC erg/erg_kernel.cpp)
  target_link_libraries(_harpy_erg PRIVATE Eigen3::Eigen)
  target_compile_options(_harpy_erg PRIVATE -O2 -ffp-contract=off -fno-fast-math)
else()
  message(WARNING "harpy: Eigen3 not found; the ERG kernel is not configured")
endif()
