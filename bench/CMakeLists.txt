# Benchmarks: run by hand (`make bench`), never as timed unit tests.
add_executable(bench_import ImportBench.cpp)
target_link_libraries(bench_import PRIVATE motiontf_dicom)
add_executable(bench_phantom PhantomBench.cpp)
target_link_libraries(bench_phantom PRIVATE motiontf_processing)
