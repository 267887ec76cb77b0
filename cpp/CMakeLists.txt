# Two static libraries; sources are collected by area, so a new concept is a new header + source, no edit here.
# - nova_core: the onboard core (geometry, perception, estimation, control). It knows nothing of the simulator.
# - nova_sim: the simulator's kernels (ray casting, stereo model, render decoding, vehicle plant), only when
#   NOVA_BUILD_SIM is ON; it never enters the onboard core.
file(GLOB_RECURSE NOVA_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
file(GLOB_RECURSE NOVA_CORE_HEADERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/include/nova/*.hpp)
list(FILTER NOVA_CORE_SOURCES EXCLUDE REGEX "/src/sim/")
list(FILTER NOVA_CORE_HEADERS EXCLUDE REGEX "/include/nova/sim/")

nova_add_library(nova_core nova::core SOURCES ${NOVA_CORE_SOURCES} ${NOVA_CORE_HEADERS})

if(NOVA_BUILD_SIM)
  file(GLOB_RECURSE NOVA_SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/sim/*.cpp)
  file(GLOB_RECURSE NOVA_SIM_HEADERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/include/nova/sim/*.hpp)
  nova_add_library(nova_sim nova::sim SOURCES ${NOVA_SIM_SOURCES} ${NOVA_SIM_HEADERS})
endif()
