cmake_minimum_required(VERSION 3.18)
project(exodyn LANGUAGES CXX)

# Package data: the leg models in urdf/ are installed inside the exodyn package so that a
# non-editable install finds them (exodyn/_data/urdf).
install(DIRECTORY urdf/ DESTINATION exodyn/_data/urdf FILES_MATCHING PATTERN "*.urdf")

# ---------------------------------------------------------------------------------------------
# Native backend: nanobind extension exodyn._native, linked against Pinocchio's C++ library
# from the `pin` wheel (a cmeel wheel: everything lives under site-packages/cmeel.prefix).
# See docs/native_build.md.
# ---------------------------------------------------------------------------------------------
option(EXODYN_BUILD_NATIVE "Build the nanobind/Pinocchio extension exodyn._native" ON)
if(NOT EXODYN_BUILD_NATIVE)
  message(STATUS "exodyn: EXODYN_BUILD_NATIVE=OFF, skipping exodyn._native")
  return()
endif()

# Persistent build dirs (editable installs use build/editable-*/ in the source tree) must never
# be committed: make git ignore the whole build directory.
if(NOT EXISTS "${CMAKE_BINARY_DIR}/.gitignore")
  file(WRITE "${CMAKE_BINARY_DIR}/.gitignore" "# created by exodyn's CMakeLists.txt\n*\n")
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# scikit-build-core passes Python_EXECUTABLE (the build environment's interpreter).
find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)

# --- nanobind (pip package `nanobind`) -------------------------------------------------------
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_VARIABLE _exodyn_nanobind_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE
  RESULT_VARIABLE _exodyn_nanobind_rc
  ERROR_QUIET)
if(NOT _exodyn_nanobind_rc EQUAL 0 OR NOT EXISTS "${_exodyn_nanobind_dir}")
  message(FATAL_ERROR
    "exodyn: nanobind not found: '${Python_EXECUTABLE} -m nanobind --cmake_dir' failed. "
    "Install the build requirement `nanobind` (listed in pyproject.toml [build-system] "
    "requires), or build with build isolation.")
endif()

# --- cmeel prefix of the `pin` wheel (Pinocchio, Boost, ...) ---------------------------------
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m cmeel cmake
  OUTPUT_VARIABLE _exodyn_cmeel_prefix
  OUTPUT_STRIP_TRAILING_WHITESPACE
  RESULT_VARIABLE _exodyn_cmeel_rc
  ERROR_QUIET)
if(NOT _exodyn_cmeel_rc EQUAL 0 OR _exodyn_cmeel_prefix STREQUAL "")
  message(FATAL_ERROR
    "exodyn: '${Python_EXECUTABLE} -m cmeel cmake' failed: the `cmeel` package (pulled in "
    "by `pin==4.1.0`) is missing from the build environment. Install the build requirements "
    "listed in pyproject.toml [build-system] requires: pin==4.1.0, cmeel-eigen, "
    "cmeel-urdfdom-headers, nanobind, scikit-build-core.")
endif()
# `python -m cmeel cmake` may print several prefixes separated by the path separator.
string(REPLACE ":" ";" _exodyn_cmeel_prefix "${_exodyn_cmeel_prefix}")
message(STATUS "exodyn: cmeel prefix: ${_exodyn_cmeel_prefix}")

# A reused build directory (editable installs keep one) may hold cache entries (pinocchio_DIR,
# Boost_*, nanobind_DIR, ...) that point into an earlier build environment, e.g. a deleted
# isolated-build overlay. When the cmeel prefix or nanobind location changes, drop every cache
# entry that refers to the old location so that find_package searches again.
get_cmake_property(_exodyn_cache_vars CACHE_VARIABLES)
foreach(_loc_var _exodyn_cmeel_prefix _exodyn_nanobind_dir)
  set(_old "${EXODYN_LAST_${_loc_var}}")
  if(_old AND NOT _old STREQUAL "${${_loc_var}}")
    message(STATUS "exodyn: build environment changed (${_old} -> ${${_loc_var}}), "
                   "dropping stale cache entries")
    foreach(_old_path IN LISTS _old)
      foreach(_v IN LISTS _exodyn_cache_vars)
        string(FIND "${${_v}}" "${_old_path}" _pos)
        if(NOT _pos EQUAL -1 AND NOT _v MATCHES "^EXODYN_LAST_")
          unset(${_v} CACHE)
        endif()
      endforeach()
    endforeach()
  endif()
  set(EXODYN_LAST_${_loc_var} "${${_loc_var}}" CACHE INTERNAL "")
endforeach()

find_package(nanobind CONFIG REQUIRED PATHS "${_exodyn_nanobind_dir}" NO_DEFAULT_PATH)

