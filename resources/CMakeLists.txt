# Resources embedded into the binary at build time (scenes; later kernels,
# presets, colour maps): the program never looks for a data path at run time.
file(GLOB MOTIONTF_SCENES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/scenes/*.json)
file(GLOB MOTIONTF_KERNELS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/kernels/*.cl)
set(MOTIONTF_EMBEDDED ${MOTIONTF_SCENES} ${MOTIONTF_KERNELS})
string(REPLACE ";" "," MOTIONTF_EMBEDDED_ARG "${MOTIONTF_EMBEDDED}")
set(EMBED_CPP ${CMAKE_CURRENT_BINARY_DIR}/EmbeddedResources.cpp)
add_custom_command(
  OUTPUT ${EMBED_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${EMBED_CPP} "-DINPUTS=${MOTIONTF_EMBEDDED_ARG}" -DROOT=${CMAKE_CURRENT_SOURCE_DIR}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/Embed.cmake
  DEPENDS ${MOTIONTF_EMBEDDED} ${CMAKE_CURRENT_SOURCE_DIR}/Embed.cmake
  COMMENT "Embedding resources"
  VERBATIM)
add_library(motiontf_resources ${EMBED_CPP} EmbeddedResources.h)
target_include_directories(motiontf_resources PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
