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
