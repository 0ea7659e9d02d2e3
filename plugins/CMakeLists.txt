# motiontf as a plugin of other hosts.
# The Orthanc plugin: a shared module Orthanc loads from its "Plugins"
# configuration; it runs the motiontf executable for every render, so it
# links nothing of ours (Debian's orthanc-dev gives the plugin SDK header).
find_path(ORTHANC_SDK_INCLUDE_DIR orthanc/OrthancCPlugin.h)
if(NOT ORTHANC_SDK_INCLUDE_DIR)
  message(FATAL_ERROR "The Orthanc plugin SDK (orthanc/OrthancCPlugin.h) is missing: tools/install-deps.sh installs orthanc-dev")
endif()
find_package(Threads REQUIRED)
add_library(motiontf_orthanc MODULE orthanc/MotionTfOrthanc.cpp)
target_include_directories(motiontf_orthanc PRIVATE ${ORTHANC_SDK_INCLUDE_DIR})
target_link_libraries(motiontf_orthanc PRIVATE nlohmann_json::nlohmann_json Threads::Threads)
target_compile_definitions(motiontf_orthanc PRIVATE MOTIONTF_VERSION="${PROJECT_VERSION}")
set_target_properties(motiontf_orthanc PROPERTIES PREFIX "lib" OUTPUT_NAME "motiontf_orthanc")

# The desktop plugin: a QPluginLoader-loadable library holding the viewer
# behind the Qt-only interface of qt/MotionTfViewerApi.h.
add_library(motiontf_viewer MODULE qt/MotionTfViewerPlugin.cpp qt/MotionTfViewerApi.h)
set_target_properties(motiontf_viewer PROPERTIES AUTOMOC ON)
target_include_directories(motiontf_viewer PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/qt)
target_link_libraries(motiontf_viewer PRIVATE motiontf_gui Qt5::Widgets)
