# net/: UDP addresses ("host:port", loopback or not) for pose streams in and commands out.
add_library(encircle_net STATIC udp_address.cpp)
target_link_libraries(encircle_net PUBLIC encircle_json)
