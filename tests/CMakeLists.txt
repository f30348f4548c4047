include(GoogleTest)

function(encircle_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE encircle_app GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE ENCIRCLE_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                             ENCIRCLE_BINARY="$<TARGET_FILE:encircle>")
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 30)
endfunction()

encircle_test(equations_test equations_test.cpp)
encircle_test(loop_test loop_test.cpp)
encircle_test(scenario_test scenario_test.cpp)
encircle_test(cli_test cli_test.cpp)
encircle_test(server_test server_test.cpp)
encircle_test(security_test security_test.cpp)

# Browser end to end (needs Debian's chromium and web/node_modules, both installed by scripts/dev).
find_program(NODE node)
if(NODE AND EXISTS /usr/bin/chromium AND EXISTS ${PROJECT_SOURCE_DIR}/web/node_modules/playwright-core)
  add_test(NAME browser.dashboard COMMAND ${NODE} --test ${CMAKE_CURRENT_SOURCE_DIR}/e2e/dashboard.test.js)
  set_tests_properties(browser.dashboard PROPERTIES TIMEOUT 120
    ENVIRONMENT "ENCIRCLE_BINARY=$<TARGET_FILE:encircle>;NODE_PATH=${PROJECT_SOURCE_DIR}/web/node_modules;ENCIRCLE_SCREENSHOT_DIR=${PROJECT_BINARY_DIR}/screenshots")
else()
  message(WARNING "browser test skipped: needs node, /usr/bin/chromium and web/node_modules (scripts/dev deps)")
endif()
encircle_test(replay_test replay_test.cpp)
encircle_test(import_test import_test.cpp)
encircle_test(noise_test noise_test.cpp)
encircle_test(estimator_test estimator_test.cpp)
encircle_test(suite_test suite_test.cpp)
encircle_test(pose_stream_test pose_stream_test.cpp)
add_subdirectory(fuzz)
encircle_test(rig_test rig_test.cpp)
