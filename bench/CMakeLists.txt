add_executable(encircle_bench loop_bench.cpp)
target_link_libraries(encircle_bench PRIVATE encircle_core encircle_sensors benchmark::benchmark)

add_executable(ws_load ws_load.cpp)
target_link_libraries(ws_load PRIVATE Boost::boost Threads::Threads)
