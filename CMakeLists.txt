# scikit-build-core's entry (pyproject.toml): the package is pure Python plus four optional
# compiled modules (kernel/, nanobind): the step kernel on the pin wheel's libpinocchio
# (installed as sim/physics/_harpy_kernel), the legs' IK on the same (harpy_control/robot/_harpy_ik),
# the flight MPC's tick on ProxQP's headers (harpy_control/flight/_harpy_mpc) and the ERG's update
# on Eigen (harpy_control/erg/_harpy_erg): each beside its Python reference; kernel/ has their
# C++, one folder each (step/, ik/, mpc/, erg/).
#
# They are configured and built here as a project of their own, at configure time, so
# that any failure (no compiler, no Pinocchio CMake config, a compile error) leaves an
# install that succeeds and runs on the Python path (sim/physics/step_kernel.py says so in one
# line; the IK, the MPC and the ERG fall back silently), and a failure of one leaves the others.
# HARPY_KERNEL_BUILD=0 skips them all.
cmake_minimum_required(VERSION 3.18)
project(harpy_control LANGUAGES NONE)

# each module: where it is installed, and what runs where it is not built
set(modules _harpy_kernel _harpy_ik _harpy_mpc _harpy_erg)
set(_harpy_kernel_destination sim/physics)
set(_harpy_kernel_without "the compiled step kernel was not built; the package runs on the Python path")
set(_harpy_ik_destination harpy_control/robot)
set(_harpy_ik_without "the compiled leg IK was not built; the legs' IK runs in Python")
set(_harpy_mpc_destination harpy_control/flight)
set(_harpy_mpc_without "the compiled MPC tick was not built; the flight MPC runs on the Python tick")
set(_harpy_erg_destination harpy_control/erg)
set(_harpy_erg_without "the compiled ERG update was not built; the ERG runs in Python")
if(DEFINED ENV{HARPY_KERNEL_BUILD} AND "$ENV{HARPY_KERNEL_BUILD}" STREQUAL "0")
  message(STATUS "harpy: HARPY_KERNEL_BUILD=0, the compiled modules are not built")
else()
  find_package(Python 3.11 COMPONENTS Interpreter REQUIRED)
  # the kernel refuses to load against another Pinocchio release than it was built on
  # the cmeel prefixes on this interpreter's path: first the one of the pinocchio it
  # imports (the runtime's where pin is installed already, else the build environment's),
  # then the others (the build environment's cmeel-eigen and cmeel-urdfdom-headers)
  execute_process(
    COMMAND "${Python_EXECUTABLE}" -c
      "import pathlib, sys, pinocchio; first = pathlib.Path(pinocchio.__file__).resolve().parents[4]; rest = [p / 'cmeel.prefix' for p in map(pathlib.Path, sys.path) if (p / 'cmeel.prefix').is_dir()]; print(';'.join(dict.fromkeys(str(p) for p in [first, *rest])))"
    OUTPUT_VARIABLE cmeel_prefix OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE rc_pin)
  execute_process(
    COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
    OUTPUT_VARIABLE nanobind_dir OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE rc_nb)
  if(rc_pin EQUAL 0 AND rc_nb EQUAL 0)
    set(kernel_build "${CMAKE_CURRENT_BINARY_DIR}/kernel")
    # each install has its own build environment (pip's isolation): the kernel is built
    # afresh against it, nothing kept from a previous one (its paths are gone)
    file(REMOVE_RECURSE "${kernel_build}")
    message(STATUS "harpy: building the compiled step kernel, leg IK, MPC tick and ERG (about a minute "
                   "on 2 idle cores)")
    # a Pinocchio CMake config whose own dependencies are missing stops the configure even
    # when asked quietly: then once more without it, for the MPC module alone
    set(without "")
    foreach(attempt first without_pinocchio)
      execute_process(
        COMMAND "${CMAKE_COMMAND}" -S "${CMAKE_CURRENT_SOURCE_DIR}/kernel" -B "${kernel_build}"
          -G "${CMAKE_GENERATOR}" -DCMAKE_BUILD_TYPE=Release
          "-DPython_EXECUTABLE=${Python_EXECUTABLE}"
          "-DCMAKE_PREFIX_PATH=${cmeel_prefix};${nanobind_dir}" ${without}
        RESULT_VARIABLE rc_configure)
      if(rc_configure EQUAL 0)
        break()
      endif()
      file(REMOVE_RECURSE "${kernel_build}")
      set(without -DCMAKE_DISABLE_FIND_PACKAGE_pinocchio=ON)
    endforeach()
    if(rc_configure EQUAL 0)
      # both at once; where that fails, each alone, so that one's failure leaves the others
      execute_process(
        COMMAND "${CMAKE_COMMAND}" --build "${kernel_build}" --parallel
        RESULT_VARIABLE rc_build)
      foreach(module ${modules})
        if(NOT rc_build EQUAL 0)
          execute_process(
            COMMAND "${CMAKE_COMMAND}" --build "${kernel_build}" --target ${module}
            RESULT_VARIABLE rc_module)
        endif()
        file(GLOB found "${kernel_build}/${module}*.so")
        if(found AND (rc_build EQUAL 0 OR rc_module EQUAL 0))
          install(FILES ${found} DESTINATION ${${module}_destination})
          set(${module}_built TRUE)
        endif()
      endforeach()
    endif()
  endif()
endif()
foreach(module ${modules})
  if(NOT ${module}_built)
    message(WARNING "harpy: ${${module}_without}")
  endif()
endforeach()
