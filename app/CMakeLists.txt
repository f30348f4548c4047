# app/: the encircle program: main, the option readers, and one file per command (run, suite, plot, import,
# export, stand-in, serve). Only serve uses the live server (server/); the others use no network.
add_library(encircle_commands STATIC cli_args.cpp run_command.cpp serve_command.cpp stand_in_command.cpp
  export_command.cpp import_command.cpp suite_command.cpp plot_command.cpp)
target_link_libraries(encircle_commands PUBLIC encircle_server encircle_core encircle_json encircle_sensors
  encircle_replay encircle_plot opencv_imgcodecs Threads::Threads)

add_executable(encircle main.cpp)
target_link_libraries(encircle PRIVATE encircle_commands)
set_target_properties(encircle PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
