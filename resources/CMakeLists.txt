# Resources embedded into the binary at build time (scenes, kernels, TF
# presets, colour maps): the program never looks for a data path at run time.
file(GLOB MOTIONTF_SCENES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/scenes/*.json)
file(GLOB MOTIONTF_KERNELS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/kernels/*.cl)
file(GLOB MOTIONTF_PRESETS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/presets/*.json)
file(GLOB MOTIONTF_COLORMAPS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/colormaps/*.json)
set(MOTIONTF_EMBEDDED ${MOTIONTF_SCENES} ${MOTIONTF_KERNELS} ${MOTIONTF_PRESETS} ${MOTIONTF_COLORMAPS})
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
