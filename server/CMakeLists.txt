# server/: the live server: the session (source, gains, play state, its thread), the wire protocol, the source
# catalogue, HTTP and WebSocket on Boost.Beast.
add_library(encircle_server STATIC protocol.cpp step_history.cpp session.cpp computed_run.cpp live_run.cpp recorded_input_run.cpp
  replay_run.cpp source_catalog.cpp server.cpp http_policy.cpp http_session.cpp websocket_session.cpp
  foxglove_protocol.cpp foxglove_session.cpp)
target_link_libraries(encircle_server PUBLIC encircle_core encircle_json encircle_sensors encircle_replay encircle_foxglove
  Boost::boost Threads::Threads)
