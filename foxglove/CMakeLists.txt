# foxglove/: what encircle publishes to the robotics tools: topics, their JSON schemas, each message's JSON from
# the loop's structs (docs/foxglove.md), and a run written as an MCAP file with them.
add_library(encircle_foxglove STATIC channels.cpp mcap_recording.cpp)
target_link_libraries(encircle_foxglove PUBLIC encircle_core encircle_replay encircle_mcap nlohmann_json::nlohmann_json)
