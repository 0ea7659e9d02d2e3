cmake_minimum_required(VERSION 3.25)
# ITK and VTK both probe C compilers: C must be enabled beside CXX.
project(motiontf VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "" FORCE)
endif()

# Builds are slow here (one ITK translation unit ~15 s on 2 cores): reuse
# objects across clean builds when ccache is installed.
find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

add_compile_options(-Wall -Wextra -Wno-deprecated-copy)

# Sanitizer builds, in a build folder of their own (make tsan):
#   cmake -S . -B build-tsan -DMOTIONTF_SANITIZE=thread
set(MOTIONTF_SANITIZE "" CACHE STRING "Build with sanitizers: thread, or address,undefined (empty: none)")
if(MOTIONTF_SANITIZE)
  add_compile_options(-fsanitize=${MOTIONTF_SANITIZE} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${MOTIONTF_SANITIZE})
  if(MOTIONTF_SANITIZE MATCHES "undefined")
    add_compile_options(-fno-sanitize-recover=undefined)  # undefined behaviour fails the test that meets it
  endif()
endif()

# Fuzz targets as libFuzzer binaries (make fuzz, build-fuzz/): clang only, with
# ASan and UBSan; every library is built with coverage for the fuzzer.
option(MOTIONTF_FUZZ "Build tests/fuzz as libFuzzer targets (clang; pair with MOTIONTF_SANITIZE=address,undefined)" OFF)
if(MOTIONTF_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "MOTIONTF_FUZZ needs clang (CC=clang-14 CXX=clang++-14), not ${CMAKE_CXX_COMPILER_ID}")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
  add_compile_options("$<$<COMPILE_LANGUAGE:CXX>:SHELL:-include ${CMAKE_SOURCE_DIR}/tests/fuzz/ItkWithClang.h>")
endif()

find_package(DCMTK REQUIRED CONFIG)
find_package(ZLIB REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
find_package(ITK 5.2 REQUIRED COMPONENTS ITKCommon ITKIOImageBase ITKIOMeta ITKIONIFTI ITKIOGDCM)
include(${ITK_USE_FILE})
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Qt5 REQUIRED COMPONENTS Core Gui Widgets Test)

# Real CMR series used by tests and benchmarks; tests skip when absent.
set(MOTIONTF_SHARED_DATA "${CMAKE_SOURCE_DIR}/../shared/data" CACHE PATH
    "Folder with the real DICOM test series (sunnybrook_scd_sax, pydicom_testfiles, ...)")

# Libraries depend downward only: gui -> render -> processing -> dicom.
add_subdirectory(resources)
add_subdirectory(dicom)
add_subdirectory(processing)
add_subdirectory(render)
add_subdirectory(gui)
add_subdirectory(plugins)
# The desktop plugin (plugins/) links the libraries into a shared module.
set_target_properties(motiontf_dicom motiontf_pacs motiontf_processing motiontf_render motiontf_resources PROPERTIES POSITION_INDEPENDENT_CODE ON)
add_subdirectory(bench)

include(CTest)
if(BUILD_TESTING)
  add_subdirectory(tests)
endif()
