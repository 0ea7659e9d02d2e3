# Benchmarks: run by hand (`make bench`), never as timed unit tests.
add_executable(bench_import ImportBench.cpp)
target_link_libraries(bench_import PRIVATE motiontf_dicom)
add_executable(bench_phantom PhantomBench.cpp)
target_link_libraries(bench_phantom PRIVATE motiontf_processing)

# Flow accuracy vs time, beside ITK demons and OpenCV.
find_package(ITK 5.2 REQUIRED COMPONENTS ITKCommon ITKPDEDeformableRegistration ITKDisplacementField)
include(${ITK_USE_FILE})
find_package(OpenCV REQUIRED COMPONENTS core imgproc video imgcodecs)
# The peers, built once for the benchmarks and the tests that run them.
add_library(motiontf_flowpeers STATIC FlowPeers.cpp)
target_link_libraries(motiontf_flowpeers PUBLIC motiontf_processing ${ITK_LIBRARIES} ${OpenCV_LIBS})
target_include_directories(motiontf_flowpeers PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} PRIVATE ${OpenCV_INCLUDE_DIRS})
add_executable(flow_accuracy FlowAccuracy.cpp)
target_link_libraries(flow_accuracy PRIVATE motiontf_flowpeers CLI11::CLI11)

# Ray casting vs VTK's mappers, and heart visibility (run under xvfb-run).
# The VTK peer lives in tests/support (shared with the comparison test).
add_executable(render_bench RenderBench.cpp)
target_link_libraries(render_bench PRIVATE motiontf_vtkpeer CLI11::CLI11 ${OpenCV_LIBS})
target_include_directories(render_bench PRIVATE ${OpenCV_INCLUDE_DIRS})

# Temporal coherence of the chain of flow (flicker vs history length).
add_executable(compose_bench ComposeBench.cpp)
target_link_libraries(compose_bench PRIVATE motiontf_render CLI11::CLI11)

# Interaction latency of the viewer widget (run under xvfb-run).
find_package(VTK REQUIRED COMPONENTS GUISupportQt RenderingOpenGL2 InteractionStyle RenderingFreeType)
add_executable(viewer_latency ViewerLatencyBench.cpp)
target_link_libraries(viewer_latency PRIVATE motiontf_gui Qt5::Test ${VTK_LIBRARIES})
vtk_module_autoinit(TARGETS viewer_latency MODULES ${VTK_LIBRARIES})

# Motion on real hearts: expert contours carried through the chain of fields, beside the same peers.
add_library(motiontf_contours STATIC SunnybrookContours.cpp)
target_link_libraries(motiontf_contours PUBLIC motiontf_processing)
target_include_directories(motiontf_contours PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
add_executable(contour_bench ContourBench.cpp)
target_link_libraries(contour_bench PRIVATE motiontf_flowpeers motiontf_contours CLI11::CLI11)
target_compile_definitions(contour_bench PRIVATE MOTIONTF_SHARED_DATA="${MOTIONTF_SHARED_DATA}")

# The evaluation report's figure grids and heart-visibility tables (make evaluation).
add_executable(evaluation_bench EvaluationBench.cpp)
target_link_libraries(evaluation_bench PRIVATE motiontf_contours motiontf_render CLI11::CLI11 ${OpenCV_LIBS})
target_include_directories(evaluation_bench PRIVATE ${OpenCV_INCLUDE_DIRS})
target_compile_definitions(evaluation_bench PRIVATE MOTIONTF_SHARED_DATA="${MOTIONTF_SHARED_DATA}")
