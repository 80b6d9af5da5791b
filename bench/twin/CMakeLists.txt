# bench/twin: real-time factor of the twin on the default world (with and without the camera)
# and renderer frame rates at the colour and depth resolutions.
add_executable(fiore_bench_twin bench_twin.cpp)
target_link_libraries(fiore_bench_twin PRIVATE fiore::options fiore::twin)
