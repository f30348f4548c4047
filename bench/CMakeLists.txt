add_executable(encircle_bench loop_bench.cpp)
target_link_libraries(encircle_bench PRIVATE encircle_core encircle_sensors benchmark::benchmark)

add_executable(ws_load ws_load.cpp)
target_link_libraries(ws_load PRIVATE Boost::boost Threads::Threads)

add_executable(encircle_log_bench log_bench.cpp)
target_link_libraries(encircle_log_bench PRIVATE encircle_replay encircle_foxglove encircle_sensors benchmark::benchmark)

add_executable(encircle_pose_bench pose_bench.cpp)
target_link_libraries(encircle_pose_bench PRIVATE encircle_sensors benchmark::benchmark)

add_executable(encircle_camera_bench camera_bench.cpp)
target_link_libraries(encircle_camera_bench PRIVATE encircle_sensors benchmark::benchmark)
target_compile_definitions(encircle_camera_bench PRIVATE ENCIRCLE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(encircle_abuse abuse.cpp)
target_link_libraries(encircle_abuse PRIVATE Boost::boost Threads::Threads)

add_executable(encircle_run_cost run_cost.cpp)
target_link_libraries(encircle_run_cost PRIVATE encircle_core encircle_sensors)

add_executable(encircle_history_bench history_bench.cpp)
target_link_libraries(encircle_history_bench PRIVATE encircle_server benchmark::benchmark)
target_compile_definitions(encircle_history_bench PRIVATE ENCIRCLE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
