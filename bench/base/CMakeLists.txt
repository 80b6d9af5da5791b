# bench/base: Voronoi roadmap build and query times (default world and a 50 m x 20 m house).
add_executable(fiore_bench_base bench_base.cpp)
target_link_libraries(fiore_bench_base PRIVATE fiore::options fiore::planner_base fiore::opencv)
