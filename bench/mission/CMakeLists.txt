# bench/mission: the default picking mission (`fiore run`) over several seeds, 2 processes at a
# time: harvest success, simulated seconds per harvested flower (arm only and including the
# base), where the time goes, contacts, wall time and real-time factor, against the thesis,
# SWEEPER and a human picker (`scripts/bench.sh mission`).
add_executable(fiore_bench_mission bench_mission.cpp)
target_link_libraries(fiore_bench_mission PRIVATE fiore::options nlohmann_json::nlohmann_json)
add_dependencies(fiore_bench_mission fiore)
target_compile_definitions(fiore_bench_mission PRIVATE FIORE_BINARY="$<TARGET_FILE:fiore>")
