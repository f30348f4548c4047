# server/: the program, its session (source, gains, play state) and, later, HTTP + WebSocket.
add_library(encircle_app STATIC cli_args.cpp run_command.cpp serve_command.cpp stand_in_command.cpp export_command.cpp import_command.cpp suite_command.cpp plot_command.cpp protocol.cpp session.cpp source_catalog.cpp server.cpp
  http_policy.cpp http_session.cpp websocket_session.cpp)
target_link_libraries(encircle_app PUBLIC encircle_core encircle_sensors encircle_replay encircle_plot encircle_uplink opencv_imgcodecs Boost::boost Threads::Threads)

add_executable(encircle main.cpp)
target_link_libraries(encircle PRIVATE encircle_app)
set_target_properties(encircle PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
