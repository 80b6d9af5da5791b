# bench/localization: EKF correction time and localization error over a twin drive in the
# default greenhouse, against odometry alone and against coarser beam strides.
add_executable(fiore_bench_localization bench_localization.cpp)
target_link_libraries(fiore_bench_localization PRIVATE fiore::options
  fiore::coordinator_localization fiore::twin)
