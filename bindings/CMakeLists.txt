find_package(pybind11 CONFIG REQUIRED)

file(GLOB NOVA_BINDING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
python_add_library(_core MODULE ${NOVA_BINDING_SOURCES} WITH_SOABI)
target_link_libraries(_core PRIVATE nova_core pybind11::headers)
target_compile_options(_core PRIVATE ${NOVA_WARNINGS})
target_compile_definitions(_core PRIVATE NOVA_VERSION_INFO="${PROJECT_VERSION}")
set_target_properties(_core PROPERTIES CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)

install(TARGETS _core DESTINATION nova)
