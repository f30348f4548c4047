# replay/: the log format, writing logs as runs go (reading and the player clock follow).
add_library(encircle_replay STATIC log_format.cpp log_writer.cpp log_reader.cpp recorded_source.cpp)
target_link_libraries(encircle_replay PUBLIC encircle_core encircle_sensors nlohmann_json::nlohmann_json)
