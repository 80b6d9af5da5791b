# bench/server: request rates and latencies through the Unix socket (1, 8, 32 clients) for a
# trivial request, collision.check and plan.arm, and the socket overhead against Service::call
# in process. Bounded in requests and seconds per scenario.
add_executable(fiore_bench_server bench_server.cpp)
target_link_libraries(fiore_bench_server PRIVATE fiore::options fiore::server
  nlohmann_json::nlohmann_json Threads::Threads)
