cmake_minimum_required(VERSION 3.18...3.31)

if(DEFINED SKBUILD_PROJECT_NAME)
  project(${SKBUILD_PROJECT_NAME} VERSION ${SKBUILD_PROJECT_VERSION} LANGUAGES CXX)
else()
  project(nova VERSION 0.1.0 LANGUAGES CXX)
endif()

option(NOVA_BUILD_TESTS "Build the C++ unit tests (doctest, run with ctest)" OFF)
option(NOVA_BUILD_PYTHON "Build the pybind11 extension nova._core" ON)
option(NOVA_BUILD_SIM "Build the simulator's kernels (nova_sim, nova._core.sim); OFF builds the onboard core alone" ON)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(NovaHelpers)

# Python is needed for the extension, and to locate cmeel-eigen when Eigen is not installed system-wide.
find_package(Python 3.9 COMPONENTS Interpreter Development.Module)
nova_find_eigen()

# Warnings, applied PRIVATE to our own targets through this one variable.
if(MSVC)
  set(NOVA_WARNINGS /W4)
else()
  set(NOVA_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wno-unused-parameter)
endif()

add_subdirectory(cpp)

if(NOVA_BUILD_PYTHON)
  add_subdirectory(bindings)
endif()

if(NOVA_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests/cpp)
endif()
