add_library(nova_doctest STATIC doctest_main.cpp)
target_include_directories(nova_doctest PUBLIC ${PROJECT_SOURCE_DIR}/cpp/third_party/doctest ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(nova_doctest PUBLIC Eigen3::Eigen)

# One ctest binary per concept: tests/cpp/<concept>_test.cpp link the onboard core alone; tests/cpp/sim/ the
# simulator's kernels too (only with NOVA_BUILD_SIM).
file(GLOB NOVA_CPP_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
foreach(test_source ${NOVA_CPP_TESTS})
  get_filename_component(test_name ${test_source} NAME_WE)
  nova_add_test(${test_name} SOURCES ${test_source})
endforeach()

if(NOVA_BUILD_SIM)
  file(GLOB NOVA_SIM_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/sim/*_test.cpp)
  foreach(test_source ${NOVA_SIM_TESTS})
    get_filename_component(test_name ${test_source} NAME_WE)
    nova_add_test(${test_name} SOURCES ${test_source} LIBS nova_sim)
  endforeach()
endif()
