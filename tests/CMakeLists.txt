# One GoogleTest binary for the unit, physics and analysis tests; the
# end-to-end tests run the real `granjet` binary from inside it.
find_package(GTest REQUIRED)
include(GoogleTest)
file(GLOB_RECURSE GRANJET_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
# The allocation test replaces the global operator new to count calls; clang's
# static TSan runtime defines the same operators (a link error), and under a
# sanitizer the count would be the sanitizer's allocator's anyway.
if(GRANJET_SANITIZE MATCHES "thread")
  list(FILTER GRANJET_TEST_SOURCES EXCLUDE REGEX "allocation_test\\.cpp$")
endif()
add_executable(granjet_tests ${GRANJET_TEST_SOURCES})
target_link_libraries(granjet_tests PRIVATE granjet_engine granjet_cpu_check GTest::gtest GTest::gtest_main)
target_compile_definitions(granjet_tests PRIVATE
  GRANJET_BINARY="$<TARGET_FILE:granjet>"
  GRANJET_NATIVE_ISA="${GRANJET_NATIVE_ISA}"
  GRANJET_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(granjet_tests granjet)
gtest_discover_tests(granjet_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300
  ENVIRONMENT "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1")
