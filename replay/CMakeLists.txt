# replay/: the log format, writing logs as runs go (JSON lines or MCAP), reading them with an index, the player
# clock, the logs folder's quota.
add_library(encircle_replay STATIC log_format.cpp log_writer.cpp log_reader.cpp log_store.cpp mcap_log.cpp run_log.cpp
            recorder.cpp recorded_source.cpp)
target_link_libraries(encircle_replay PUBLIC encircle_core encircle_sensors encircle_foxglove encircle_mcap nlohmann_json::nlohmann_json)
