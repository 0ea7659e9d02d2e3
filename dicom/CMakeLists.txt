# motiontf_dicom: the lowest library. Scans folders, groups series, sorts cine
# phases x slice positions, loads Cine4D, writes series. Depends on nothing of ours.
add_library(motiontf_dicom
  Anonymiser.cpp
  Allocator.cpp
  ThreadPriority.cpp
  AtomicFile.cpp
  DicomValues.cpp
  SecondaryCapture.cpp
  Cine4D.cpp
  CineLayout.cpp
  CineLoader.cpp
  CineSeriesWriter.cpp
  DicomCodecs.cpp
  DicomFileRead.cpp
  DicomScanner.cpp
  SeriesReport.cpp
  StudyLabel.cpp
)
target_include_directories(motiontf_dicom PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# Cine4D.h exposes itk::SmartPointer, so ITK's include path is public; the
# heavy ITK headers are included only by the .cpp files that need them.
target_link_libraries(motiontf_dicom
  PUBLIC ${ITK_LIBRARIES}
  PRIVATE DCMTK::dcmdata DCMTK::dcmimgle DCMTK::dcmjpeg DCMTK::dcmjpls DCMTK::oflog DCMTK::ofstd nlohmann_json::nlohmann_json ZLIB::ZLIB OpenSSL::Crypto)
target_link_libraries(motiontf_dicom PUBLIC nlohmann_json::nlohmann_json)

# motiontf_pacs: DICOM networking with a PACS node (DCMTK's dcmnet), above
# motiontf_dicom and beside it in the layering: nothing of ours below needs it.
add_library(motiontf_pacs net/PacsClient.cpp net/PacsNodes.cpp)
target_include_directories(motiontf_pacs PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/net)
target_link_libraries(motiontf_pacs PUBLIC motiontf_dicom PRIVATE DCMTK::dcmnet DCMTK::dcmdata DCMTK::oflog DCMTK::ofstd nlohmann_json::nlohmann_json)
