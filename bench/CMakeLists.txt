# Google Benchmark programs (figures in particle-steps/s and ns per pair).
file(GLOB GRANJET_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bm_*.cpp)
foreach(src ${GRANJET_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE granjet_engine benchmark::benchmark benchmark::benchmark_main)
endforeach()
