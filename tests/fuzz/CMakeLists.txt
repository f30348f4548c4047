# Fuzz harnesses. In every build each one is linked with driver.cpp into a test that replays its corpus and
# every crash found so far; with -DENCIRCLE_FUZZ=ON (clang, scripts/dev fuzz) they link with libFuzzer instead.
set(harnesses command scenario log loop pose rig marker clock http)
foreach(name ${harnesses})
  if(ENCIRCLE_FUZZ)
    add_executable(fuzz_${name} fuzz_${name}.cpp)
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  else()
    add_executable(fuzz_${name} fuzz_${name}.cpp driver.cpp)
    add_test(NAME fuzz.regressions.${name}
      COMMAND fuzz_${name} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name} ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  endif()
  target_link_libraries(fuzz_${name} PRIVATE encircle_app)
endforeach()
