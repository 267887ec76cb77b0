# The native core: a static library every consumer links (the extension, the ctest binaries).
# Sources are collected by area; a new concept is a new header + source, no edit here.
file(GLOB_RECURSE NOVA_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
file(GLOB_RECURSE NOVA_CORE_HEADERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/include/nova/*.hpp)

add_library(nova_core STATIC ${NOVA_CORE_SOURCES} ${NOVA_CORE_HEADERS})
add_library(nova::core ALIAS nova_core)
target_include_directories(nova_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(nova_core PUBLIC Eigen3::Eigen)
target_compile_features(nova_core PUBLIC cxx_std_17)
target_compile_options(nova_core PRIVATE ${NOVA_WARNINGS})
