# libFuzzer target over the configuration and sweep parsers (fuzz/README.md).
# The parsers' own sources are compiled in again, instrumented for coverage,
# ASan and UBSan; the rest (e.g. effective_restitution) comes from the engine.
add_executable(fuzz_config fuzz_config.cpp ${PROJECT_SOURCE_DIR}/engine/config.cpp
                           ${PROJECT_SOURCE_DIR}/engine/sweep.cpp)
target_link_libraries(fuzz_config PRIVATE granjet_engine granjet_cpu_check)
target_compile_options(fuzz_config PRIVATE -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined
                                           -fno-omit-frame-pointer -g)
target_link_options(fuzz_config PRIVATE -fsanitize=fuzzer,address,undefined)

if(GRANJET_BUILD_TESTS)
  # A bounded smoke run: 20 s from the seeds and the malformed-input corpus;
  # new inputs go to the build tree, never the sources.
  set(work ${CMAKE_CURRENT_BINARY_DIR}/corpus-work)
  file(MAKE_DIRECTORY ${work})
  add_test(NAME fuzz_config_smoke
           COMMAND fuzz_config -max_total_time=20 -timeout=10 -rss_limit_mb=2048 -print_final_stats=1
                   -artifact_prefix=${CMAKE_CURRENT_BINARY_DIR}/ ${work} ${CMAKE_CURRENT_SOURCE_DIR}/corpus
                   ${PROJECT_SOURCE_DIR}/tests/corpus/config ${PROJECT_SOURCE_DIR}/tests/corpus/sweep)
  set_tests_properties(fuzz_config_smoke PROPERTIES TIMEOUT 120)
endif()
