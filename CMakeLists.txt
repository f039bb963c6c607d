# granjet: discrete-element engine for granular jet impact (see README.md).
cmake_minimum_required(VERSION 3.20)
project(granjet VERSION 0.1.0 LANGUAGES C CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(GRANJET_NATIVE "Compile for this machine's SIMD (-march=native)" ON)
option(GRANJET_BUILD_TESTS "Build the GoogleTest suite" ON)
option(GRANJET_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(GRANJET_FUZZ "Build the libFuzzer target fuzz_config and its smoke test (clang only; fuzz/README.md)" OFF)
set(GRANJET_SANITIZE "" CACHE STRING
    "Sanitizers for every target, as for -fsanitize= (e.g. address,undefined or thread; scripts/sanitize.sh)")

find_package(OpenMP REQUIRED)
find_package(Threads REQUIRED)
# The OpenMP runtime. g++'s own, libgomp, enters the kernel (futex) at every
# fork and join of a parallel region even when no thread sleeps, and a system
# call on this VM costs several us plus the cache it disturbs (perf/STEP.md):
# up to ~10% of a 2-thread run. LLVM's libomp (Debian libomp-dev) implements
# the same GOMP entry points g++ emits and its idle threads spin for a while
# (KMP_BLOCKTIME, 200 ms) before they sleep, so a step makes no system call.
# "gnu" keeps libgomp. Under clang (the TSan and fuzz builds) the compiler's
# own runtime is libomp already.
set(GRANJET_OPENMP_RUNTIME "llvm" CACHE STRING "OpenMP runtime under g++: llvm (libomp, if found) or gnu (libgomp)")
set_property(CACHE GRANJET_OPENMP_RUNTIME PROPERTY STRINGS llvm gnu)
if(NOT GRANJET_OPENMP_RUNTIME MATCHES "^(llvm|gnu)$")
  message(FATAL_ERROR "GRANJET_OPENMP_RUNTIME is '${GRANJET_OPENMP_RUNTIME}': allowed are llvm and gnu")
endif()
add_library(granjet_openmp INTERFACE)
set(GRANJET_OPENMP_USED "the compiler's default")
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND GRANJET_OPENMP_RUNTIME STREQUAL "llvm")
  find_library(GRANJET_LIBOMP NAMES omp PATHS /usr/lib/llvm-16/lib /usr/lib/llvm-15/lib /usr/lib/llvm-14/lib
               NO_DEFAULT_PATH)
  if(GRANJET_LIBOMP)
    # -fopenmp compiles the pragmas; the link takes libomp instead of the
    # -lgomp that -fopenmp would add there.
    target_compile_options(granjet_openmp INTERFACE $<$<COMPILE_LANGUAGE:CXX>:-fopenmp>)
    target_link_libraries(granjet_openmp INTERFACE ${GRANJET_LIBOMP} Threads::Threads)
    set(GRANJET_OPENMP_USED "LLVM libomp, ${GRANJET_LIBOMP}")
  else()
    message(WARNING "GRANJET_OPENMP_RUNTIME=llvm but no libomp found (Debian: apt-get install libomp-dev); using libgomp")
  endif()
endif()
if(GRANJET_OPENMP_USED STREQUAL "the compiler's default")
  target_link_libraries(granjet_openmp INTERFACE OpenMP::OpenMP_CXX)
endif()
message(STATUS "granjet: OpenMP runtime ${GRANJET_OPENMP_USED}")
find_package(xsimd REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(CLI11 REQUIRED)
find_package(toml11 REQUIRED)

# Determinism (DESIGN.md): scalar and SIMD paths must agree bitwise, so the
# compiler may not contract a*b+c into an FMA behind our back.
add_compile_options(-ffp-contract=off -fno-fast-math -Wall -Wextra)
# GRANJET_NATIVE: for this machine's CPU. Under g++ -march=native is spelt
# out at configure time into the -march, -mtune and -m flags it stands for
# (its cc1plus line), so that every object is compiled for the CPU the build
# was configured on and a re-configure on another CPU changes the flags and
# so rebuilds everything; a literal -march=native would re-resolve at every
# compile and leave objects for two CPUs in one binary.
set(GRANJET_ARCH_FLAGS "")
if(GRANJET_NATIVE)
  set(GRANJET_ARCH_FLAGS -march=native)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    execute_process(COMMAND ${CMAKE_CXX_COMPILER} -march=native -E -v -x c++ /dev/null -o /dev/null
                    OUTPUT_QUIET ERROR_VARIABLE _granjet_v RESULT_VARIABLE _granjet_rc)
    string(REGEX MATCH "cc1plus[^\n]*" _granjet_cc1 "${_granjet_v}")
    separate_arguments(_granjet_tokens UNIX_COMMAND "${_granjet_cc1}")
    set(_granjet_flags "")
    foreach(_t IN LISTS _granjet_tokens)
      if(_t MATCHES "^-m(arch|tune)=[a-z0-9-]+$" OR _t MATCHES "^-m(no-)?[a-z0-9.]+$")
        list(APPEND _granjet_flags ${_t})
      endif()
    endforeach()
    if(_granjet_rc EQUAL 0 AND _granjet_flags MATCHES "-march=")
      set(GRANJET_ARCH_FLAGS ${_granjet_flags})
    endif()
  endif()
endif()
# On every target but apps/cpu_check.cpp (through granjet_kernels, and the
# perf/micro programs directly): an explicit -mavx2 there would survive any
# later -march=x86-64.
add_library(granjet_arch INTERFACE)
target_compile_options(granjet_arch INTERFACE ${GRANJET_ARCH_FLAGS})
# The extensions those flags turn on, for apps/cpu_check.cpp: a native
# binary started on a CPU without one of them says so and exits instead of
# dying of SIGILL at its first such instruction.
set(GRANJET_NATIVE_ISA "")
if(GRANJET_NATIVE)
  execute_process(COMMAND ${CMAKE_CXX_COMPILER} ${GRANJET_ARCH_FLAGS} -dM -E -x c++ /dev/null
                  OUTPUT_VARIABLE _granjet_macros ERROR_QUIET RESULT_VARIABLE _granjet_rc)
  if(_granjet_rc EQUAL 0)
    set(_granjet_isa "")
    # Each name must be one apps/cpu_check.cpp's cpu_has knows (else every
    # binary refuses every CPU, which the test suite would show at once).
    foreach(_pair SSE3:sse3 SSSE3:ssse3 SSE4_1:sse4.1 SSE4_2:sse4.2 SSE4A:sse4a POPCNT:popcnt AVX:avx AVX2:avx2
                  FMA:fma FMA4:fma4 XOP:xop BMI:bmi BMI2:bmi2 AES:aes PCLMUL:pclmul VPCLMULQDQ:vpclmulqdq GFNI:gfni
                  LZCNT:lzcnt MOVBE:movbe F16C:f16c RDRND:rdrnd RDSEED:rdseed ADX:adx SHA:sha VAES:vaes
                  AVXVNNI:avxvnni AVX512F:avx512f AVX512VL:avx512vl AVX512BW:avx512bw AVX512DQ:avx512dq
                  AVX512CD:avx512cd AVX512VBMI:avx512vbmi AVX512VBMI2:avx512vbmi2 AVX512IFMA:avx512ifma
                  AVX512VNNI:avx512vnni AVX512BITALG:avx512bitalg AVX512VPOPCNTDQ:avx512vpopcntdq
                  AVX512BF16:avx512bf16 AVX512FP16:avx512fp16 AVX512VP2INTERSECT:avx512vp2intersect)
      string(REPLACE ":" ";" _kv "${_pair}")
      list(GET _kv 0 _macro)
      list(GET _kv 1 _name)
      if(_granjet_macros MATCHES "#define __${_macro}__ ")
        list(APPEND _granjet_isa ${_name})
      endif()
    endforeach()
    string(JOIN "," GRANJET_NATIVE_ISA ${_granjet_isa})
  endif()
  string(JOIN " " _granjet_arch_text ${GRANJET_ARCH_FLAGS})
  string(SUBSTRING "${_granjet_arch_text}" 0 60 _granjet_arch_head)
  message(STATUS "granjet: compiling for this CPU (${_granjet_arch_head}...), which has ${GRANJET_NATIVE_ISA}")
endif()
if(GRANJET_SANITIZE)
  add_compile_options(-fsanitize=${GRANJET_SANITIZE} -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=${GRANJET_SANITIZE})
endif()

add_library(granjet_kernels INTERFACE)
target_include_directories(granjet_kernels INTERFACE ${PROJECT_SOURCE_DIR})
target_link_libraries(granjet_kernels INTERFACE granjet_arch)
# Debian's xsimd target drags in an xtl link dependency that is not installed;
# xsimd is header-only, so take its include directories only.
target_include_directories(granjet_kernels INTERFACE $<TARGET_PROPERTY:xsimd,INTERFACE_INCLUDE_DIRECTORIES>)

file(GLOB GRANJET_ENGINE_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/engine/*.cpp)
add_library(granjet_engine STATIC ${GRANJET_ENGINE_SOURCES})
target_include_directories(granjet_engine PUBLIC ${PROJECT_SOURCE_DIR} ${HDF5_INCLUDE_DIRS})
target_compile_definitions(granjet_engine PUBLIC GRANJET_VERSION="${PROJECT_VERSION}")
target_link_libraries(granjet_engine PUBLIC granjet_kernels granjet_openmp
  Eigen3::Eigen toml11::toml11 ${HDF5_C_LIBRARIES})

# Open MPI is optional: without it `granjet ensemble` runs locally and as a job array.
find_package(MPI COMPONENTS C)
if(MPI_C_FOUND)
  target_link_libraries(granjet_engine PUBLIC MPI::MPI_C)
  # OMPI_SKIP_MPICXX: the C API only, without the deprecated C++ bindings.
  target_compile_definitions(granjet_engine PUBLIC GRANJET_HAVE_MPI=1 OMPI_SKIP_MPICXX=1)
endif()

# Linked into every program (an object library: its start-up check runs
# without being referenced), and compiled without granjet_arch's flags.
add_library(granjet_cpu_check OBJECT apps/cpu_check.cpp)
target_include_directories(granjet_cpu_check PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(granjet_cpu_check PRIVATE GRANJET_NATIVE_ISA="${GRANJET_NATIVE_ISA}")
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  target_compile_options(granjet_cpu_check PRIVATE -march=x86-64 -mtune=generic)
endif()

add_executable(granjet apps/granjet.cpp)
target_link_libraries(granjet PRIVATE granjet_engine granjet_cpu_check CLI11::CLI11)
target_compile_definitions(granjet PRIVATE GRANJET_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                           GRANJET_OPENMP_RUNTIME_NAME="${GRANJET_OPENMP_USED}")
install(TARGETS granjet RUNTIME DESTINATION bin)
install(PROGRAMS apps/granjet_plot.py DESTINATION share/granjet)
install(DIRECTORY sweeps DESTINATION share/granjet)

if(GRANJET_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(GRANJET_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
if(GRANJET_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "GRANJET_FUZZ needs clang (-fsanitize=fuzzer): configure with -DCMAKE_CXX_COMPILER=clang++-14 "
                        "-DCMAKE_C_COMPILER=clang-14 (fuzz/README.md)")
  endif()
  add_subdirectory(fuzz)
endif()
