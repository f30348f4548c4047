# app/: the encircle program: main, the option readers, and one file per command (run, suite, plot, import,
# export, stand-in, serve). Only serve uses the live server (server/); the others use no network.
# The suite report's prose is docs/results-template.md, compiled in (the program needs no docs/ at run time).
file(READ ${PROJECT_SOURCE_DIR}/docs/results-template.md ENCIRCLE_RESULTS_TEMPLATE)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/docs/results-template.md)
configure_file(results_template.h.in ${CMAKE_CURRENT_BINARY_DIR}/results_template.h @ONLY)

add_library(encircle_commands STATIC cli_args.cpp run_command.cpp serve_command.cpp stand_in_command.cpp
  export_command.cpp import_command.cpp suite_command.cpp suite_parts.cpp suite_report.cpp plot_command.cpp)
target_include_directories(encircle_commands PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(encircle_commands PUBLIC encircle_server encircle_core encircle_json encircle_sensors
  encircle_replay encircle_foxglove encircle_plot opencv_imgcodecs Threads::Threads)

add_executable(encircle main.cpp)
target_link_libraries(encircle PRIVATE encircle_commands)
set_target_properties(encircle PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
