# motiontf_render: the paper's Raycast stage (raycast/) and its TF designs
# (tf/), the Compose stage (compose/), and the one frame pipeline that
# strings attributes, ray cast and compose together (pipeline/), and the
# encoders of exported loops (export/, FFmpeg's libraries). No Qt, no VTK:
# it runs headless.
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFMPEG REQUIRED IMPORTED_TARGET libavcodec libavformat libavutil libswscale)
add_library(motiontf_render
  tf/Expression.cpp
  tf/TfDesign.cpp
  raycast/RayCaster.cpp
  raycast/RayCasterReference.cpp
  raycast/RayCasterOpenCL.cpp
  raycast/FrameVolumes.cpp
  compose/Compose.cpp
  compose/ComposeReference.cpp
  compose/ComposeOpenCL.cpp
  compose/Composer.cpp
  pipeline/FrameCycle.cpp
  pipeline/FramePipeline.cpp
  export/LoopEncoder.cpp
)
target_include_directories(motiontf_render PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/tf ${CMAKE_CURRENT_SOURCE_DIR}/raycast ${CMAKE_CURRENT_SOURCE_DIR}/compose
  ${CMAKE_CURRENT_SOURCE_DIR}/pipeline ${CMAKE_CURRENT_SOURCE_DIR}/export)
target_link_libraries(motiontf_render PUBLIC motiontf_processing PRIVATE motiontf_resources nlohmann_json::nlohmann_json PkgConfig::FFMPEG)
