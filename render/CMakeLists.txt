# motiontf_render: the paper's Raycast stage (raycast/) and its TF designs
# (tf/), the Compose stage (compose/), and the one frame pipeline that
# strings attributes, ray cast and compose together (pipeline/). No Qt, no
# VTK: it runs headless.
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
)
target_include_directories(motiontf_render PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/tf ${CMAKE_CURRENT_SOURCE_DIR}/raycast ${CMAKE_CURRENT_SOURCE_DIR}/compose
  ${CMAKE_CURRENT_SOURCE_DIR}/pipeline)
target_link_libraries(motiontf_render PUBLIC motiontf_processing PRIVATE motiontf_resources nlohmann_json::nlohmann_json)
