# Helpers shared by NOVA's CMake files.

# Find Eigen3: a system install (Debian libeigen3-dev) or the cmeel-eigen wheel in the running Python environment.
macro(nova_find_eigen)
  find_package(Eigen3 3.3 QUIET NO_MODULE)
  if(NOT TARGET Eigen3::Eigen AND Python_EXECUTABLE)
    execute_process(
      COMMAND ${Python_EXECUTABLE} -m cmeel cmake
      OUTPUT_VARIABLE _nova_cmeel_prefix
      OUTPUT_STRIP_TRAILING_WHITESPACE
      ERROR_QUIET
      RESULT_VARIABLE _nova_cmeel_rc)
    if(_nova_cmeel_rc EQUAL 0 AND _nova_cmeel_prefix)
      list(APPEND CMAKE_PREFIX_PATH "${_nova_cmeel_prefix}")
      message(STATUS "NOVA: looking for Eigen3 in the cmeel prefix ${_nova_cmeel_prefix}")
    endif()
    find_package(Eigen3 3.3 NO_MODULE)
  endif()
  if(NOT TARGET Eigen3::Eigen)
    message(FATAL_ERROR "NOVA needs Eigen >= 3.3: `pip install cmeel-eigen` or `apt-get install libeigen3-dev`")
  endif()
endmacro()

# nova_add_library(<name> <alias> SOURCES <files...>): one of NOVA's static libraries (Eigen, C++17, the include
# folder cpp/include, our warnings PRIVATE).
function(nova_add_library name alias)
  cmake_parse_arguments(ARG "" "" "SOURCES" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES})
  add_library(${alias} ALIAS ${name})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR}/cpp/include)
  target_link_libraries(${name} PUBLIC Eigen3::Eigen)
  target_compile_features(${name} PUBLIC cxx_std_17)
  target_compile_options(${name} PRIVATE ${NOVA_WARNINGS})
endfunction()

# nova_add_test(<name> SOURCES <files...> [LIBS <targets...>]): one doctest executable linked to nova_core (and
# LIBS), registered with ctest.
function(nova_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE nova_core ${ARG_LIBS} nova_doctest)
  target_compile_options(${name} PRIVATE ${NOVA_WARNINGS})
  add_test(NAME ${name} COMMAND ${name})
endfunction()
