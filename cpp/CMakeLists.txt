# Two static libraries; sources are collected by area, so a new concept is a new header + source, no edit here.
# - nova_core: the onboard core (geometry, perception, estimation, control). It knows nothing of the simulator.
# - nova_sim: the simulator's kernels (ray casting, stereo model, render decoding, vehicle plant), only when
#   NOVA_BUILD_SIM is ON; it never enters the onboard core.
file(GLOB_RECURSE NOVA_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
file(GLOB_RECURSE NOVA_CORE_HEADERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/include/nova/*.hpp)
list(FILTER NOVA_CORE_SOURCES EXCLUDE REGEX "/src/sim/")
list(FILTER NOVA_CORE_HEADERS EXCLUDE REGEX "/include/nova/sim/")

add_library(nova_core STATIC ${NOVA_CORE_SOURCES} ${NOVA_CORE_HEADERS})
add_library(nova::core ALIAS nova_core)
target_include_directories(nova_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(nova_core PUBLIC Eigen3::Eigen)
target_compile_features(nova_core PUBLIC cxx_std_17)
target_compile_options(nova_core PRIVATE ${NOVA_WARNINGS})

if(NOVA_BUILD_SIM)
  file(GLOB_RECURSE NOVA_SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/sim/*.cpp)
  file(GLOB_RECURSE NOVA_SIM_HEADERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/include/nova/sim/*.hpp)
  add_library(nova_sim STATIC ${NOVA_SIM_SOURCES} ${NOVA_SIM_HEADERS})
  add_library(nova::sim ALIAS nova_sim)
  target_include_directories(nova_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(nova_sim PUBLIC Eigen3::Eigen)
  target_compile_features(nova_sim PUBLIC cxx_std_17)
  target_compile_options(nova_sim PRIVATE ${NOVA_WARNINGS})
endif()
