include(GoogleTest)

# encircle_test(NAME LIBS lib... SOURCES file...): a GoogleTest executable that links only what it tests.
function(encircle_test name)
  cmake_parse_arguments(T "" "" "LIBS;SOURCES" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE ENCIRCLE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                             ENCIRCLE_BINARY="$<TARGET_FILE:encircle>")
  add_dependencies(${name} encircle)
  if(name STREQUAL "rig_test")
    # The live camera rigs stream H.264 in real time for 15-25 s: beside the camera loop's renders on two cores an
    # image read late is matched to the wrong step and the loop barely corrects (7 of 150 steps, seen before and
    # after issue 17's radius change). They run alone.
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 30 TEST_FILTER "-LiveCameraRig.*")
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 30 TEST_FILTER "LiveCameraRig.*" PROPERTIES RUN_SERIAL TRUE)
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 30)
  endif()
endfunction()

encircle_test(equations_test LIBS encircle_core SOURCES equations_test.cpp)
encircle_test(loop_test LIBS encircle_sensors SOURCES loop_test.cpp)
encircle_test(scenario_test LIBS encircle_sensors SOURCES scenario_test.cpp)
encircle_test(safety_test LIBS encircle_sensors SOURCES safety_test.cpp)
encircle_test(cli_test LIBS nlohmann_json::nlohmann_json SOURCES cli_test.cpp)
# The server tests' WebSocket client and HTTP helpers, built once rather than in each of the four.
add_library(server_test_support STATIC server_support.cpp)
target_link_libraries(server_test_support PUBLIC encircle_server GTest::gtest)
target_compile_definitions(server_test_support PRIVATE ENCIRCLE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                                       ENCIRCLE_BINARY="$<TARGET_FILE:encircle>")
encircle_test(server_test LIBS server_test_support SOURCES server_test.cpp)
encircle_test(security_test LIBS server_test_support SOURCES security_test.cpp)
encircle_test(history_test LIBS server_test_support SOURCES history_test.cpp)
encircle_test(foxglove_test LIBS server_test_support SOURCES foxglove_test.cpp)

# Browser end to end (needs Debian's chromium and web/node_modules, both installed by scripts/dev).
find_program(NODE node)
if(NODE AND EXISTS /usr/bin/chromium AND EXISTS ${PROJECT_SOURCE_DIR}/web/node_modules/playwright-core)
  add_test(NAME browser.dashboard COMMAND ${NODE} --test ${CMAKE_CURRENT_SOURCE_DIR}/e2e/dashboard.test.js)
  set_tests_properties(browser.dashboard PROPERTIES TIMEOUT 120
    ENVIRONMENT "ENCIRCLE_BINARY=$<TARGET_FILE:encircle>;NODE_PATH=${PROJECT_SOURCE_DIR}/web/node_modules;ENCIRCLE_SCREENSHOT_DIR=${PROJECT_BINARY_DIR}/screenshots")
  # MCAP export read back by the official readers and schemas (web/node_modules: @mcap/core, @foxglove/schemas).
  add_test(NAME node.mcap_export COMMAND ${NODE} --test ${CMAKE_CURRENT_SOURCE_DIR}/e2e/mcap.test.js)
  set_tests_properties(node.mcap_export PROPERTIES TIMEOUT 120
    ENVIRONMENT "ENCIRCLE_BINARY=$<TARGET_FILE:encircle>;NODE_PATH=${PROJECT_SOURCE_DIR}/web/node_modules")
  # The Foxglove WebSocket protocol, spoken to by the official client (@foxglove/ws-protocol).
  add_test(NAME node.foxglove_live COMMAND ${NODE} --test ${CMAKE_CURRENT_SOURCE_DIR}/e2e/foxglove.test.js)
  set_tests_properties(node.foxglove_live PROPERTIES TIMEOUT 120
    ENVIRONMENT "ENCIRCLE_BINARY=$<TARGET_FILE:encircle>;NODE_PATH=${PROJECT_SOURCE_DIR}/web/node_modules")
else()
  message(WARNING "browser test skipped: needs node, /usr/bin/chromium and web/node_modules (scripts/dev deps)")
endif()
encircle_test(replay_test LIBS encircle_replay SOURCES replay_test.cpp)
encircle_test(mcap_test LIBS encircle_replay SOURCES mcap_test.cpp)
encircle_test(import_test LIBS encircle_replay SOURCES import_test.cpp)
encircle_test(noise_test LIBS encircle_sensors SOURCES noise_test.cpp)
encircle_test(estimator_test LIBS encircle_sensors SOURCES estimator_test.cpp)
encircle_test(suite_test LIBS encircle_sensors opencv_imgcodecs SOURCES suite_test.cpp)
encircle_test(pose_stream_test LIBS encircle_sensors SOURCES pose_stream_test.cpp)
encircle_test(rig_test LIBS encircle_replay encircle_commands SOURCES rig_test.cpp)
encircle_test(camera_loop_test LIBS encircle_replay SOURCES camera_loop_test.cpp)
add_subdirectory(fuzz)
