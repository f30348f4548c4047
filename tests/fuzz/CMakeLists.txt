# Fuzz harnesses. In every build each one is linked with driver.cpp into a test that replays its corpus and
# every crash found so far; with -DENCIRCLE_FUZZ=ON (clang, scripts/dev fuzz) they link with libFuzzer instead.
# Each harness links only what it drives.
set(harnesses command scenario log loop pose rig marker clock http)
set(fuzz_libs_command encircle_server)
set(fuzz_libs_scenario encircle_sensors)
set(fuzz_libs_log encircle_replay)
set(fuzz_libs_loop encircle_core)
set(fuzz_libs_pose encircle_sensors)
set(fuzz_libs_rig encircle_sensors)
set(fuzz_libs_marker encircle_sensors)
set(fuzz_libs_clock encircle_replay)
set(fuzz_libs_http encircle_server)
foreach(name ${harnesses})
  if(ENCIRCLE_FUZZ)
    add_executable(fuzz_${name} fuzz_${name}.cpp)
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(fuzz_${name} fuzz_${name}.cpp driver.cpp)
    add_test(NAME fuzz.regressions.${name}
      COMMAND fuzz_${name} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name} ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  endif()
  target_link_libraries(fuzz_${name} PRIVATE ${fuzz_libs_${name}})
endforeach()
