cmake_minimum_required(VERSION 3.25)
project(engarde VERSION 0.1.0 LANGUAGES CXX)

option(ENGARDE_BUILD_TESTS "Build the GoogleTest suite" ON)
option(ENGARDE_BUILD_BENCHMARKS "Build the Google Benchmark binaries" ON)
option(ENGARDE_WERROR "Treat warnings as errors" OFF)
option(ENGARDE_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(ENGARDE_BUILD_FUZZERS "Build the libFuzzer targets in fuzz/ (clang only, scripts/fuzz.sh)" OFF)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# Every dependency comes from Debian 12 (scripts/setup.sh installs them).
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Ceres 2.1 REQUIRED)
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
# The physics referee (SPEC 6.1) and the rendered camera (SPEC 6.6).
find_package(mujoco 2.2 REQUIRED)
find_package(OpenCV 4.6 REQUIRED COMPONENTS core imgproc imgcodecs)

add_compile_options(-Wall -Wextra)
if(ENGARDE_WERROR)
  add_compile_options(-Werror)
endif()
if(ENGARDE_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  # GCC 12 reports false "may be used uninitialized" inside libstdc++ (<regex>, std::function)
  # when the sanitizers instrument it; -Werror would turn them into errors.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    add_compile_options(-Wno-maybe-uninitialized)
  endif()
  add_link_options(-fsanitize=address,undefined)
endif()

# One library, one folder per stage of the data flow, each depending only on those before it:
# model -> vision -> estimation -> control -> io -> simulation -> report -> viz. New .cpp files
# are picked up.
file(GLOB ENGARDE_SOURCES CONFIGURE_DEPENDS src/model/*.cpp src/vision/*.cpp src/estimation/*.cpp
  src/control/*.cpp src/io/*.cpp src/simulation/*.cpp src/report/*.cpp src/viz/*.cpp)
add_library(engarde ${ENGARDE_SOURCES})
add_library(engarde::engarde ALIAS engarde)
if(ENGARDE_SANITIZE)
  # The SQP's QP, its iterations and the NLP's derivatives at -O2 under the sanitizers (the rest
  # is at scripts/sanitize.sh's -O1): they are most of the sanitizer tests' time, and -O2
  # compiles them about as fast (the three alone: 49.7 s, 48.7 s at -O1). tests/rhc_sqp_test.cpp
  # under ASan: 56 -> 46 s.
  # (The QP is three files since issue 21: its data, the normal equations, the interior point.)
  # So are the arms' kinematics (src/model: sword_points, forward_kinematics) and what calls them
  # in loops: the physical limit's search, the attack generator's reach checks, the referee, the
  # blade distances (perf: 45 % of tests/physical_limit_test.cpp's time at -O1).
  # And in these files Eigen's small fixed-size kernels are forced inline: with the sanitizers'
  # checks in them the compiler kept them as calls even at -O2 (perf: the evaluators of 2-element
  # arrays as functions of their own, __asan_memcpy and its checks ~17 % of the time). With the
  # three QP files so, PhysicalLimit.NoSimulatedDefenderMeetsTheBladeBeforeTheLimit took 44 s of
  # CPU instead of 123 s; the three compile in 35 s instead of 28 s. (The same inline functions
  # then carry another attribute than in the other files, which changes no result.)
  set(ENGARDE_SANITIZER_HOT_SOURCES src/control/qp_block_tridiagonal.cpp
    src/control/qp_normal_equations.cpp src/control/qp_interior_point.cpp src/control/rhc_sqp.cpp
    src/control/rhc_problem.cpp src/model/arm.cpp src/model/scene.cpp
    src/simulation/physical_limit.cpp src/simulation/attack_generator.cpp
    src/simulation/referee.cpp src/simulation/contact.cpp)
  set_source_files_properties(${ENGARDE_SANITIZER_HOT_SOURCES} PROPERTIES COMPILE_OPTIONS "-O2"
    COMPILE_DEFINITIONS "EIGEN_STRONG_INLINE=inline __attribute__((always_inline))")
endif()
target_include_directories(engarde PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
# OpenCV is public: the vision layer's and the rendered camera's headers take cv::Mat.
target_link_libraries(engarde
  PUBLIC Eigen3::Eigen Ceres::ceres Threads::Threads ${OpenCV_LIBS}
  PRIVATE tomlplusplus::tomlplusplus nlohmann_json::nlohmann_json PkgConfig::IPOPT mujoco::mujoco)
target_include_directories(engarde PUBLIC ${OpenCV_INCLUDE_DIRS})
# The source tree (examples/, web/) for the tests, the benchmarks and the HTML replay's assets;
# not passed on to programs built against an installed engarde.
target_compile_definitions(engarde PUBLIC $<BUILD_INTERFACE:ENGARDE_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}">)

# The heap-allocation counter (interposed malloc) for the executables that measure allocations:
# the CLI's bench and tests/alloc_rhc_test. Never part of the library.
add_library(engarde_alloc_counter OBJECT tools/alloc_counter/alloc_counter.cpp)
target_include_directories(engarde_alloc_counter PUBLIC tools/alloc_counter)

file(GLOB ENGARDE_CLI_SOURCES CONFIGURE_DEPENDS apps/engarde/*.cpp)
add_executable(engarde_cli ${ENGARDE_CLI_SOURCES})
set_target_properties(engarde_cli PROPERTIES OUTPUT_NAME engarde)
target_link_libraries(engarde_cli PRIVATE engarde::engarde CLI11::CLI11 nlohmann_json::nlohmann_json
  engarde_alloc_counter)

# A program of a user's own that drives an arm through the library (README, "Your own program").
add_subdirectory(examples/drive_an_arm)

# cmake --install build --prefix PREFIX: the library, its headers, the CLI, and
# PREFIX/lib/cmake/engarde for find_package(engarde) (scripts/test-install.sh checks it).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
install(TARGETS engarde EXPORT engardeTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY include/engarde DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS engarde_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
set(ENGARDE_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/engarde)
install(EXPORT engardeTargets NAMESPACE engarde:: DESTINATION ${ENGARDE_CMAKE_DIR})
configure_package_config_file(cmake/engardeConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/engardeConfig.cmake INSTALL_DESTINATION ${ENGARDE_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/engardeConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/engardeConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/engardeConfigVersion.cmake DESTINATION ${ENGARDE_CMAKE_DIR})

if(ENGARDE_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  # The suites whose slowest test takes longest under the sanitizers, with about that test's
  # seconds in scripts/sanitize.sh (2 cores). ctest -j starts tests of a higher COST first, so
  # that the run does not end with one long test alone on a core; a fresh CI machine has no
  # Testing/Temporary/CTestCostData.txt of an earlier run to order them by.
  # (2026-12-17, at a load of 6-7: the slowest test of each suite, s.)
  set(ENGARDE_TEST_COSTS rhc_closed_loop_test=56 scene_test=31 rhc_test=28 contact_test=22
    estimator_test=22 study_interrupt_test=21 study_test=20 property_test=20 physical_limit_test=18
    frame_renderer_test=18 faults_test=18 simulator_test=14 rhc_sqp_test=13 bench_command_test=10
    rhe_test=10 baselines_test=7)
  # One executable per tests/<part>_test.cpp, named after it, so a part's tests build alone.
  file(GLOB ENGARDE_TESTS CONFIGURE_DEPENDS tests/*_test.cpp)
  foreach(src ${ENGARDE_TESTS})
    get_filename_component(name ${src} NAME_WE)
    set(properties)
    foreach(entry ${ENGARDE_TEST_COSTS})
      if(entry MATCHES "^${name}=([0-9]+)$")
        list(APPEND properties COST ${CMAKE_MATCH_1})
      endif()
    endforeach()
    add_executable(${name} ${src})
    target_include_directories(${name} PRIVATE tests)
    target_link_libraries(${name} PRIVATE engarde::engarde GTest::gtest_main
      nlohmann_json::nlohmann_json tomlplusplus::tomlplusplus PkgConfig::IPOPT)
    if(name STREQUAL "alloc_rhc_test")
      target_link_libraries(${name} PRIVATE engarde_alloc_counter)
    endif()
    # GoogleTest and Eigen parsed once for all tests (about 2 s of each test file's compile).
    if(NOT engarde_first_test)
      set(engarde_first_test ${name})
      target_precompile_headers(${name} PRIVATE <gtest/gtest.h> <Eigen/Dense>)
    else()
      target_precompile_headers(${name} REUSE_FROM ${engarde_first_test})
    endif()
    if(name STREQUAL "study_shard_test")
      # The whole study and its three shards, computed once for the suite (ctest runs each test
      # in a process of its own) by a fixture test into the build folder; the suite's tests
      # read them there (tests/study_shard_test.cpp).
      set(shard_dir ENGARDE_SHARD_STUDY_DIR=${CMAKE_CURRENT_BINARY_DIR}/study_shard_fixture)
      add_test(NAME StudyShards.ComputeTheStudyAndItsShards COMMAND ${name}
        --gtest_filter=StudyShards.ThreeShardsMergedEqualTheWholeStudy
        WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
      set_tests_properties(StudyShards.ComputeTheStudyAndItsShards PROPERTIES
        FIXTURES_SETUP engarde_shard_study ENVIRONMENT "${shard_dir};ENGARDE_SHARD_STUDY_FRESH=1"
        COST 1000)
      list(APPEND properties FIXTURES_REQUIRED engarde_shard_study ENVIRONMENT ${shard_dir})
    endif()
    gtest_discover_tests(${name} WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR} DISCOVERY_TIMEOUT 60
      PROPERTIES ${properties})
  endforeach()
  # The example program drives Example 1's arm to the end (with the SQP, which keeps it short
  # under the sanitizers): every command finite and in bounds.
  add_test(NAME DriveAnArm.Example1 COMMAND drive_an_arm examples/example1.toml
    "controller.solver=\"sqp\"" WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  set_tests_properties(DriveAnArm.Example1 PROPERTIES
    PASS_REGULAR_EXPRESSION "[1-9][0-9]* cycles, [0-9]+ optimal plans, [^;]*; 0 commands out of bounds")
endif()

if(ENGARDE_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  # One Google Benchmark executable per bench/<part>_bench.cpp.
  file(GLOB ENGARDE_BENCHES CONFIGURE_DEPENDS bench/*_bench.cpp)
  foreach(src ${ENGARDE_BENCHES})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE engarde::engarde benchmark::benchmark_main PkgConfig::IPOPT)
  endforeach()
endif()

if(ENGARDE_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()
