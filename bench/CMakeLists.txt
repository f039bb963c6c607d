# Google Benchmark programs (figures in particle-steps/s and ns per pair).
file(GLOB GRANJET_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bm_*.cpp)
foreach(src ${GRANJET_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE granjet_engine granjet_cpu_check benchmark::benchmark benchmark::benchmark_main)
endforeach()

# perf/micro: what one synchronisation and one thread-range boundary cost on
# this machine (perf/STEP.md), with the engine's OpenMP runtime, so that they
# measure what a step pays. Built here so that they keep compiling.
file(GLOB GRANJET_MICRO_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/perf/micro/*.cpp)
foreach(src ${GRANJET_MICRO_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(micro_${name} ${src})
  target_link_libraries(micro_${name} PRIVATE granjet_openmp granjet_arch granjet_cpu_check)
  target_include_directories(micro_${name} PRIVATE ${PROJECT_SOURCE_DIR})
endforeach()
