# motiontf_gui: the embeddable viewer widgets (Qt); motiontf: the application
# and command-line entry points. gui -> render -> processing -> dicom.
set(CMAKE_AUTOMOC ON)
add_library(motiontf_gui
  SeriesTableModel.cpp
  SeriesTableModel.h
)
target_include_directories(motiontf_gui PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(motiontf_gui PUBLIC motiontf_render Qt5::Widgets)

add_executable(motiontf app/main.cpp app/CommandSupport.cpp app/InfoCommand.cpp app/PhantomCommand.cpp app/FlowCommand.cpp app/RenderCommand.cpp)
target_link_libraries(motiontf PRIVATE motiontf_gui CLI11::CLI11)
