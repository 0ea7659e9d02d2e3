# motiontf_render: the paper's Raycast and Compose stages, TF designs, export.
# Sources arrive with issues 5 and 6; the target fixes render -> processing.
add_library(motiontf_render INTERFACE)
target_link_libraries(motiontf_render INTERFACE motiontf_processing)
