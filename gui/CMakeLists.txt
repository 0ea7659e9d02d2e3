# motiontf_gui: the embeddable viewer widgets (Qt); motiontf: the application
# and command-line entry points. gui -> render -> processing -> dicom.
set(CMAKE_AUTOMOC ON)
find_package(VTK REQUIRED COMPONENTS CommonCore CommonDataModel FiltersSources GUISupportQt InteractionStyle InteractionWidgets
  RenderingAnnotation RenderingCore RenderingOpenGL2 RenderingFreeType RenderingVolume RenderingVolumeOpenGL2)
add_library(motiontf_gui
  SeriesTableModel.cpp
  SeriesTableModel.h
  RecentStudies.cpp
  RecentStudies.h
  FrameImage.cpp
  FrameImage.h
  OpacityCurveEditor.cpp
  OpacityCurveEditor.h
  StudyInput.cpp
  BackgroundWork.cpp
  BackgroundWork.h
  DesignHistory.cpp
  FrameWorker.cpp
  LoopExport.cpp
  ExportDialog.cpp
  ExportDialog.h
  PacsDialog.cpp
  PacsDialog.h
  LoopExport.h
  SessionFile.cpp
  ViewerControls.cpp
  ViewportScene.cpp
  WindowGrab.cpp
  WindowGrab.h
  StudyViewer.cpp
  StudyViewerDesign.cpp
  StudyViewerFrames.cpp
  StudyViewerImpl.h
  StudyViewer.h
)
target_include_directories(motiontf_gui PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(motiontf_gui PUBLIC motiontf_render Qt5::Widgets PRIVATE motiontf_pacs ${VTK_LIBRARIES} nlohmann_json::nlohmann_json)
vtk_module_autoinit(TARGETS motiontf_gui MODULES ${VTK_LIBRARIES})

add_executable(motiontf app/main.cpp app/CommandSupport.cpp app/InfoCommand.cpp app/PhantomCommand.cpp app/FlowCommand.cpp app/RenderCommand.cpp app/ExportCommand.cpp app/ProcessCommand.cpp app/BatchCommand.cpp app/PacsCommand.cpp app/Window.cpp)
target_compile_definitions(motiontf PRIVATE MOTIONTF_VERSION="${PROJECT_VERSION}")
target_link_libraries(motiontf PRIVATE motiontf_gui motiontf_pacs CLI11::CLI11 nlohmann_json::nlohmann_json ${VTK_LIBRARIES})
vtk_module_autoinit(TARGETS motiontf MODULES ${VTK_LIBRARIES})
