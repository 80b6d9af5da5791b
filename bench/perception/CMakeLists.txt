# bench/perception: ms per frame of the far- and close-view pipelines at 640x480 and 1280x720,
# thesis vs fiore configuration on the same frames rendered by the twin.
add_executable(fiore_bench_perception bench_perception.cpp)
target_link_libraries(fiore_bench_perception PRIVATE fiore::options fiore::perception fiore::twin
  fiore::worlds fiore::robots fiore::opencv)
