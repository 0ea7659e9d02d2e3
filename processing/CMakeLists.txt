# motiontf_processing: the paper's Build stage (OpenCL context and program
# cache, pyramidal 3D Lucas-Kanade flow, attributes I/gI/mu/gmu) and the
# scene-driven phantom. Sources arrive with issues 3 and 4; until then the
# target only fixes the dependency chain processing -> dicom.
add_library(motiontf_processing INTERFACE)
target_link_libraries(motiontf_processing INTERFACE motiontf_dicom)
