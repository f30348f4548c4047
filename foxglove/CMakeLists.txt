# foxglove/: what encircle publishes to the robotics tools: topics, their JSON schemas, each message's JSON from
# the loop's structs (docs/foxglove.md); the live protocol (server/) and MCAP logs (replay/) carry them.
add_library(encircle_foxglove STATIC channels.cpp)
target_link_libraries(encircle_foxglove PUBLIC encircle_core nlohmann_json::nlohmann_json)
