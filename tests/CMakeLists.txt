find_package(GTest REQUIRED)
# A sanitizer build runs several times slower: its GUI tests get longer.
if(MOTIONTF_SANITIZE)
  set(MOTIONTF_GUI_TIMEOUT 3000)
else()
  set(MOTIONTF_GUI_TIMEOUT 300)
endif()
find_program(XVFB_RUN xvfb-run REQUIRED)
find_program(DCM2NIIX dcm2niix)
find_program(DCMDUMP dcmdump)

add_library(motiontf_testsupport INTERFACE)
target_include_directories(motiontf_testsupport INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_compile_definitions(motiontf_testsupport INTERFACE
  MOTIONTF_SHARED_DATA="${MOTIONTF_SHARED_DATA}"
  MOTIONTF_DCM2NIIX="${DCM2NIIX}"
  MOTIONTF_DCMDUMP="${DCMDUMP}"
  MOTIONTF_BINARY="$<TARGET_FILE:motiontf>")

add_subdirectory(fuzz)

add_executable(dicom_tests
  dicom/CineLayoutTest.cpp
  dicom/ScannerTest.cpp
  dicom/SyntheticSeriesTest.cpp
  dicom/RealSeriesTest.cpp
  dicom/OddFilesTest.cpp
  dicom/Dcm2niixCrossCheckTest.cpp
  dicom/CliTest.cpp
  dicom/BadInputTest.cpp
  dicom/AllocatorTest.cpp
  support/SyntheticSeries.cpp
)
target_link_libraries(dicom_tests PRIVATE motiontf_dicom motiontf_testsupport GTest::gtest_main
  DCMTK::dcmdata DCMTK::ofstd nlohmann_json::nlohmann_json)
add_dependencies(dicom_tests motiontf)
include(GoogleTest)
gtest_discover_tests(dicom_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)

# DICOM networking and anonymisation, against a real Orthanc on loopback.
add_executable(pacs_tests net/PacsTest.cpp net/AnonymiserTest.cpp)
target_link_libraries(pacs_tests PRIVATE motiontf_pacs motiontf_dicom motiontf_gui Qt5::Test motiontf_testsupport GTest::gtest_main
  DCMTK::dcmdata DCMTK::ofstd nlohmann_json::nlohmann_json)
add_dependencies(pacs_tests motiontf)
# One process for the suite: it starts one Orthanc and stores the real series once.
add_test(NAME pacs COMMAND pacs_tests)
set_tests_properties(pacs PROPERTIES TIMEOUT 900 ENVIRONMENT "MOTIONTF_CACHE_DIR=${CMAKE_BINARY_DIR}/test-motion-cache")

# ITK demons, a peer of the flow in its regression test and on real hearts.
find_package(ITK 5.2 REQUIRED COMPONENTS ITKCommon ITKPDEDeformableRegistration ITKDisplacementField)
include(${ITK_USE_FILE})
add_executable(processing_tests
  processing/SceneTest.cpp
  processing/PhantomTest.cpp
  processing/LucasKanade3DTest.cpp
  processing/AttributesAndCacheTest.cpp
  processing/PyrLKCrossCheckTest.cpp
  processing/MotionEvidenceTest.cpp
  processing/CycleClosureTest.cpp
  processing/FlowRegressionTest.cpp
)
find_package(OpenCV REQUIRED COMPONENTS core imgproc video)
target_link_libraries(processing_tests PRIVATE motiontf_flowpeers motiontf_processing motiontf_testsupport GTest::gtest_main ${ITK_LIBRARIES} ${OpenCV_LIBS})
target_include_directories(processing_tests PRIVATE ${OpenCV_INCLUDE_DIRS} ${CMAKE_SOURCE_DIR}/bench)
gtest_discover_tests(processing_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# Widget tests need an X server: each runs under its own xvfb-run.
set(CMAKE_AUTOMOC ON)
add_executable(gui_series_table_test gui/SeriesTableModelTest.cpp support/SyntheticSeries.cpp)
target_link_libraries(gui_series_table_test PRIVATE motiontf_gui motiontf_testsupport Qt5::Test DCMTK::dcmdata)
# A Qt test binary's cases that need ../shared/data run as ctest entries of
# their own, so that a QSKIP shows as skipped; the rest run with them
# excluded (support/QtTestMain.h).
set(MOTIONTF_QSKIP "SKIP   :")
add_test(NAME gui.SeriesTableModel COMMAND ${XVFB_RUN} -a $<TARGET_FILE:gui_series_table_test> --exclude realSeriesShowNoPatientIdentity)
set_tests_properties(gui.SeriesTableModel PROPERTIES TIMEOUT 120)
add_test(NAME gui.SeriesTableModel.realSeries COMMAND ${XVFB_RUN} -a $<TARGET_FILE:gui_series_table_test> realSeriesShowNoPatientIdentity)
set_tests_properties(gui.SeriesTableModel.realSeries PROPERTIES TIMEOUT 120 SKIP_REGULAR_EXPRESSION "${MOTIONTF_QSKIP}")

add_executable(render_tests
  render/TfDesignTest.cpp
  render/RayCasterTest.cpp
  render/RenderCliTest.cpp
  render/ComposeTest.cpp
  render/FramePipelineTest.cpp
)
find_package(OpenCV REQUIRED COMPONENTS core imgcodecs)
target_link_libraries(render_tests PRIVATE motiontf_render motiontf_testsupport GTest::gtest_main ${OpenCV_LIBS})
target_include_directories(render_tests PRIVATE ${OpenCV_INCLUDE_DIRS})
add_dependencies(render_tests motiontf)
gtest_discover_tests(render_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# Against VTK's volume mappers: needs GL, so the whole binary runs under xvfb-run.
find_package(VTK REQUIRED COMPONENTS CommonCore CommonDataModel RenderingCore RenderingOpenGL2 RenderingVolume RenderingVolumeOpenGL2)
add_library(motiontf_vtkpeer STATIC support/VtkPeer.cpp)
target_link_libraries(motiontf_vtkpeer PUBLIC motiontf_render ${VTK_LIBRARIES})
target_include_directories(motiontf_vtkpeer PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
vtk_module_autoinit(TARGETS motiontf_vtkpeer MODULES ${VTK_LIBRARIES})
add_executable(render_vtk_tests render/VtkComparisonTest.cpp)
target_link_libraries(render_vtk_tests PRIVATE motiontf_vtkpeer motiontf_testsupport GTest::gtest_main)
add_test(NAME render.VtkComparison COMMAND ${XVFB_RUN} -a $<TARGET_FILE:render_vtk_tests> --gtest_filter=-*RealSeries*)
set_tests_properties(render.VtkComparison PROPERTIES TIMEOUT 600)
# The case that needs ../shared/data on its own, so that ctest reports its skip.
add_test(NAME render.VtkComparison.realSeries COMMAND ${XVFB_RUN} -a $<TARGET_FILE:render_vtk_tests> --gtest_filter=*RealSeries*)
set_tests_properties(render.VtkComparison.realSeries PROPERTIES TIMEOUT 600 SKIP_REGULAR_EXPRESSION "\\[  SKIPPED \\]")

add_executable(gui_study_viewer_test gui/StudyViewerTest.cpp support/SyntheticSeries.cpp)
target_link_libraries(gui_study_viewer_test PRIVATE motiontf_gui motiontf_testsupport Qt5::Test ${VTK_LIBRARIES} DCMTK::dcmdata)
vtk_module_autoinit(TARGETS gui_study_viewer_test MODULES ${VTK_LIBRARIES})
add_test(NAME gui.StudyViewer COMMAND ${XVFB_RUN} -a -s "-screen 0 1280x1024x24" $<TARGET_FILE:gui_study_viewer_test>
  --exclude opensARealSeriesWithItsTableAndNoIdentity)
set_tests_properties(gui.StudyViewer PROPERTIES TIMEOUT ${MOTIONTF_GUI_TIMEOUT}
  ENVIRONMENT "MOTIONTF_SCREENSHOTS=${CMAKE_BINARY_DIR}/screenshots;MOTIONTF_CACHE_DIR=${CMAKE_BINARY_DIR}/test-motion-cache")
add_test(NAME gui.StudyViewer.realSeries COMMAND ${XVFB_RUN} -a -s "-screen 0 1280x1024x24" $<TARGET_FILE:gui_study_viewer_test>
  opensARealSeriesWithItsTableAndNoIdentity)
set_tests_properties(gui.StudyViewer.realSeries PROPERTIES TIMEOUT ${MOTIONTF_GUI_TIMEOUT} SKIP_REGULAR_EXPRESSION "${MOTIONTF_QSKIP}"
  ENVIRONMENT "MOTIONTF_SCREENSHOTS=${CMAKE_BINARY_DIR}/screenshots;MOTIONTF_CACHE_DIR=${CMAKE_BINARY_DIR}/test-motion-cache")
file(MAKE_DIRECTORY ${CMAKE_BINARY_DIR}/screenshots)

if(CMAKE_SYSTEM_NAME STREQUAL "Linux")  # threads' own nice values
  add_executable(gui_worker_priority_test gui/WorkerPriorityTest.cpp)
  target_link_libraries(gui_worker_priority_test PRIVATE motiontf_gui motiontf_testsupport Qt5::Test ${VTK_LIBRARIES})
  vtk_module_autoinit(TARGETS gui_worker_priority_test MODULES ${VTK_LIBRARIES})
  add_test(NAME gui.WorkerPriority COMMAND ${XVFB_RUN} -a $<TARGET_FILE:gui_worker_priority_test>)
  set_tests_properties(gui.WorkerPriority PROPERTIES TIMEOUT ${MOTIONTF_GUI_TIMEOUT} SKIP_REGULAR_EXPRESSION "${MOTIONTF_QSKIP}")
endif()

add_executable(gui_playback_test gui/PlaybackTest.cpp)
target_link_libraries(gui_playback_test PRIVATE motiontf_gui motiontf_testsupport Qt5::Test ${VTK_LIBRARIES})
vtk_module_autoinit(TARGETS gui_playback_test MODULES ${VTK_LIBRARIES})
add_test(NAME gui.Playback COMMAND ${XVFB_RUN} -a -s "-screen 0 1280x1024x24" $<TARGET_FILE:gui_playback_test>)
set_tests_properties(gui.Playback PROPERTIES TIMEOUT ${MOTIONTF_GUI_TIMEOUT}
  ENVIRONMENT "MOTIONTF_CACHE_DIR=${CMAKE_BINARY_DIR}/test-motion-cache")
add_test(NAME gui.Demo COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/gui/demo_test.sh $<TARGET_FILE:motiontf> ${CMAKE_BINARY_DIR}/screenshots)
set_tests_properties(gui.Demo PROPERTIES TIMEOUT 300)
add_executable(gui_recent_studies_test gui/RecentStudiesTest.cpp)
target_link_libraries(gui_recent_studies_test PRIVATE motiontf_gui motiontf_testsupport Qt5::Test)
add_test(NAME gui.RecentStudies COMMAND gui_recent_studies_test)

# Real hearts: expert contours through our fields beside OpenCV (skips without ../shared/data).
add_executable(real_heart_tests processing/RealHeartMotionTest.cpp)
target_link_libraries(real_heart_tests PRIVATE motiontf_flowpeers motiontf_contours motiontf_testsupport GTest::gtest_main)
gtest_discover_tests(real_heart_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# Exported loops, checked by ffprobe, dciodvfy, dcmdump and OpenCV; runs the motiontf binary.
find_program(DCIODVFY dciodvfy REQUIRED)
find_program(FFPROBE ffprobe REQUIRED)
add_executable(gui_export_test gui/ExportTest.cpp)
target_link_libraries(gui_export_test PRIVATE motiontf_gui motiontf_testsupport GTest::gtest ${OpenCV_LIBS})
target_include_directories(gui_export_test PRIVATE ${OpenCV_INCLUDE_DIRS})
add_dependencies(gui_export_test motiontf)
gtest_discover_tests(gui_export_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900
  ENVIRONMENT "MOTIONTF_CACHE_DIR=${CMAKE_BINARY_DIR}/test-motion-cache;QT_QPA_PLATFORM=offscreen")

# Hardening: processes killed while they write, and the privacy sweep of
# every command (the window included, under its own xvfb-run).
add_executable(hardening_tests hardening/KillTest.cpp hardening/PrivacyTest.cpp support/SyntheticSeries.cpp)
target_link_libraries(hardening_tests PRIVATE motiontf_gui motiontf_testsupport GTest::gtest_main DCMTK::dcmdata nlohmann_json::nlohmann_json PkgConfig::XXHASH)
target_compile_definitions(hardening_tests PRIVATE MOTIONTF_XVFB_RUN="${XVFB_RUN}")
add_dependencies(hardening_tests motiontf)
gtest_discover_tests(hardening_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT ${MOTIONTF_GUI_TIMEOUT})

# LeakSanitizer over the whole path of one phantom study (ASan builds only).
if(MOTIONTF_SANITIZE MATCHES "address")
  add_test(NAME leaks.PhantomPipeline COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/hardening/pipeline_leaks.sh $<TARGET_FILE:motiontf>
    ${CMAKE_SOURCE_DIR}/tools/lsan.supp)
  set_tests_properties(leaks.PhantomPipeline PROPERTIES TIMEOUT 1200)
endif()

# Cohort runs: process, batch (killed halfway and rerun) and Snakemake over the
# same studies; and the same studies as a job array on a one-node Slurm
# started on loopback for the test.
add_test(NAME cohort.Batch COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cohort/batch_test.sh $<TARGET_FILE:motiontf> ${CMAKE_SOURCE_DIR} ${MOTIONTF_SHARED_DATA})
set_tests_properties(cohort.Batch PROPERTIES TIMEOUT 900 SKIP_RETURN_CODE 77)
add_test(NAME cohort.Slurm COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/cohort/slurm_test.sh $<TARGET_FILE:motiontf> ${CMAKE_SOURCE_DIR} ${MOTIONTF_SHARED_DATA})
set_tests_properties(cohort.Slurm PROPERTIES TIMEOUT 600)

# The Orthanc plugin in a real Orthanc: routes, loops equal to the
# workstation's, the secondary capture stored back, bad and killed requests.
add_test(NAME plugin.Orthanc COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/plugins/orthanc_plugin_test.sh $<TARGET_FILE:motiontf>
  $<TARGET_FILE:motiontf_orthanc> ${MOTIONTF_SHARED_DATA})
set_tests_properties(plugin.Orthanc PROPERTIES TIMEOUT 900 SKIP_RETURN_CODE 77)

# An example desktop host that links Qt only and loads the viewer plugin by path.
add_executable(qt_plugin_host plugins/QtPluginHost.cpp)
set_target_properties(qt_plugin_host PROPERTIES AUTOMOC ON)
target_include_directories(qt_plugin_host PRIVATE ${CMAKE_SOURCE_DIR}/plugins/qt)
target_link_libraries(qt_plugin_host PRIVATE Qt5::Widgets Qt5::Test)
target_compile_definitions(qt_plugin_host PRIVATE MOTIONTF_VIEWER_PLUGIN="$<TARGET_FILE:motiontf_viewer>" MOTIONTF_SHARED_DATA="${MOTIONTF_SHARED_DATA}")
add_dependencies(qt_plugin_host motiontf_viewer)
add_test(NAME plugin.QtHost COMMAND ${XVFB_RUN} -a -s "-screen 0 1280x1024x24" $<TARGET_FILE:qt_plugin_host>)
set_tests_properties(plugin.QtHost PROPERTIES TIMEOUT ${MOTIONTF_GUI_TIMEOUT} SKIP_REGULAR_EXPRESSION "${MOTIONTF_QSKIP}" ENVIRONMENT "MOTIONTF_CACHE_DIR=${CMAKE_BINARY_DIR}/test-motion-cache")
