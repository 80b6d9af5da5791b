# Benchmarks: executables that print their figures and ratios against peers measured in the
# same run. `scripts/bench.sh` builds and runs them all.
add_subdirectory(planner)
add_subdirectory(base)
add_subdirectory(twin)
add_subdirectory(server)
add_subdirectory(mbm)
add_subdirectory(perception)
add_subdirectory(hardware)
add_subdirectory(mission)
add_subdirectory(localization)
