# Resources embedded into the binary at build time (scenes; later kernels,
# presets, colour maps): the program never looks for a data path at run time.
file(GLOB MOTIONTF_SCENES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/scenes/*.json)
set(EMBED_CPP ${CMAKE_CURRENT_BINARY_DIR}/EmbeddedResources.cpp)
add_custom_command(
  OUTPUT ${EMBED_CPP}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${EMBED_CPP} -DINPUTS="${MOTIONTF_SCENES}" -DPREFIX=scenes
          -P ${CMAKE_CURRENT_SOURCE_DIR}/Embed.cmake
  DEPENDS ${MOTIONTF_SCENES} ${CMAKE_CURRENT_SOURCE_DIR}/Embed.cmake
  COMMENT "Embedding resources")
add_library(motiontf_resources ${EMBED_CPP} EmbeddedResources.h)
target_include_directories(motiontf_resources PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