# --- Pinocchio (pip package `pin`) ------------------------------------------------------------
list(PREPEND CMAKE_PREFIX_PATH ${_exodyn_cmeel_prefix})
set(Boost_NO_WARN_NEW_VERSIONS ON)  # CMake 3.25 does not know Boost 1.90: harmless warning

# Check the two build requirements that `pin` does not pull in before pinocchio's config asks
# for them, so that the error names the missing pip package.
find_package(Eigen3 CONFIG QUIET)
if(NOT Eigen3_FOUND)
  message(FATAL_ERROR
    "exodyn: Eigen3 CMake config not found under the cmeel prefix (${_exodyn_cmeel_prefix}). "
    "Install the pip package `cmeel-eigen` (a [build-system] requirement of exodyn).")
endif()
find_package(urdfdom_headers CONFIG QUIET)
if(NOT urdfdom_headers_FOUND)
  message(FATAL_ERROR
    "exodyn: urdfdom_headers CMake config not found under the cmeel prefix "
    "(${_exodyn_cmeel_prefix}). Install the pip package `cmeel-urdfdom-headers` "
    "(a [build-system] requirement of exodyn).")
endif()

# Not QUIET: on failure CMake prints which dependency of pinocchioConfig.cmake is missing.
find_package(pinocchio 4.1.0 EXACT CONFIG)
if(NOT pinocchio_FOUND)
  message(FATAL_ERROR
    "exodyn: Pinocchio 4.1.0 CMake config (pinocchioConfig.cmake) not found or unusable under "
    "the cmeel prefix (${_exodyn_cmeel_prefix}). The build needs the pip packages "
    "pin==4.1.0 (exactly this version), cmeel-eigen and cmeel-urdfdom-headers, plus a C++17 "
    "compiler with OpenMP. The find_package output above names the underlying cause.")
endif()
message(STATUS "exodyn: Pinocchio ${pinocchio_VERSION} from ${pinocchio_DIR}")
# Set to 2 by [tool.scikit-build.env] in pyproject.toml (each Pinocchio TU needs ~2.5 GB).
message(STATUS "exodyn: CMAKE_BUILD_PARALLEL_LEVEL=$ENV{CMAKE_BUILD_PARALLEL_LEVEL}")

# --- the extension ---------------------------------------------------------------------------
# NOMINSIZE: nanobind defaults to -Os for the module; the Pinocchio numerics want -O3.
nanobind_add_module(_native NB_STATIC NOMINSIZE
  native/exodyn_native.cpp native/walking_bindings.cpp native/walking_arc_bindings.cpp
  native/types.hpp native/failure.hpp native/trajectory.hpp native/hydraulics.hpp
  native/projection.hpp native/observer.hpp native/linalg.hpp native/leg.hpp native/plant.hpp
  native/base.hpp native/high_level.hpp native/regressor.hpp native/middle_level.hpp
  native/low_level.hpp native/controller_set.hpp native/config.hpp native/loop.hpp
  native/timing.hpp native/controller_config.hpp native/controller_binding.hpp
  native/plant_stepper.hpp native/step_failure.hpp
  native/walking_gait.hpp native/walking_model.hpp native/walking_plant.hpp
  native/walking_measurement.hpp native/walking_config.hpp native/walking_log.hpp
  native/walking_task_model.hpp native/walking_arc.hpp native/walking_friction.hpp)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  # Warnings-free with -Wall -Wextra (Pinocchio/Eigen/nanobind headers are not ours). The
  # floating-point semantics stay IEEE (no -ffast-math, no FMA contraction): the native backend
  # must reproduce the Python reference's arithmetic (docs/native_backend.md).
  target_compile_options(_native PRIVATE -Wall -Wextra -ffp-contract=off)
endif()
target_link_libraries(_native PRIVATE pinocchio::pinocchio_default pinocchio::pinocchio_parsers)
target_compile_definitions(_native PRIVATE
  EXODYN_PINOCCHIO_CMAKE_VERSION="${pinocchio_VERSION}")
# Installed as site-packages/exodyn/_native*.so; the pin wheel's libraries live in
# site-packages/cmeel.prefix/lib.
set(_exodyn_rpath "$ORIGIN/../cmeel.prefix/lib")
if(SKBUILD_STATE STREQUAL "editable")
  # Editable rebuild mode (-Ceditable.rebuild=true) loads the module from the build tree, where
  # $ORIGIN/../cmeel.prefix does not exist: fall back to the (non-isolated, stable) build
  # environment's prefix. exodyn/__init__.py importing pinocchio first also covers this.
  foreach(_p IN LISTS _exodyn_cmeel_prefix)
    list(APPEND _exodyn_rpath "${_p}/lib")
  endforeach()
endif()
set_target_properties(_native PROPERTIES INSTALL_RPATH "${_exodyn_rpath}")
install(TARGETS _native LIBRARY DESTINATION exodyn)
