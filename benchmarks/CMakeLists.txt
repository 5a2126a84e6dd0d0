add_executable(bench_segmentation bench_segmentation.cpp)
target_link_libraries(bench_segmentation PRIVATE primctl::core primctl_reference primctl_warnings)
target_compile_options(bench_segmentation PRIVATE -O3)

add_executable(bench_ik bench_ik.cpp)
target_link_libraries(bench_ik PRIVATE primctl::core primctl_warnings)
target_compile_options(bench_ik PRIVATE -O3)
