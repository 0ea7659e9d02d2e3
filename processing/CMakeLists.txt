# motiontf_processing: the paper's Build stage (OpenCL context and program
# cache, pyramidal 3D Lucas-Kanade flow, attributes I/gI/mu/gmu/ev, motion evidence, cycle closure) and
# the scene-driven phantom with known motion (phantom/).
find_package(OpenCL REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET GLOBAL libxxhash)  # the motion cache's checksums
add_library(motiontf_processing
  MotionFieldIO.cpp
  opencl/OpenCLContext.cpp
  flow/LucasKanade3D.cpp
  flow/LucasKanade3DOpenCL.cpp
  flow/LucasKanade3DReference.cpp
  flow/MotionEstimation.cpp
  flow/MotionCache.cpp
  flow/MotionEvidence.cpp
  flow/CycleClosure.cpp
  flow/VectorLanes.h
  flow/MotionTask.cpp
  attributes/Attributes.cpp
  phantom/CardiacCycle.cpp
  phantom/HeartModel.cpp
  phantom/PhantomSimulator.cpp
  phantom/PhantomWriter.cpp
  phantom/Scene.cpp
)
# The cycle closure's chains and the evidence's residuals run across
# trajectories and voxels in vector lanes (flow/CycleClosure.cpp,
# flow/MotionEvidence.cpp): vectorised at -O3, and with no fused
# multiply-adds, so that each processor's build gives the same bits.
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  set_source_files_properties(flow/CycleClosure.cpp flow/MotionEvidence.cpp PROPERTIES COMPILE_OPTIONS "-O3;-ffp-contract=off;-fno-fast-math")
endif()
target_include_directories(motiontf_processing PUBLIC ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/phantom
  ${CMAKE_CURRENT_SOURCE_DIR}/flow ${CMAKE_CURRENT_SOURCE_DIR}/opencl ${CMAKE_CURRENT_SOURCE_DIR}/attributes)
target_link_libraries(motiontf_processing PUBLIC motiontf_dicom motiontf_resources OpenCL::OpenCL PRIVATE nlohmann_json::nlohmann_json PkgConfig::XXHASH)
