# uplink/: the loop's commands out to whatever flies the agents (UDP JSON lines, DJI Tello SDK).
add_library(encircle_uplink STATIC command_sink.cpp)
target_link_libraries(encircle_uplink PUBLIC encircle_core encircle_json encircle_net)
